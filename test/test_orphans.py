"""No orphans: every process of a run ends when the run does, with real processes and signals.

* SIGHUP to ``scripts/launch.sh`` (the terminal closed) stops every node, the recorder last
  with a finished file; the script exits 129.
* SIGKILL of ``scripts/launch.sh`` (untrappable): every node ends through its parent-death
  signal (``AXIS_PARENT_PID``, ``axis_common.node_support.arm_parent_death``), the recorder
  finishing its file.
* Nodes started by hand: SIGTERM to the plant ends the controller, the reference generator
  and the recorder, which closes its file within ``peer_lost_time`` (or on the plant's last
  status with ``fault = 3``).

"Left" is checked in /proc: no live (non-zombie) process whose command line holds the run's
unique output directory (every node of a launch.sh run has DIR/params.yaml or DIR/run (the bag) on
its command line), nor any pid the script reported starting.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from process_helpers import alive, processes_with, wait_text
from reliability_table import Case, record_case
from ros_helpers import REPO_ROOT, resolve_executable

pytest.importorskip("rclpy")

from axis_runtime import mcap_reader  # noqa: E402

# untimed: signals to lockstep graphs: no outcome depends on wall-clock timing
pytestmark = [pytest.mark.faults, pytest.mark.untimed]

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
CONFIG = str(REPO_ROOT / "config" / "default.yaml")


# ------------------------------------------------------------------------------- helpers
def _wait_gone(pids, marker: str, timeout_s: float) -> dict[int, str]:
    """Wait until none of ``pids`` and no process naming ``marker`` is alive; what is left."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = {pid: "" for pid in pids if alive(pid)}
        left.update(processes_with(marker))
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(0.1)


def _kill_leftovers(pids, marker: str) -> None:
    """Clean-up after a failure (old code): SIGKILL whatever of the run is left."""
    for pid in set(pids) | set(processes_with(marker)):
        if alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


def _launch(out: Path, domain_id: int) -> tuple[subprocess.Popen, Path]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    env.pop("AXIS_PARENT_PID", None)
    log = out.parent / "launch.out"
    # as from a terminal: SIGHUP at its default. A shell started with SIGHUP ignored (the test
    # run under nohup) cannot trap it, so launch.sh would never see the terminal close.
    inherited = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        with open(log, "w") as f:  # a file, not a pipe: the script must not block on its output
            proc = subprocess.Popen(["bash", LAUNCH, "--duration", "600", "--out", str(out),
                                     "--domain-id", str(domain_id)], env=env, stdout=f,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    finally:
        signal.signal(signal.SIGHUP, inherited)
    return proc, log


def _started_pids(log: Path) -> set[int]:
    return {int(m) for m in re.findall(r"started \S+ \(pid (\d+)\)", log.read_text())}


def _running_launch(tmp_path: Path, domain_id: int):
    out = tmp_path / "run"
    proc, log = _launch(out, domain_id)
    wait_text(out / "hydraulic_plant.log", "present: starting", 40.0)
    time.sleep(0.5)  # half a second of the run
    pids = _started_pids(log)
    assert len(pids) == 4, log.read_text()
    assert all(alive(pid) for pid in pids), log.read_text()
    return out, proc, log, pids


#: The plant, interrupted before the recorder, may get its last status (fault 3, interrupted)
#: out first: the recorder then ends on that, before its own signal arrives. Either is a
#: finished file.
INTERRUPTED_STATUS = "plant fault 3"


def _assert_finished_recording(out: Path, stopped_by: str) -> None:
    info = mcap_reader.recording_info(out / "run")
    assert not info.truncated, info  # summary and footer: the recorder closed the file
    counts = mcap_reader.read_metadata(out / "run")["counts"]
    assert counts["stopped_by"].startswith((stopped_by, INTERRUPTED_STATUS)), counts
    assert int(counts["/axis/state"]) > 0, counts


# ------------------------------------------------------------------------------- launch.sh
def _sighup(tmp_path: Path, domain_id: int, slow: str = "") -> tuple[int, str, Path]:
    """SIGHUP to a running launch.sh; with ``slow`` (a node's name) that node is held
    stopped (SIGSTOP) from just before the SIGHUP for SLOW_S, as a teardown that takes that
    long: launch.sh's status, its output, the run's directory."""
    out, proc, log, pids = _running_launch(tmp_path, domain_id)
    try:
        held = {int(m) for m in re.findall(rf"started {slow} \(pid (\d+)\)", log.read_text())}
        for pid in held:
            os.killpg(pid, signal.SIGSTOP)
        proc.send_signal(signal.SIGHUP)  # the terminal closed
        if held:
            time.sleep(SLOW_S)
            for pid in held:
                os.killpg(pid, signal.SIGCONT)
        try:
            code = proc.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            pytest.fail(f"launch.sh still running 30 s after SIGHUP:\n{log.read_text()}")
        left = _wait_gone(pids, str(out), 5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _kill_leftovers(pids, str(out))
    text = log.read_text()
    assert not left, f"left running after SIGHUP: {left}\n{text}"
    return code, text, out


#: longer than the recorder's peer_lost_time (3 s), shorter than launch.sh's SIGINT wait (5 s)
SLOW_S = 4.0


def _start_by_hand(out: Path, env: dict, nodes, procs: dict) -> None:
    """Each (name, package, executable, extra arguments) of ``nodes`` in its own session, as
    a user starts it (``ros2 run``), logging to ``out/NAME.log``, into ``procs``; the recorder
    is waited for until it records."""
    for name, pkg, exe, extra in nodes:
        with open(out / f"{name}.log", "w") as f:
            procs[name] = subprocess.Popen(
                [resolve_executable(pkg, exe), "--ros-args", "--params-file", CONFIG, *extra],
                env=env, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True)
        if name == "recorder":
            wait_text(out / "recorder.log", "recording ", 30.0)


def test_sighup_to_launch_stops_every_node_and_exits_129(tmp_path, ros_domain_id):
    code, text, out = _sighup(tmp_path, ros_domain_id)
    assert code == 129, text
    assert "HUP received: stopping every node (recorder last)" in text
    _assert_finished_recording(out, "SIGINT")  # stopped last, with SIGINT
    record_case(Case("SIGHUP to launch.sh (terminal closed)", "lockstep",
                     "every node stopped, the recorder last; file finished; status 129",
                     f"status {code}; 0 processes left; file finished", ok=True))


def test_a_slow_node_teardown_does_not_keep_the_recorder_past_its_peer_lost_time(
        tmp_path, ros_domain_id):
    """The reference generator ends 4 s after the SIGHUP (held stopped): the recorder still
    ends on launch.sh's SIGINT (or the plant's last status), not 3 s after the plant's
    publishers went, as if the plant had been lost (the failure this guards against)."""
    code, text, out = _sighup(tmp_path, ros_domain_id, slow="reference_gen")
    assert code == 129, text
    _assert_finished_recording(out, "SIGINT")


def test_sigkill_of_launch_leaves_no_node_running(tmp_path, ros_domain_id):
    out, proc, log, pids = _running_launch(tmp_path, ros_domain_id)
    try:
        proc.kill()  # SIGKILL: no trap runs; the nodes' parent-death signal must stop them
        proc.wait(timeout=10.0)
        left = _wait_gone(pids, str(out), 20.0)
    finally:
        _kill_leftovers(pids, str(out))
    assert not left, f"left running after SIGKILL of launch.sh: {left}\n{log.read_text()}"
    _assert_finished_recording(out, "SIGTERM")  # the recorder's parent-death SIGTERM
    record_case(Case("SIGKILL of launch.sh", "lockstep",
                     "every node ends by its parent-death signal, the recorder finishing its "
                     "file", "0 processes left; file finished", ok=True))


# ------------------------------------------------------------------------------- by hand
def test_sigterm_to_a_hand_started_plant_ends_every_peer_and_the_recording(tmp_path,
                                                                            ros_env):
    """No launch.sh (no AXIS_PARENT_PID): the plant's departure alone ends the others."""
    env = dict(ros_env)
    env.pop("AXIS_PARENT_PID", None)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    out = tmp_path / "byhand"
    out.mkdir()
    mcap = out / "run.mcap"
    nodes = [("recorder", "axis_runtime", "recorder_node",
              ["-p", f"output_path:={mcap}", "-p", "peer_lost_time:=2.0"]),
             ("reference_gen", "reference_gen", "reference_node", []),
             ("ppc_controller", "ppc_controller", "controller_node", []),
             ("hydraulic_plant", "hydraulic_plant", "plant_node",
              ["-p", "duration:=600.0", "-p", "wait_for_subscriber:=recorder"])]
    procs: dict[str, subprocess.Popen] = {}
    try:
        _start_by_hand(out, env, nodes, procs)
        wait_text(out / "hydraulic_plant.log", "present: starting", 40.0)
        time.sleep(1.0)
        procs["hydraulic_plant"].send_signal(signal.SIGTERM)
        codes = {}
        deadline = time.monotonic() + 20.0
        for name, proc in procs.items():
            try:
                codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                codes[name] = None
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    logs = {name: (out / f"{name}.log").read_text(errors="replace") for name in procs}
    assert all(code is not None for code in codes.values()), (codes, logs)
    assert codes["hydraulic_plant"] == 130, logs["hydraulic_plant"]
    assert not any(alive(p.pid) for p in procs.values())
    info = mcap_reader.recording_info(mcap)
    assert not info.truncated, (info, logs["recorder"])
    counts = mcap_reader.read_metadata(mcap)["counts"]
    # the plant's last status (fault 3, interrupted) if its context allowed, else the topic's
    # publisher gone for peer_lost_time
    assert counts["stopped_by"].startswith(("plant fault 3", "plant lost")), counts
    # without that last status the recorder cannot know the run's end arrived: status 5, said
    if counts["stopped_by"].startswith("plant lost"):
        assert codes["recorder"] == 5 and counts["end_missing"] == "1", (codes, counts)
        assert "went away before its final status" in logs["recorder"], logs["recorder"]
    else:
        assert codes["recorder"] == 0 and "end_missing" not in counts, (codes, counts)
    record_case(Case("SIGTERM to a hand-started plant", "lockstep",
                     "the controller, reference generator and recorder end by themselves; "
                     "the recorder closes its file (peer_lost_time); without the plant's "
                     "last status it exits 5 (the run's end unknown), else 0",
                     f"plant 130, recorder {codes['recorder']}; stopped_by "
                     f"'{counts['stopped_by'][:40]}'; 0 processes left", ok=True))


def test_a_controller_waiting_for_a_reference_ends_when_the_plant_leaves(tmp_path, ros_env):
    """The controller has the plant's state 0 and waits for its reference, which never comes
    (its reference topic remapped to one nobody publishes): the plant's SIGTERM ends the wait
    at once, not the 30 s ``input_timeout``. Seen under load in a clean-clone run: the first
    reference not there within the plant's first second, the plant's SIGTERM, and the
    controller still waiting 20 s later."""
    env = dict(ros_env)
    env.pop("AXIS_PARENT_PID", None)
    out = tmp_path / "byhand"
    out.mkdir()
    nodes = [("reference_gen", "reference_gen", "reference_node", []),
             ("ppc_controller", "ppc_controller", "controller_node",
              ["-r", "reference:=reference_nobody_publishes"]),
             ("hydraulic_plant", "hydraulic_plant", "plant_node", ["-p", "duration:=600.0"])]
    procs: dict[str, subprocess.Popen] = {}
    try:
        _start_by_hand(out, env, nodes, procs)
        wait_text(out / "hydraulic_plant.log", "present: starting", 40.0)
        time.sleep(1.0)  # the controller has state 0 and waits for reference 0
        procs["hydraulic_plant"].send_signal(signal.SIGTERM)
        assert procs["hydraulic_plant"].wait(timeout=20) == 130
        sent = time.monotonic()
        code = procs["ppc_controller"].wait(timeout=25)
        waited = time.monotonic() - sent
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    log = (out / "ppc_controller.log").read_text(errors="replace")
    assert "first state received" not in log, log  # it never commanded: it did wait
    assert "the plant left without a final status while sample 0 waited for its reference" \
        in log, log
    # the plant's participant is gone within DDS's departure notice, far within 30 s
    assert code != 0 and waited < 15.0, (code, waited, log)
