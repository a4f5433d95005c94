"""Realtime mode: the plant steps on a 2 kHz wall-clock schedule and reports lateness and jitter.

A 3 s run of the whole graph with the recorder. The closed loop is the AAC law holding r = 0
with the valve command limited to 0.2 V: a command that comes late is replaced by the previous
one (zero-order hold), and on this shared 2-core machine a stall of tens of milliseconds
happens; the default AAPPC set-up tolerates stalls up to about 10 ms (measured in process), this
one about 100 ms, so the test checks the mode and its reports rather than the machine's
scheduling. What the plant reports: late and missing commands, step period p50/p99/max in every
``/axis/plant_status`` and in its last log line. The test checks that the counts are consistent
(status rows, log line) and account for the recording (every step that did not apply its
command counted late, every command never sent counted missing); the timing figures
themselves (period, late %, wall against sample time) are ``scripts/bench.sh realtime``'s.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("rclpy")

from axis_common.contract import PLANT_LOG  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from test_nodes_lockstep import NODES, Graph, unique_rows  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.serial]  # realtime runs: timing measured

DURATION = 3.0
SAMPLES = int(DURATION / 5e-4)


def test_realtime_run_reports_late_commands_and_jitter(tmp_path, ros_domain_id):
    graph = Graph(tmp_path / "run", ros_domain_id,
                  ["--mode", "realtime", "--duration", str(DURATION), "--controller", "aac",
                   "--scenario", "constant", "--set", "ppc_controller/valve_command_limit=0.2"])
    codes = graph.wait(60.0)
    assert codes == {name: 0 for name in NODES}, graph.logs()

    arrays = mcap_reader.read_arrays(tmp_path / "run" / "run.mcap")
    status = arrays["/axis/plant_status"]
    rows = [dict(zip(status.fields, row)) for row in status.data]
    final = rows[-1]
    assert final["finished"] == 1.0 and final["fault"] == 0.0
    assert final["k"] == SAMPLES and final["states_published"] in (SAMPLES + 1, SAMPLES + 2)
    assert len(rows) >= DURATION  # one per second of sample time plus the final one
    late, missing = final["late_commands"], final["missing_commands"]
    p50, p99, pmax = final["period_p50"], final["period_p99"], final["period_max"]
    assert 0 < p50 <= p99 <= pmax, final  # the figures themselves: scripts/bench.sh realtime
    # the counters only grow, and a missing command is one of the late ones, in every status
    counts = np.array([(r["late_commands"], r["missing_commands"]) for r in rows])
    assert (np.diff(counts, axis=0) >= 0).all() and (counts[:, 1] <= counts[:, 0]).all(), counts
    assert final["limit_samples"] == 0, final  # limit_action = stop: a limit is a fault
    plant_log = graph.log("hydraulic_plant")
    match = re.search(r"run finished: samples=(\d+) sim_time=\S+ s wall=\S+ s .*"
                      r"late=(\d+) missing=(\d+) safe_samples=(\d+)", plant_log)
    assert match, plant_log
    assert [int(g) for g in match.groups()] == [SAMPLES, late, missing, final["safe_samples"]], \
        (match.group(0), final)
    on_schedule = re.search(r"late_on_schedule=(\d+)", match.group(0))
    assert on_schedule is None or int(on_schedule.group(1)) <= late, match.group(0)
    # every late command accounted, from the recording: the controller's commands against
    # what the plant applied at each step (command j is due at the step j + d -> j + d + 1)
    d = int(graph.config["hydraulic_plant"]["command_delay"])
    answered = re.search(r"answered (\d+) states", graph.log("ppc_controller"))
    commands = arrays["/axis/valve_command"].data
    assert answered and int(answered.group(1)) == len(commands), graph.log("ppc_controller")
    sent = dict(zip(commands[:, 0].astype(int), commands[:, 2]))
    logged = arrays["/axis/plant_log"].data
    np.testing.assert_array_equal(logged[:, 0], np.arange(SAMPLES + 1))
    applied = logged[:SAMPLES, PLANT_LOG.fields.index("u")]
    assert np.isfinite(applied).all() and (applied[:d] == 0.0).all()
    unsent = [k for k in range(d, SAMPLES) if k - d not in sent]
    other = [k for k in range(d, SAMPLES) if k - d in sent and applied[k] != sent[k - d]]
    # a command never sent is late and missing; a step that did not apply its command was
    # late (the valve held the previous command) or stale (the safe command 0 V)
    assert len(unsent) <= missing <= late, (len(unsent), missing, late)
    assert len(unsent) + len(other) <= late + final["safe_samples"], \
        (len(unsent), len(other), late, final["safe_samples"])
    safe = final["safe_samples"] > 0  # after 0 V (stale), the held command is the one before
    before, prior = [], 0.0
    for value in applied:
        before.append(prior)
        prior = value if value != 0.0 else prior
    wrong = [k for k in unsent + other if applied[k] != applied[k - 1]
             and not (safe and applied[k] in (0.0, before[k]))]
    assert not wrong, f"steps that neither applied their command nor held the last: {wrong[:9]}"
    # the recording holds every state
    np.testing.assert_array_equal(unique_rows(arrays["/axis/state"].data)[:, 0],
                                  np.arange(SAMPLES + 1))
    print(f"realtime 3 s: late {late:.0f} ({100 * late / SAMPLES:.2f} %; {len(unsent)} never "
          f"sent, {len(other)} seen applied late), missing {missing:.0f}, period p50 "
          f"{p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms, max {pmax * 1e3:.3f} ms")
