"""Fail-safe: a node that dies or faults never leaves the valve open (real processes).

* Realtime, the controller SIGKILLed: after ``safe_command_timeout`` the plant applies the safe
  command u = 0 V (valve centred), logs it and counts ``safe_samples`` in its status; the
  piston stays inside its stroke (no end-stop fault) to the end of the run.
* Realtime, the controller faulting on a bound (the plant starts 1 mm off, outside Phi_1(0)):
  it sends the safe command for that sample and stops; the plant goes on with 0 V, no end stop.
* ``bound_policy = clamp``: the same start goes on with chi clamped just inside +-1 and every
  clamped sample counted in the diagnostics; the metrics still say the bound was left.
"""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from axis_common.contract import PLANT_STATUS  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from axis_runtime.config import resolve  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402
from reliability_table import Case, record_case  # noqa: E402
from test_nodes_lockstep import Graph  # noqa: E402

pytestmark = pytest.mark.faults

REALTIME = ["--mode", "realtime", "--duration", "4", "--controller", "aac", "--scenario",
            "constant", "--set", "ppc_controller/valve_command_limit=0.2"]


def _final_status(out) -> dict:
    status = mcap_reader.read_arrays(out / "run.mcap")["/axis/plant_status"]
    return dict(zip(status.fields, status.data[-1]))


@pytest.mark.slow
def test_a_killed_controller_leaves_the_valve_centred(tmp_path, ros_domain_id):
    graph = Graph(tmp_path / "run", ros_domain_id, REALTIME)
    graph.wait_log("hydraulic_plant", "present: starting", 60.0)
    time.sleep(1.0)
    graph.procs["ppc_controller"].send_signal(signal.SIGKILL)
    codes = graph.wait(60.0)
    plant_log = graph.log("hydraulic_plant")
    assert codes["hydraulic_plant"] == 0, plant_log  # the run ends normally, no end stop
    assert "applying the safe command u = 0 V (valve centred)" in plant_log, plant_log
    final = _final_status(tmp_path / "run")
    assert final["finished"] == 1.0 and final["fault"] == 0.0
    assert final["safe_samples"] > 1000  # about the last 3 s of 4 at 2 kHz
    record_case(Case("SIGKILL ppc_controller, nodes started by hand (no launch.sh)", "realtime",
                     "after safe_command_timeout the plant applies u = 0 V and finishes the "
                     "run: no end stop, safe_samples counted",
                     f"plant status 0, fault 0, safe_samples {int(final['safe_samples'])}",
                     ok=True))


def test_a_controller_fault_sends_the_safe_command_before_it_stops(tmp_path, ros_domain_id):
    # 2 Phi_1(0) off: chi_1 = 2 at sample 0, whatever the preset's bound (a start inside the
    # bound let the law drive the axis until a later fault, an end stop when commands were late)
    offset = 2 * resolve("default").controller["phi1_initial"]
    graph = Graph(tmp_path / "run", ros_domain_id,
                  ["--mode", "realtime", "--duration", "2", "--set",
                   f"hydraulic_plant/initial_position={offset!r}"])
    codes = graph.wait(60.0)
    assert codes["ppc_controller"] == 1, graph.log("ppc_controller")
    assert "sent the safe command u = 0 V for this sample" in graph.log("ppc_controller")
    assert codes["hydraulic_plant"] == 0, graph.log("hydraulic_plant")
    arrays = mcap_reader.read_arrays(tmp_path / "run" / "run.mcap")
    command = arrays["/axis/valve_command"].data
    assert command.shape[0] >= 1 and command[-1][2] == 0.0  # the last command: 0 V
    assert _final_status(tmp_path / "run")["fault"] == 0.0  # no end stop
    assert PLANT_STATUS.index("safe_samples") > 0
    record_case(Case("controller fault on a bound (plant 2 Phi_1(0) off)", "realtime",
                     "the controller sends u = 0 V for that sample and exits 1; the plant goes "
                     "on with the valve centred, no end stop",
                     f"controller 1, plant 0, last command {command[-1][2]:g} V, fault 0",
                     ok=True))


@pytest.mark.unit
def test_clamp_policy_goes_on_and_counts_every_clamped_sample():
    sets = ["hydraulic_plant/initial_position=0.001"]
    faulted = simulate(resolve(controller="aappc", scenario="step", sets=sets), 1.0)
    assert not faulted.ok and "prescribed bound violated" in faulted.status
    clamped = simulate(resolve(controller="aappc", scenario="step",
                               sets=sets + ["ppc_controller/bound_policy=clamp"]), 1.0)
    # the law goes on past the violation (no bound fault); it keeps the run, not its
    # performance: from this start it saturates, and the safety guard stops the run on its
    # velocity limit (3 ms in) before the piston reaches its end stop
    assert "prescribed bound violated" not in clamped.status, clamped.status
    assert clamped.status.startswith("velocity limit: |v| = "), clamped.status
    assert clamped.fault_time < faulted.fault_time + 0.01
    assert len(clamped["chi1"]) > 1
    counted = clamped["bound_violations"]
    outside = np.any(np.abs(np.column_stack([clamped["chi1"], clamped["chi2"],
                                             clamped["chi3"]])) >= 1.0, axis=1)
    assert counted[-1] == np.count_nonzero(outside) > 0  # every clamped sample, once
    assert clamped.metrics["bounds_held"] is False and max(clamped.metrics["max_abs_chi"]) >= 1
