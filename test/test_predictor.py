"""Delay compensation (ppc_controller.predictor): the one-sample prediction with the model.

* With a plant that is exactly the controller's model (Table 1, constant profiles), the
  prediction is the plant's next state bit for bit and the load estimate does not move.
* With a load force the model does not know, the estimate converges to it from the velocity
  prediction errors (computed from the plant here, independently of the predictor's update).
* In the closed loop: AAPPC's default preset faults at once with the one-sample delay; with the
  compensation it holds every bound and tracks within 2x of the ideal hold's error.
"""
from __future__ import annotations

import numpy as np
import pytest

from axis_tools.config import resolve
from axis_tools.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.predictor import PREDICTOR_VECTOR, Predictor, model_values
from ppc_controller.registry import core_group

_LOAD = PREDICTOR_VECTOR.index("load_force")


def _law_inputs(**changes):
    values = core_group("aappc").preset("default")
    values.update(delay_compensation=1, **changes)
    return values


def test_an_exact_model_predicts_the_next_state_bit_for_bit():
    inputs = _law_inputs()
    plant = HydraulicPlant(model_values(inputs))  # the plant is the controller's model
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


@pytest.mark.parametrize("gain", [0.2, 1.0])
def test_an_unknown_load_force_is_learned(gain):
    inputs = _law_inputs(delay_compensation_gain=gain)
    values = model_values(inputs)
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
