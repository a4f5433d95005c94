"""The computational delay (``command_delay``): command k acts from sample k + d on.

* The FIFO itself, and bad values refused.
* In process: a run with d = 1 drives the plant with the commands shifted by one sample (0 V
  first), checked by replaying the plant alone with that shifted sequence.
* Over ROS: a lockstep run with d = 1 and the controller's delay compensation equals
  simulate.sh with the same settings bit for bit (states, diagnostics, commands); realtime
  gets d = 1 and the compensation from launch.sh unless set otherwise.
"""
from __future__ import annotations

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import resolve
from axis_runtime.launch_config import build_parser, resolve_launch
from axis_offline.simulation import loop_run, simulate
from hydraulic_plant.delay import CommandDelay
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE, PLANT_NODE
from ppc_controller.parameters import CONTROLLER_NODE
from ppc_controller.predictor import PREDICTOR_VECTOR

pytestmark = pytest.mark.unit

_LOAD, _SCALE = PREDICTOR_VECTOR.index("load_force"), PREDICTOR_VECTOR.index("flow_scale")


#: a 1 um encoder, 20 kPa pressure noise, the estimated velocity (issue: sensors)
SENSORS = ["hydraulic_plant/sensor.position_resolution=1e-6",
           "hydraulic_plant/sensor.pressure_noise_std=2e4", "hydraulic_plant/sensor.seed=5",
           "ppc_controller/velocity_source=estimated"]


def test_the_fifo_shifts_by_d_samples_with_0_volt_first():
    d = CommandDelay(2)
    assert [d.push(u) for u in (1.0, 2.0, 3.0, 4.0)] == [0.0, 0.0, 1.0, 2.0]
    assert [CommandDelay(0).push(u) for u in (5.0, 6.0)] == [5.0, 6.0]
    for bad in (-1, 0.5):
        with pytest.raises(ValueError, match="whole number of samples"):
            CommandDelay(bad)


def test_bad_delays_are_refused_with_the_reason():
    with pytest.raises(ParamError, match="command_delay"):
        PLANT_NODE["command_delay"].validate(-1)
    for bad in (-1, 3, 0.5):  # 2: the valve-lag term's sample and a command delay
        with pytest.raises(ParamError, match="delay_compensation"):
            CONTROLLER_NODE["delay_compensation"].validate(bad)
    for bad in (-1, 2, 0.5):
        with pytest.raises(ParamError, match="measurement_delay"):
            CONTROLLER_NODE["measurement_delay"].validate(bad)
    with pytest.raises(ParamError, match="delay_compensation_gain"):
        CONTROLLER_NODE["delay_compensation_gain"].validate(0.0)
    for bad in (-0.1, 1.5):
        with pytest.raises(ParamError, match="delay_compensation_adaptation"):
            CONTROLLER_NODE["delay_compensation_adaptation"].validate(bad)
    # noise parameters, at start (the path of simulate.sh and launch.sh)
    for bad in ("hydraulic_plant/sensor.pressure_noise_std=-1",
                "hydraulic_plant/sensor.position_resolution=0.5",
                "ppc_controller/velocity_source=guessed"):
        with pytest.raises(ParamError, match=bad.split("/")[1].split("=")[0]):
            resolve(sets=[bad])


def test_realtime_gets_a_digital_servo_timing_unless_set():
    """launch.sh --mode realtime: command k applied from k + 1 on, compensated by the
    controller; an explicit --set wins; lockstep keeps the ideal hold."""
    parser = build_parser()
    config = resolve_launch(parser.parse_args(["--mode", "realtime"]))
    assert config["hydraulic_plant"]["command_delay"] == 1
    assert config["ppc_controller"]["delay_compensation"] == 1
    config = resolve_launch(parser.parse_args(
        ["--mode", "realtime", "--set", "ppc_controller/delay_compensation=0"]))
    assert config["ppc_controller"]["delay_compensation"] == 0
    config = resolve_launch(parser.parse_args([]))
    assert config["hydraulic_plant"]["command_delay"] == 0
    assert config["ppc_controller"]["delay_compensation"] == 0


@pytest.mark.parametrize("controller,duration", [("aappc", 0.01), ("pid", 0.5)])
def test_in_process_delay_applies_the_previous_command(controller, duration):
    """(AAPPC's default preset faults at 0.015 s with the delay: docs/REPRODUCTION.md.)"""
    config = resolve(controller=controller, scenario="step",
                     sets=["hydraulic_plant/command_delay=1"])
    run = simulate(config, duration)
    assert run.ok, run.status
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    applied = np.concatenate([[0.0], run["u"][:-1]])  # u_k computed, u_{k-1} applied
    y = []
    for u in applied:
        y.append(plant.state[0])
        plant.step(float(u))
    assert np.array_equal(np.array(y), run["y"])
    ideal = simulate(resolve(controller=controller, scenario="step"), duration)
    assert not np.array_equal(ideal["y"], run["y"])  # the delay changes the run


@pytest.mark.graph
def test_lockstep_with_delay_1_and_compensation_equals_simulate_bit_for_bit(tmp_path,
                                                                           ros_domain_id):
    """The controller node predicts and looks one reference sample ahead exactly as the
    compiled loop does (AAPPC, whose bounds would not survive the delay uncompensated), here
    with the sensor model and the estimated velocity on as well (the whole front end)."""
    from test_nodes_lockstep import Graph, check_identical

    out = tmp_path / "run"
    sets = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1"] + SENSORS
    graph = Graph(out, ros_domain_id, ["--duration", "0.5"]
                  + [a for s in sets for a in ("--set", s)])
    codes = graph.wait(90.0)
    assert set(codes.values()) == {0}, graph.logs()
    assert check_identical(out, graph.config, 0.5) > 0
    # the node's summary states what its prediction learned: the in-process loop's values
    # after the same states (0 .. N, the node answers the final state too)
    loop = loop_run(graph.config, 0.5)
    loop.advance(int(round(0.5 / loop.sample_time)) + 1, record=False)
    learned = (f"delay compensation learned load force {loop.predictor[_LOAD]:.6g} N, "
               f"flow scale {loop.predictor[_SCALE]:.6g}")
    assert loop.predictor[_SCALE] != 1.0  # the noisy sensors moved it
    assert learned in graph.log("ppc_controller"), graph.log("ppc_controller")



#: the realtime timing with a 100 Hz servo valve and the valve-lag term: two samples predicted
VALVE_REALTIME = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=2",
                  "hydraulic_plant/valve.natural_frequency=100.0",
                  "ppc_controller/valve_compensation.natural_frequency=100.0"]


@pytest.mark.graph
def test_lockstep_with_delay_1_and_the_valve_term_equals_simulate_bit_for_bit(tmp_path,
                                                                              ros_domain_id):
    """The controller node predicts two samples and looks two reference samples ahead
    exactly as the compiled loop does."""
    from test_nodes_lockstep import Graph, check_identical

    out = tmp_path / "run"
    graph = Graph(out, ros_domain_id, ["--duration", "0.5"]
                  + [a for s in VALVE_REALTIME for a in ("--set", s)])
    codes = graph.wait(90.0)
    assert set(codes.values()) == {0}, graph.logs()
    assert check_identical(out, graph.config, 0.5) > 0
