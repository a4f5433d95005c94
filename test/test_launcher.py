"""The launcher (axis_runtime.launcher, behind scripts/launch.sh): its pure parts, and real
processes for the ``ros2 run`` path and for the signal handling without DDS.

* :func:`graph_plan`: which nodes start, in which order, with which ``--ros-args``, for every
  mode (recorded or not, composed or not, with the live bridge);
* :func:`node_argv` / :func:`rt_prefix`: ``ros2 run``, the installed executable, ``chrt -f N``
  for the graph's nodes only, ``PPC_NODE_WRAPPER`` first;
* the exit-status mapping (a signal's death as 128 + N, ``kill -l`` names, the interrupt
  statuses, what each node status is called);
* ``ros2 run axis_runtime launch --help`` through the ament index;
* launches whose "nodes" are ``PPC_NODE_WRAPPER`` processes that never touch DDS: SIGINT while
  the launcher waits stops and reaps every one (escalating to SIGTERM for one that ignores
  SIGINT) and exits 130; a node that exits 3 or is SIGKILLed stops the others, is named with
  the tail of its log, and its status (3, 137) is the launcher's.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from process_helpers import alive, wait_text
from ros_helpers import resolve_executable

from axis_runtime.launch_config import Launch, build_parser, prepare
from axis_runtime.launch_processes import (FASTDDS_PROFILE, READY_LIVE, Interrupts, describe,
                                           exit_status, graph_plan, node_argv, plant_name,
                                           rt_prefix, signal_name, spawn_error_status,
                                           summary_field)

pytestmark = pytest.mark.unit

GRAPH_NODES = {"reference_gen": ("reference_gen", "reference_node"),
               "ppc_controller": ("ppc_controller", "controller_node"),
               "hydraulic_plant": ("hydraulic_plant", "plant_node"),
               "composed_node": ("axis_runtime", "composed_node")}
BESIDE = {"recorder": ("axis_runtime", "recorder_node"),
          "live_bridge": ("axis_runtime", "live_bridge")}


def _launch(tmp_path: Path, **changes) -> Launch:
    base = dict(out=tmp_path, params=tmp_path / "params.yaml", mode="lockstep", duration=1.0,
                samples=2000, sample_time=5e-4, domain_id=None, record=True,
                labels="scenario=step", namespace="/axis", run_id="012345678901", live=None,
                compose=False, managed=False, rt_priority=0, keep_awake=False)
    return Launch(**{**base, **changes})


# ------------------------------------------------------------------------------- the plan
def test_default_plan_is_recorder_then_reference_controller_plant(tmp_path):
    launch = _launch(tmp_path)
    plan = graph_plan(launch, ("-p", "queue_depth:=5"))
    assert [s.name for s in plan] == ["recorder", "reference_gen", "ppc_controller",
                                      "hydraulic_plant"]
    ros = ("--ros-args", "-r", "__ns:=/axis", "--params-file", str(tmp_path / "params.yaml"))
    recorder = plan[0]
    assert (recorder.pkg, recorder.exe) == BESIDE["recorder"]
    assert recorder.args == (*ros, "-p", f"output_path:={tmp_path}/run",
                             "-p", f"run_config:={tmp_path / 'params.yaml'}",
                             "-p", "run_id:='012345678901'",  # quoted: stays a string
                             "-p", "queue_depth:=5")
    assert recorder.ready == ("recording ", "the recorder")
    assert not recorder.first  # waited for once the others are started too
    for spec in plan[1:]:
        assert (spec.pkg, spec.exe) == GRAPH_NODES[spec.name]
        assert spec.args == ros and spec.ready is None
    assert plant_name(launch.compose) == "hydraulic_plant"


def test_plan_without_recorder_composed_and_live(tmp_path):
    assert [s.name for s in graph_plan(_launch(tmp_path, record=False))] == [
        "reference_gen", "ppc_controller", "hydraulic_plant"]
    launch = _launch(tmp_path, compose=True, live=0, namespace="/cell2")
    plan = graph_plan(launch)
    assert [s.name for s in plan] == ["live_bridge", "recorder", "composed_node"]
    bridge = plan[0]
    assert bridge.args == ("--ros-args", "-r", "__ns:=/cell2", "-p", "port:=0")  # no params
    assert bridge.ready == (READY_LIVE, "the live bridge") and bridge.first  # before the rest
    assert plan[2].args[:3] == ("--ros-args", "-r", "__ns:=/cell2")
    assert plant_name(launch.compose) == "composed_node"
    assert [s.name for s in graph_plan(_launch(tmp_path, compose=True, record=False))] == [
        "composed_node"]


def test_ready_text_is_the_bridges_own():
    pytest.importorskip("foxglove")
    from axis_runtime.live_bridge import READY_TEXT

    assert READY_LIVE == READY_TEXT


# ------------------------------------------------------------------------------- argv
def test_rt_prefix_is_for_the_graphs_nodes_only():
    for pkg, exe in GRAPH_NODES.values():
        assert rt_prefix(pkg, exe, 20) == ["chrt", "-f", "20"]
        assert rt_prefix(pkg, exe, 0) == []
    for pkg, exe in BESIDE.values():
        assert rt_prefix(pkg, exe, 20) == []


@pytest.mark.parametrize("name", [*GRAPH_NODES, *BESIDE])
def test_node_argv_in_each_mode(name):
    pkg, exe = {**GRAPH_NODES, **BESIDE}[name]
    path, args = f"/ws/install/{pkg}/lib/{pkg}/{exe}", ("--ros-args", "-r", "__ns:=/axis")
    assert node_argv(name, pkg, exe, args, path) == [path, *args]
    assert node_argv(name, pkg, exe, args, path, use_ros2=True) == ["ros2", "run", pkg, exe,
                                                                    *args]
    fifo = node_argv(name, pkg, exe, args, path, priority=20, use_ros2=True)
    if name in GRAPH_NODES:  # chrt runs the executable itself, not ros2 run
        assert fifo == ["chrt", "-f", "20", path, *args]
    else:
        assert fifo == ["ros2", "run", pkg, exe, *args]
    # the wrapper comes first: WRAPPER NAME EXECUTABLE ARGS, no chrt, no ros2
    assert node_argv(name, pkg, exe, args, path, priority=20, wrapper=" prof  -o x ",
                     use_ros2=True) == ["prof", "-o", "x", name, path, *args]
    assert node_argv(name, pkg, exe, args, path, wrapper="   ") == [path, *args]


# ------------------------------------------------------------------------------- statuses
@pytest.mark.parametrize("returncode,status", [(0, 0), (1, 1), (4, 4), (5, 5), (130, 130),
                                               (-2, 130), (-9, 137), (-15, 143), (-1, 129)])
def test_exit_status_is_the_shells(returncode, status):
    assert exit_status(returncode) == status


def test_signal_names_are_those_of_kill_l():
    numbers = [1, 2, 6, 9, 15, 17, 31, 32, 33, 34, 35, 49, 50, 63, 64, 65, 100]
    for n in numbers:
        assert signal_name(n) == {1: "HUP", 2: "INT", 6: "ABRT", 9: "KILL", 15: "TERM",
                                  17: "CHLD", 31: "SYS", 32: "", 33: "", 34: "RTMIN",
                                  35: "RTMIN+1", 49: "RTMIN+15", 50: "RTMAX-14",
                                  63: "RTMAX-1", 64: "RTMAX", 65: "65", 100: "100"}[n], n


def test_describe_names_each_status(tmp_path):
    assert describe(1, tmp_path) == "exited with status 1"
    assert describe(3, tmp_path) == "exited with status 3"
    assert describe(137, tmp_path) == "was killed by signal KILL (status 137)"
    assert describe(4, tmp_path).startswith("stopped on a message of another run (status 4")
    assert describe(5, tmp_path) == "reported an incomplete recording (status 5): "
    (tmp_path / "recorder.log").write_text("x lost_total=3 samples y\n"
                                           "[FATAL] recording incomplete: lost_total=12 "
                                           "samples never reached\n")
    assert describe(5, tmp_path) == ("reported an incomplete recording (status 5): "
                                     "lost_total=12 samples")


def test_interrupt_and_spawn_statuses():
    assert Interrupts.STATUS == {"INT": 130, "TERM": 143, "HUP": 129}
    assert spawn_error_status(FileNotFoundError(2, "x")) == 127
    assert spawn_error_status(PermissionError(13, "x")) == 126


def test_summary_fields():
    line = ("run finished: samples=2000 sim_time=1.0 s wall=0.71 s realtime_ratio=1.41 "
            "late=3 missing=0 period_p50=0.5 period_p99=0.61 period_max=1.2")
    assert summary_field(line, "samples") == "2000"
    assert summary_field(line, "wall") == "0.71"
    assert summary_field(line, "late") == "3" and summary_field(line, "period_max") == "1.2"
    assert summary_field(line, "period") == "" and summary_field("", "samples") == ""
    assert summary_field("run finished: samples=1 samples=2", "samples") == "2"


def test_fastdds_profile_announces_every_quarter_second_and_beats_every_tenth():
    root = ET.fromstring(FASTDDS_PROFILE)
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    lease = root.find(".//p:leaseAnnouncement", ns)
    assert (lease.find("p:sec", ns).text, lease.find("p:nanosec", ns).text) == ("0",
                                                                                "250000000")
    assert root.find("p:participant", ns).get("is_default_profile") == "true"
    # writers announce their state (heartbeat) every 0.1 s: a node's wait for its readers'
    # acknowledgements at its end, and a repair after a pause, take about that
    writer = root.find("p:data_writer", ns)
    period = writer.find("p:times/p:heartbeatPeriod", ns)
    assert writer.get("is_default_profile") == "true"
    assert (period.find("p:sec", ns).text, period.find("p:nanosec", ns).text) == ("0",
                                                                                 "100000000")


def test_rt_priority_check_leaves_the_callers_policy_as_it_was():
    """The SCHED_FIFO probe runs in the launcher's own process now: allowed or refused, the
    policy is the one it had."""
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    try:
        build_parser().parse_args(["--rt-priority", "10"])
    except SystemExit as exc:  # refused: this user may not use SCHED_FIFO
        assert exc.code == 2
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_prepare_writes_params_and_returns_the_run(tmp_path):
    out = tmp_path / "run"
    launch = prepare(["--duration", "2", "--out", str(out), "--no-record", "--compose",
                      "--live", "0", "--run-id", "r1"])
    assert isinstance(launch, Launch) and (out / "params.yaml").is_file()
    assert (launch.out, launch.params) == (out.resolve(), (out / "params.yaml").resolve())
    assert (launch.samples, launch.record, launch.compose, launch.live, launch.run_id) == (
        4000, False, True, 0, "r1")
    assert prepare(["--out", str(out)]) == 2  # already holds a run


# ------------------------------------------------------------------------------- processes
@pytest.mark.graph
def test_ros2_run_axis_runtime_launch_help(ros_env, tmp_path):
    """What ``ros2 run axis_runtime launch --help`` executes: usage, status 0, nothing
    written."""
    path = resolve_executable("axis_runtime", "launch")
    proc = subprocess.run([path, "--help"], env=ros_env, cwd=tmp_path, capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: launch.sh"), proc.stdout
    for option in ("--no-record", "--compose", "--rt-priority", "--keep-cpus-awake", "--live"):
        assert option in proc.stdout, option
    assert list(tmp_path.iterdir()) == []
    bad = subprocess.run([path, "--bogus"], env=ros_env, cwd=tmp_path, capture_output=True,
                         text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert bad.returncode == 2 and "unrecognized arguments: --bogus" in bad.stderr
    assert "Traceback" not in bad.stderr and list(tmp_path.iterdir()) == []


#: PPC_NODE_WRAPPER (NAME EXECUTABLE ARGS...): no node runs; the recorder says it is ready,
#: the node $IGNORE_INT ignores SIGINT, the node $FAIL_NODE runs $FAIL_HOW, all others wait
WRAPPER = """#!/bin/bash
name=$1
[ "$name" = "${IGNORE_INT:-}" ] && trap '' INT
echo "$name pretending"
[ "$name" = recorder ] && echo "recording 0 topics"
if [ "$name" = "${FAIL_NODE:-}" ]; then echo "boom"; eval "$FAIL_HOW"; fi
exec sleep 600
"""


def _start_pretend(tmp_path: Path, env: dict, **extra: str):
    wrapper = tmp_path / "wrapper.sh"
    wrapper.write_text(WRAPPER)
    wrapper.chmod(0o755)
    env = dict(env, PPC_NODE_WRAPPER=str(wrapper), **extra)
    env.pop("AXIS_PARENT_PID", None)
    out, log = tmp_path / "run", tmp_path / "launch.out"
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "axis_runtime.launcher", "--out",
                                 str(out), "--duration", "600"], env=env, stdout=f,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return proc, out, log


def _started(log: Path) -> dict[str, int]:
    return {m[0]: int(m[1]) for m in re.findall(r"started (\S+) \(pid (\d+)\)",
                                                 log.read_text())}


def _end(proc: subprocess.Popen, pids) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    for pid in pids:
        if alive(pid):
            os.killpg(pid, signal.SIGKILL)


@pytest.mark.graph
def test_sigint_while_waiting_stops_and_reaps_every_child(tmp_path, ros_env):
    proc, out, log = _start_pretend(tmp_path, ros_env, IGNORE_INT="ppc_controller")
    pids: dict[str, int] = {}
    try:
        wait_text(log, "started hydraulic_plant", 60.0)
        pids = _started(log)
        assert set(pids) == {"recorder", "reference_gen", "ppc_controller", "hydraulic_plant"}
        for name, pid in pids.items():  # each leads its own process group
            assert os.getpgid(pid) == pid, name
        wait_text(out / "ppc_controller.log", "pretending", 30.0)  # its trap is set
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        _end(proc, pids.values())
    text = log.read_text()
    assert code == 130, text
    assert "INT received: stopping every node (recorder last)" in text, text
    assert "still running after SIGINT: ppc_controller: sending SIGTERM" in text, text
    assert not [name for name, pid in pids.items() if alive(pid)], text
    assert "Traceback" not in text and f"parameters: {out.resolve()}/params.yaml" in text
    assert (out / "fastdds.xml").read_text() == FASTDDS_PROFILE


@pytest.mark.graph
@pytest.mark.parametrize("how,status,says", [
    ("exit 3", 3, "exited with status 3"),
    ("kill -KILL $$", 137, "was killed by signal KILL (status 137)")])
def test_a_failing_node_stops_the_others_and_gives_its_status(tmp_path, ros_env, how, status,
                                                              says):
    proc, out, log = _start_pretend(tmp_path, ros_env, FAIL_NODE="ppc_controller",
                                    FAIL_HOW=how)
    try:
        code = proc.wait(timeout=60)
    finally:
        _end(proc, _started(log).values())
    text, pids = log.read_text(), _started(log)
    assert code == status, text
    assert f"ERROR: node ppc_controller {says}; stopping the others. Last lines of " \
           f"{out.resolve()}/ppc_controller.log:" in text, text
    assert "\n    boom\n" in text, text  # the tail of its log
    assert not [name for name, pid in pids.items() if alive(pid)], text
    assert "Traceback" not in text and "done:" not in text
