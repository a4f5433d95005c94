"""Realtime mode: the plant steps on a 2 kHz wall-clock schedule and reports lateness and jitter.

A 3 s run of the whole graph with the recorder. The closed loop is the AAC law holding r = 0
with the valve command limited to 0.2 V: a command that comes late is replaced by the previous
one (zero-order hold), and on this shared 2-core machine a stall of tens of milliseconds
happens; the default AAPPC set-up tolerates stalls up to about 10 ms (measured in process), this
one about 100 ms, so the test checks the mode and its reports rather than the machine's
scheduling. What the plant reports: late and missing commands, step period p50/p99/max in every
``/axis/plant_status`` and in its last log line.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("rclpy")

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
    assert 0 <= missing <= late < SAMPLES
    p50, p99, pmax = final["period_p50"], final["period_p99"], final["period_max"]
    # absolute deadlines: the median period is the sample time, whatever the load
    assert 0.4e-3 <= p50 <= 0.6e-3, final
    assert p50 <= p99 <= pmax, final
    # the schedule kept up with the wall clock (no drift)
    match = re.search(r"run finished: samples=(\d+) sim_time=\S+ s wall=(\S+) s",
                      graph.log("hydraulic_plant"))
    assert match and int(match.group(1)) == SAMPLES, graph.log("hydraulic_plant")
    assert abs(float(match.group(2)) - DURATION) < 0.2, match.group(0)
    assert f"late={int(late)} missing={int(missing)}" in graph.log("hydraulic_plant")
    # the recording holds every state
    np.testing.assert_array_equal(unique_rows(arrays["/axis/state"].data)[:, 0],
                                  np.arange(SAMPLES + 1))
    print(f"realtime 3 s: late {late:.0f} ({100 * late / SAMPLES:.2f} %), missing "
          f"{missing:.0f}, period p50 {p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms, "
          f"max {pmax * 1e3:.3f} ms")
