"""A burst of parameter sets into a running realtime graph: real SetParameters calls at 100 Hz.

The fault-injection case of issue 27: ``ros2 param set`` as fast as a script can send it, into
the composed graph under SCHED_FIFO (how a user runs realtime). The services and the change's
preparation run on each node's side thread (axis_common.side_work), the loop only swaps the
prepared vectors in; the loop's late commands are counted and shown (their change against a
bare run is a benchmark's, ``scripts/bench.sh param_burst``, not a timed assertion here).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from reliability_table import Case, record_case

pytestmark = [pytest.mark.faults, pytest.mark.serial]

CLIENT = Path(__file__).resolve().parent / "nodes" / "param_burst.py"
_FIELD = re.compile(r"(\w+)=([-+0-9.eE]+)")


def _client(domain_id: int, node: str, name: str, values: str, count: int,
            go: Path) -> subprocess.Popen:
    """The burst's client, started before the graph: it joins the domain before the run (a
    participant that joins a running realtime graph can stall it for up to a third of a
    second, docs/NODES.md, "Tools beside a running graph": not what this case measures) and
    bursts once ``go`` exists."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.Popen([sys.executable, str(CLIENT), node, name, "--values", values,
                             "--rate", "100", "--count", str(count), "--timeout", "60",
                             "--go-file", str(go)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=120)
    done = [ln for ln in out.splitlines() if ln.startswith("DONE ")]
    assert done, (proc.returncode, out[-500:], err[-1500:])
    return json.loads(done[0][5:])


def test_a_burst_of_sets_into_a_realtime_composed_run_is_applied_without_a_fault(
        tmp_path, ros_domain_id):
    from test_composed import _composed_graph

    count = 400  # 4 s at 100 Hz into an 8 s run
    go = tmp_path / "go"
    proc = _client(ros_domain_id, "/axis/ppc_controller", "k1", "314,313", count, go)
    graph = _composed_graph(tmp_path / "run", ros_domain_id,
                            ["--mode", "realtime", "--scenario", "sine", "--duration", "8"],
                            rt_priority=20)
    try:
        graph.wait_log("composed_node", "present: starting", 30.0)
        go.touch()
        client = _result(proc)
        codes = graph.wait(120.0)
    finally:
        graph.stop()
        if proc.poll() is None:
            proc.kill()
    log = graph.log("composed_node")
    summary = next(ln for ln in reversed(log.splitlines()) if "run finished:" in ln)
    fields = {k: float(v) for k, v in _FIELD.findall(summary.split("run finished:")[1])}
    revisions = [int(r) for r in re.findall(
        r"ppc_controller\]: parameter change \(revision (\d+)\) applied", log)]
    ok = (set(codes.values()) == {0} and client["answered"] == client["successful"] == count
          and bool(revisions) and revisions[-1] == count)
    late = 100.0 * fields.get("late", float("nan")) / max(fields.get("samples", 1.0), 1.0)
    record_case(Case(
        f"{count} ros2 param set calls at 100 Hz into ppc_controller k1", "realtime",
        "every set answered and applied (the last revision is the last set), the run ends "
        "with status 0 and no fault; the loop's late commands are counted",
        f"statuses {sorted(set(codes.values()))}; {client['successful']} of {count} sets ok "
        f"(answer median {client['latency_median_ms']:.1f} ms); last revision applied "
        f"{revisions[-1] if revisions else None}; late {late:.2f} %, safe samples "
        f"{fields.get('safe_samples', float('nan')):.0f}", ok))
    assert set(codes.values()) == {0}, graph.logs()
    assert client["sent"] == client["answered"] == client["successful"] == count, client
    # the coalesced log line of the last change names its revision: every set was applied
    assert revisions and revisions[-1] == count, revisions[-5:]
