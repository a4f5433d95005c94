"""Delay compensation (ppc_controller.predictor): the one-sample prediction with the model.

* With a plant that is exactly the controller's model (Table 1, constant profiles), the
  prediction is the plant's next state bit for bit and the load estimate does not move.
* With a load force the model does not know, the estimate converges to it from the velocity
  prediction errors (computed from the plant here, independently of the predictor's update).
* With a valve flow gain the model does not know, the flow scale converges to the plant's
  ratio (set on the plant here), and a hold keeps it.
* In the closed loop: AAPPC's default preset faults at once with the one-sample delay; with the
  compensation it holds every bound and tracks within 2x of the ideal hold's error. On the
  stiffest corner of the envelope the compensation needs the flow scale: with the nominal
  valve it leaves a bound within a second.
"""
from __future__ import annotations

import numpy as np
import pytest

from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.predictor import PREDICTOR_VECTOR, Predictor, model_values
from ppc_controller.registry import core_group

pytestmark = pytest.mark.unit

_LOAD = PREDICTOR_VECTOR.index("load_force")
_SCALE = PREDICTOR_VECTOR.index("flow_scale")



def _plant_values(inputs) -> dict:
    """A plant (sensors off, the default) whose model is the controller's."""
    return {**PLANT_CORE.preset("default"), **model_values(inputs)}

def _law_inputs(**changes):
    values = core_group("aappc").preset("default")
    values.update(delay_compensation=1, **changes)
    return values


def test_an_exact_model_predicts_the_next_state_bit_for_bit():
    inputs = _law_inputs(delay_compensation_start="nominal")
    plant = HydraulicPlant(_plant_values(inputs))  # the plant is the controller's model
    predictor = Predictor(inputs)
    T = plant.sample_time
    u_in_flight = 0.0
    for k in range(400):
        y, v, p1, p2 = plant.state
        predicted = predictor.predict(k * T, y, v, p1, p2)
        plant.step(u_in_flight)
        assert predicted == tuple(plant.state), k
        u_in_flight = 0.2 * np.sin(2 * np.pi * 5.0 * k * T)
        predictor.sent(u_in_flight)
    assert predictor.vector[_LOAD] == 300.0  # no prediction error: nothing to learn
    assert predictor.vector[_SCALE] == 1.0


def _excited(predictor, plant, samples, command, k0=0):
    """Open loop: each sample the predictor's prediction, then the plant's step with the
    command in flight; the absolute pressure prediction errors [Pa] per sample."""
    T = plant.sample_time
    u_in_flight, errors = predictor.vector[PREDICTOR_VECTOR.index("u_in_flight")], []
    for k in range(k0, k0 + samples):
        y, v, p1, p2 = plant.state
        predicted = predictor.predict(k * T, y, v, p1, p2)
        plant.step(u_in_flight)
        errors.append(abs(predicted[2] - plant.state[2]) + abs(predicted[3] - plant.state[3]))
        u_in_flight = command(k * T)
        predictor.sent(u_in_flight)
    return np.array(errors)


@pytest.mark.parametrize("ratio", [0.8, 1.3])
def test_an_unknown_flow_gain_is_learned_and_a_hold_keeps_it(ratio):
    inputs = _law_inputs()
    values = _plant_values(inputs)
    values["flow_gain"] *= ratio  # the plant's valve passes `ratio` times the model's flow
    plant = HydraulicPlant(values)
    predictor = Predictor(inputs)
    command = lambda t: 0.1 * np.sin(2 * np.pi * 2.0 * t) + 0.05 * np.sin(2 * np.pi * 37.0 * t)
    errors = _excited(predictor, plant, 4000, command)
    learned = predictor.vector[_SCALE]
    assert abs(learned - ratio) < 0.01 * ratio, learned
    assert errors[-200:].max() < 0.2 * errors[10:210].max()  # the forced part is now predicted
    # the valve centred: after the change of command itself, no sample teaches or forgets
    _excited(predictor, plant, 3, lambda t: 0.0, k0=4000)
    held = predictor.vector[_SCALE]
    assert abs(held - learned) < 1e-3 * ratio
    _excited(predictor, plant, 2000, lambda t: 0.0, k0=4003)
    assert predictor.vector[_SCALE] == held
    # learning switched off and on again live: the scale is kept, no stale sample enters
    predictor.update(_law_inputs(delay_compensation_adaptation=0.0))
    _excited(predictor, plant, 500, lambda t: 0.15, k0=6003)  # the pressures move on
    assert predictor.vector[_SCALE] == held
    predictor.update(_law_inputs())
    _excited(predictor, plant, 2, command, k0=6503)  # one fresh unforced prediction, one pair
    assert predictor.vector[_SCALE] == held


def test_without_adaptation_the_valve_stays_nominal():
    inputs = _law_inputs(delay_compensation_adaptation=0.0)
    values = _plant_values(inputs)
    values["flow_gain"] *= 1.3
    predictor = Predictor(inputs)
    _excited(predictor, HydraulicPlant(values), 1000, lambda t: 0.1 * np.sin(2 * np.pi * 2.0 * t))
    assert predictor.vector[_SCALE] == 1.0


@pytest.mark.parametrize("gain", [0.2, 1.0])
def test_an_unknown_load_force_is_learned(gain):
    # from the nominal load: the learning itself (at_rest would start at the load)
    inputs = _law_inputs(delay_compensation_gain=gain, delay_compensation_start="nominal")
    values = _plant_values(inputs)
    values["load_force.offset"] = 1300.0  # 1000 N more than the model's Table 1 value
    plant = HydraulicPlant(values)
    predictor = Predictor(inputs)
    T = plant.sample_time
    u_in_flight, errors = 0.0, []
    for k in range(2000):
        y, v, p1, p2 = plant.state
        predicted = predictor.predict(k * T, y, v, p1, p2)
        plant.step(u_in_flight)
        errors.append(abs(predicted[0] - plant.state[0]))
        u_in_flight = 0.1 * np.sin(2 * np.pi * 2.0 * k * T)
        predictor.sent(u_in_flight)
    assert abs(predictor.vector[_LOAD] - 1300.0) < 1.0
    # first prediction: the position error of 1000 N over one sample, (f/m) T^2 / 2 order
    assert errors[0] > 1e-7 and max(errors[-100:]) < 1e-3 * errors[0]


def test_compensation_keeps_aappc_inside_its_bounds_with_the_delay():
    ideal = simulate(resolve(controller="aappc", scenario="step"), 2.0, steady_window=2.0)
    delayed = simulate(resolve(controller="aappc", scenario="step",
                               sets=["hydraulic_plant/command_delay=1"]), 2.0,
                       steady_window=2.0)
    assert not delayed.ok and "chi_" in delayed.status
    compensated = simulate(resolve(controller="aappc", scenario="step",
                                   sets=["hydraulic_plant/command_delay=1",
                                         "ppc_controller/delay_compensation=1"]), 2.0,
                           steady_window=2.0)
    assert compensated.ok and compensated.metrics["bounds_held"]
    e_ideal = np.abs(ideal["y"] - ideal["r"]).max()
    e_comp = np.abs(compensated["y"] - compensated["r"]).max()
    assert compensated.metrics["max_abs_z1"] == e_comp  # the metric is the plant's y - r
    assert e_comp < 2.0 * e_ideal


_STIFF = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1",
          "hydraulic_plant/load_mass=24.0", "hydraulic_plant/bulk_modulus=8.4e8",
          "hydraulic_plant/flow_gain=8.7307e-8", "hydraulic_plant/supply_pressure=11e6",
          "hydraulic_plant/internal_leakage.offset=0.0",
          "hydraulic_plant/internal_leakage.amplitude=0.0",
          "hydraulic_plant/load_force.offset=0.0", "hydraulic_plant/load_force.amplitude=0.0",
          "hydraulic_plant/viscous_friction.offset=2000.0", "reference_gen/step.high=0.02",
          "reference_gen/step.ramp_time=0.5", "reference_gen/step.period=4.0"]


def test_the_stiffest_corner_needs_the_flow_scale():
    """24 kg, 840 MPa, flow gain x1.1, 11 MPa, no leakage: the plant's valve makes about 1.4
    times the model's pressure change; a step of 20 mm in 0.5 s."""
    nominal = simulate(resolve(controller="aappc", scenario="step", sets=_STIFF + [
        "ppc_controller/delay_compensation_adaptation=0"]), 2.0, steady_window=2.0)
    assert not nominal.ok and "chi_" in nominal.status
    adaptive = simulate(resolve(controller="aappc", scenario="step", sets=_STIFF), 2.0,
                        steady_window=2.0)
    assert adaptive.ok and adaptive.metrics["bounds_held"]
    assert adaptive.metrics["max_abs_z1"] < 10e-6  # the realtime target: twice the 5 um


def test_a_measurement_delay_is_predicted_across():
    """Sensors a sample late: the law on the late state faults on a bound; told the delay
    (measurement_delay 1) the controller predicts the present state from the late one and the
    command that acted meanwhile, and every bound holds."""
    late = ["hydraulic_plant/sensor.delay=1"]
    blind = simulate(resolve(controller="aappc", scenario="step", sets=late), 1.0,
                     steady_window=1.0)
    assert not blind.ok and "chi_" in blind.status
    told = simulate(resolve(controller="aappc", scenario="step",
                            sets=late + ["ppc_controller/measurement_delay=1"]), 3.0,
                    steady_window=2.0)
    assert told.ok and told.metrics["bounds_held"], told.status
    # and across both a late sensor and the valve-lag term's sample: two samples predicted
    both = late + ["ppc_controller/measurement_delay=1", "ppc_controller/delay_compensation=1",
                   "hydraulic_plant/valve.natural_frequency=100.0",
                   "ppc_controller/valve_compensation.natural_frequency=100.0"]
    result = simulate(resolve(controller="aappc", scenario="step", sets=both), 3.0,
                      steady_window=2.0)
    assert result.ok and result.metrics["bounds_held"], result.status
    assert result.metrics["max_abs_z1"] < 5e-6


def test_the_realtime_timing_with_a_servo_valve_is_predicted_two_samples():
    """A 100 Hz servo valve (zeta 0.7) under the realtime timing (command k acts from k + 1):
    the valve-lag term's sample and the command delay, two samples predicted
    (delay_compensation 2), hold every bound; without the term the law faults on one."""
    valve = ["hydraulic_plant/command_delay=1", "hydraulic_plant/valve.natural_frequency=100.0"]
    blind = simulate(resolve(controller="aappc", scenario="step",
                             sets=valve + ["ppc_controller/delay_compensation=1"]), 1.0,
                     steady_window=1.0)
    assert not blind.ok and "chi_" in blind.status
    for scenario, target in (("step", 10e-6), ("sine", 16e-6)):  # twice the lockstep goals
        result = simulate(resolve(controller="aappc", scenario=scenario, sets=valve + [
            "ppc_controller/delay_compensation=2",
            "ppc_controller/valve_compensation.natural_frequency=100.0"]), 3.0,
            steady_window=2.0)
        assert result.ok and result.metrics["bounds_held"], (scenario, result.status)
        assert result.metrics["max_abs_z1"] < target, (scenario, result.metrics["max_abs_z1"])


def test_a_run_starts_with_the_load_that_holds_the_axis_at_rest():
    """``delay_compensation_start = at_rest`` (the default): a plant at rest against a load
    the model does not know (1500 N, its pressures balancing it) gives the load estimate of
    that load at the first state (within the 1 mPa rounding of the pressures: 1e-6 N), where
    ``nominal`` starts from Table 1's 300 N."""
    inputs = _law_inputs()
    plant = HydraulicPlant({**_plant_values(inputs), "load_force.offset": 1500.0})
    for start, want in (("at_rest", 1500.0), ("nominal", 300.0)):
        predictor = Predictor({**inputs, "delay_compensation_start": start})
        predictor.predict(0.0, *plant.state)
        assert predictor.vector[_LOAD] == pytest.approx(want, abs=1e-6), start


@pytest.mark.parametrize("scenario", ["step", "sine"])
def test_a_heavy_load_at_the_start_of_a_realtime_run_is_held(scenario):
    """The realtime timing with a 300 Hz servo valve (delay_compensation 2) and a 1500 N load
    on a 45 kg axis (a corner of the real-axis envelope): starting from the nominal load the
    predicted state moves, the commands swing from sample to sample and AAPPC leaves a bound
    within 10 ms (measured: 7.5 ms); starting at rest it holds every bound."""
    sets = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=2",
            "hydraulic_plant/load_force.offset=1500.0", "hydraulic_plant/load_force.amplitude=0",
            "hydraulic_plant/load_mass=45.0", "hydraulic_plant/valve.natural_frequency=300.0",
            "ppc_controller/valve_compensation.natural_frequency=300.0",
            "hydraulic_plant/valve.damping_ratio=0.9",
            "ppc_controller/valve_compensation.damping=0.9",
            "reference_gen/step.high=0.001", "reference_gen/sine.amplitude=0.001"]
    results = {}
    for start in ("at_rest", "nominal"):
        config = resolve("default", None,
                         sets + [f"ppc_controller/delay_compensation_start={start}"], scenario)
        results[start] = simulate(config, 0.5)
    assert results["at_rest"].ok and results["at_rest"].metrics["bounds_held"], \
        results["at_rest"].status
    assert not results["nominal"].ok and results["nominal"].fault_time < 0.01
