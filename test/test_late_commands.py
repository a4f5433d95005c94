"""Late commands and the predictor: a step the plant did not take with the command it was sent
teaches the delay predictor nothing (state contract field ``command_applied``).

* Open loop, with a plant that is exactly the controller's model: every step taken with the
  command sent is predicted bit for bit, so the estimates stay at their nominal values however
  many other steps held an older command, when those steps are flagged (0); unflagged, the
  held steps move both estimates. With a late sensor the flag is taken a sample later.
* In the closed loop (realtime timing: one sample of command delay, compensated): bursts of
  late commands (the valve holding the last command for 10 ms at a time, 5 % of the
  samples) leave the flow scale at its nominal value when flagged; unflagged they drive it
  away, and the run leaves a prescribed bound.
"""
from __future__ import annotations

import numpy as np
import pytest

from axis_runtime.config import resolve
from axis_offline.closed_loop import RING_APPLIED, RING_FIFO
from axis_offline.simulation import loop_run
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.predictor import PREDICTOR_VECTOR, Predictor, model_values
from ppc_controller.registry import core_group

pytestmark = pytest.mark.unit

_LOAD = PREDICTOR_VECTOR.index("load_force")
_SCALE = PREDICTOR_VECTOR.index("flow_scale")


def _open_loop(late: set[int], flag: bool, measurement_delay: int = 0):
    """The predictor against an exact-model plant, 600 samples of a 5 Hz command; the steps
    ``k -> k+1`` for ``k`` in ``late`` hold the command applied before (a late command).
    ``command_applied`` of state ``k+1`` says so when ``flag``. With ``measurement_delay``
    the predictor gets the state of the sample before (from sample 1 on), and the flag of the
    step into the present one, as the plant publishes it."""
    values = core_group("aappc").preset("default")
    values.update(delay_compensation=1, measurement_delay=measurement_delay,
                  delay_compensation_start="nominal")
    plant = HydraulicPlant({**PLANT_CORE.preset("default"), **model_values(values)})
    predictor = Predictor(values)
    T = plant.sample_time
    states, flags = [plant.state], [1.0]
    in_flight = held = 0.0
    for k in range(600):
        if k >= measurement_delay:  # (the late sensor's first state is the state of 0)
            predictor.predict(k * T, *states[k - measurement_delay], flags[-1])
        u = held if k in late else in_flight
        plant.step(u)
        held = u
        states.append(plant.state)
        flags.append(0.0 if (flag and k in late) else 1.0)
        in_flight = 0.2 * np.sin(2 * np.pi * 5.0 * k * T)
        predictor.sent(in_flight)
    return predictor.vector[_LOAD], predictor.vector[_SCALE]


LATE = {k for start in (100, 230, 400) for k in range(start, start + 12)} | {50, 333, 501}


@pytest.mark.parametrize("measurement_delay", [0, 1])
def test_flagged_late_steps_leave_the_estimates_nominal(measurement_delay):
    assert _open_loop(set(), True, measurement_delay) == (300.0, 1.0)  # exact: nothing learned
    assert _open_loop(LATE, True, measurement_delay) == (300.0, 1.0)
    load, scale = _open_loop(LATE, False, measurement_delay)
    assert load != 300.0 and scale != 1.0  # unflagged, the held steps are taken as model error


def _closed_loop(seed: int, flag: bool, seconds: float = 4.0):
    """AAPPC with realtime timing in process; bursts of 20 late commands (5 % of the
    samples): (fault or None, flow scale at the end)."""
    cfg = resolve("default", sets=["hydraulic_plant/command_delay=1",
                                   "ppc_controller/delay_compensation=1"], scenario="sine")
    run = loop_run(cfg, seconds)
    rng = np.random.default_rng(seed)
    left, mark = 0, False
    for k in range(int(round(seconds / cfg.controller["sample_time"]))):
        before = run.ring[RING_FIFO]  # the command the step k -> k+1 applies
        _rows, fault = run.advance(k + 1, record=False)
        if fault is not None:
            return fault, run.predictor[_SCALE]
        if mark and flag:  # the step k -> k+1 held the command: state k+1 says so
            run.ring[RING_APPLIED] = 0.0
        mark = False
        if left == 0 and rng.random() < 0.05 / 20:
            left = 20
        if left:  # command k comes late: the next step holds the one before
            run.ring[RING_FIFO] = before
            mark, left = True, left - 1
    return None, run.predictor[_SCALE]


@pytest.mark.parametrize("seed", [1, 6])
def test_flagged_bursts_of_late_commands_keep_the_flow_scale(seed):
    fault, scale = _closed_loop(seed, True)
    assert fault is None and abs(scale - 1.0) < 1e-3, (fault, scale)
    fault, scale = _closed_loop(seed, False)
    assert fault is not None or abs(scale - 1.0) > 0.05, (fault, scale)
