"""A node's end, provoked on purpose: signals while it ends, a reader that never acknowledges,
the launcher's escalation, the last samples of a run that never reach the recorder.

Each case is one that failed once in the suite without a cause being found, made to happen
every time:

* a SIGINT while a node is already ending (the launcher stopping the others while they end by
  themselves on the plant's final status; Ctrl-C twice): the node ends with status 130, no
  traceback, within a second. It used to raise a second KeyboardInterrupt inside the teardown
  and in the interpreter's exit: a death by SIGINT (status -2), or the finalization with the
  side thread still inside rclpy's executor: ``terminate called without an active
  exception`` (SIGABRT, status 134), or a node that hangs there and needs SIGKILL;
* a SIGINT while the plant waits for the acknowledgements of a stopped recorder after its run:
  answered at once (it used to wait out a 5 s ``wait_for_all_acked`` that holds the GIL);
* the launcher stopping a recorder that needs its own bound to end (drain, file, the
  teardown's last resort): not SIGKILLed before (it was after 8 s: launch.sh status 137);
* a run whose final status names a sample the recorder never got: counted as lost, exit 5
  (it used to close the file short and exit 0), and a recorder stalled while the run ends
  never exits 0 with samples missing.

Marker ``faults`` (signals and stopped processes; serial). Every case goes into the
reliability table.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from process_helpers import alive, wait_text
from reliability_table import Case, record_case
from ros_helpers import REPO_ROOT, resolve_executable

pytest.importorskip("rclpy")

from axis_common.codec import RawArray, decode_rows  # noqa: E402
from axis_common.contract import PLANT_STATUS, STATE  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402

pytestmark = pytest.mark.faults

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
#: what a crash or an interrupted exit leaves in a node's output
CRASH_TEXT = ("Traceback", "terminate called", "Fatal Python error", "Aborted")


def _start(argv: list[str], env: dict, log: Path) -> subprocess.Popen:
    with open(log, "w") as f:
        return subprocess.Popen(argv, env=env, stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


# ------------------------------------------------------------------ signals while a node ends
@pytest.mark.parametrize("pkg,exe,ready", [
    ("reference_gen", "reference_node", "scenario"),
    ("ppc_controller", "controller_node", "waiting for"),
    ("axis_runtime", "composed_node", "present: starting")])
def test_sigints_while_a_node_ends_leave_status_130_and_no_crash(tmp_path, ros_env, pkg, exe,
                                                                 ready):
    """SIGINT every 3 ms from the first until the process is gone: the first one ends the
    node, the others land in its teardown and its exit. Twice, so that a teardown that a
    SIGINT can abort (before: status -2 in 29 of 30 runs of the reference node, SIGABRT in
    the 30th) cannot pass by luck."""
    outcomes = []
    for run in range(2):
        log = tmp_path / f"{exe}-{run}.log"
        proc = _start([resolve_executable(pkg, exe)], ros_env, log)
        try:
            wait_text(log, ready, 30.0)
            start, sent = time.monotonic(), 0
            while proc.poll() is None and time.monotonic() - start < 10.0:
                proc.send_signal(signal.SIGINT)
                sent += 1
                time.sleep(0.003)
            took = time.monotonic() - start
            code = proc.wait(timeout=10)
        finally:
            _stop(proc)
        text = log.read_text(errors="replace")
        outcomes.append(f"status {code} after {took:.2f} s ({sent} SIGINTs)")
        assert code == 130, (code, text[-3000:])
        assert not [t for t in CRASH_TEXT if t in text], text[-3000:]
        assert took < 3.0, (took, text[-3000:])
    record_case(Case(f"SIGINT every 3 ms while {exe} ends", "any",
                     "the first SIGINT ends the node, the others land in its teardown and "
                     "exit: status 130 within a second, no traceback, no abort",
                     "; ".join(outcomes), ok=True))


# --------------------------------------------- a SIGINT while the plant waits for a stopped reader
def _final_status_seen(domain_id: int, timeout_s: float) -> float:
    """Wait (in this process) until the plant's plant_status says finished; its time."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from axis_common.node_support import status_qos

    context, seen = Context(), []
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node("teardown_status_watch", namespace="/axis", context=context,
                                 start_parameter_services=False)

        def on_status(data: bytes) -> None:
            rows, _ = decode_rows(data, PLANT_STATUS)
            if rows and rows[-1][PLANT_STATUS.index("finished")] == 1.0:
                seen.append(time.monotonic())

        node.create_subscription(Float64MultiArray, PLANT_STATUS.name, on_status, status_qos(),
                                 raw=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        while not seen and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert seen, "no final plant_status"
    return seen[0]


def test_a_sigint_while_the_plant_waits_for_a_stopped_recorder_is_answered_at_once(
        tmp_path, ros_env, ros_domain_id):
    """The recorder is stopped (SIGSTOP) during a short run: after its final status the plant
    waits for the recorder's acknowledgements (up to 5 s per writer, three writers the
    recorder reads). A SIGINT then must end it at once; it used to come only after the
    current 5 s wait, a C call that holds the GIL (so the launcher's SIGTERM, 5 s after its
    SIGINT, found it still running)."""
    out, launch_log = tmp_path / "run", tmp_path / "launch.out"
    env = dict(ros_env)
    env.pop("AXIS_PARENT_PID", None)
    proc = _start(["bash", LAUNCH, "--out", str(out), "--duration", "0.2"], env, launch_log)
    recorder = None
    try:
        wait_text(out / "hydraulic_plant.log", "present: starting", 60.0)
        pids = dict(re.findall(r"started (\S+) \(pid (\d+)\)", launch_log.read_text()))
        recorder, plant = int(pids["recorder"]), int(pids["hydraulic_plant"])
        os.killpg(recorder, signal.SIGSTOP)
        _final_status_seen(ros_domain_id, 30.0)
        time.sleep(0.3)  # the plant is in its acknowledgement wait now
        assert alive(plant), (out / "hydraulic_plant.log").read_text()
        start = time.monotonic()
        os.kill(plant, signal.SIGINT)
        while alive(plant) and time.monotonic() - start < 10.0:
            time.sleep(0.01)
        took = time.monotonic() - start
        os.killpg(recorder, signal.SIGCONT)
        proc.wait(timeout=30)
    finally:
        if recorder is not None and alive(recorder):
            os.killpg(recorder, signal.SIGCONT)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                _stop(proc)
    plant_log = (out / "hydraulic_plant.log").read_text()
    record_case(Case("SIGINT to the plant while it waits for a stopped recorder's "
                     "acknowledgements after its run", "lockstep",
                     "the plant ends at once (its waits are sliced and stop when the context "
                     "is shut down), status 130",
                     f"ended {took:.2f} s after the SIGINT", ok=took < 1.5))
    assert took < 1.5, (took, plant_log)
    assert "interrupted: shutting down" in plant_log, plant_log
    assert "node hydraulic_plant was killed by signal INT (status 130)" in launch_log.read_text()
    assert not [t for t in CRASH_TEXT if t in plant_log], plant_log


# ------------------------------------------------------------------ the launcher's escalation
PRETEND = """#!/bin/bash
# a pretend node: the recorder takes SLOW_S to end after SIGINT, ignoring SIGTERM meanwhile
# (as the recorder does: drain, file, a teardown that runs into its last resort)
name=$1
echo "$name pretending"
if [ "$name" = recorder ]; then
    echo "recording 0 topics"
    finish() { trap "" INT TERM; echo "recorder finishing"; sleep "$SLOW_S"; echo "recorder done"
               exit 0; }
    trap finish INT
    while :; do sleep 0.05; done
fi
exec sleep 600
"""


def test_the_launcher_does_not_sigkill_a_recorder_within_its_own_exit_bound(tmp_path, ros_env):
    """A recorder that ends 8.7 s after the launcher's SIGINT (what one with drain_time 2 s
    whose middleware teardown runs into its 6 s last resort takes): it ends by itself. The
    launcher's SIGKILL used to come 8 s after its SIGINT (launch.sh status 137 when the
    plant had finished)."""
    wrapper = tmp_path / "pretend.sh"
    wrapper.write_text(PRETEND)
    wrapper.chmod(0o755)
    env = dict(ros_env, PPC_NODE_WRAPPER=str(wrapper), SLOW_S="8.7")
    env.pop("AXIS_PARENT_PID", None)
    out, log = tmp_path / "run", tmp_path / "launch.out"
    proc = _start([sys.executable, "-m", "axis_runtime.launcher", "--out", str(out),
                   "--duration", "600"], env, log)
    try:
        wait_text(log, "started hydraulic_plant", 30.0)
        wait_text(out / "hydraulic_plant.log", "pretending", 10.0)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    finally:
        _stop(proc)
        for pid in re.findall(r"started \S+ \(pid (\d+)\)", log.read_text()):
            if alive(int(pid)):
                os.killpg(int(pid), signal.SIGKILL)
    text, recorder_log = log.read_text(), (out / "recorder.log").read_text()
    ended = "recorder done" in recorder_log
    record_case(Case("launcher stops a recorder that needs 8.7 s to end after SIGINT",
                     "any", "no SIGKILL within the nodes' own exit bound (SIGKILL 10 s after "
                     "SIGINT): the recorder ends by itself",
                     f"status {code}; the recorder {'ended by itself' if ended else 'was killed'}",
                     ok=ended and "sending SIGKILL" not in text))
    assert code == 130, text
    assert "sending SIGKILL" not in text, text
    assert ended, (recorder_log, text)


# ------------------------------------------ the last samples of a run never reach the recorder
def _recorder(domain_id: int, output: Path, log: Path, *params: str) -> subprocess.Popen:
    from nodes.node_process import child_env

    argv = [resolve_executable("axis_runtime", "recorder_node"), "--ros-args",
            "-p", f"output_path:={output}", "-p", "topics:=state,plant_status",
            "-p", "split_rows:=false", "-p", "drain_time:=0.3",
            *sum((["-p", p] for p in params), [])]
    return _start(argv, child_env(domain_id), log)


def test_a_run_whose_last_states_never_arrive_is_counted_as_incomplete(tmp_path,
                                                                      ros_domain_id):
    """States 0..9 arrive, then a final status that says the run finished at sample 19: the
    recorder counts samples 10..19 as lost and exits 5 (before: a file ending at sample 9,
    exit 0, no word of it: a gap is seen only when a later sample comes)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.node_support import status_qos
    from axis_common.transport import lockstep_qos
    from nodes.contract_publisher import SAMPLE_TIME, status_row

    out, log = tmp_path / "tail.mcap", tmp_path / "recorder.log"
    rec = _recorder(ros_domain_id, out, log)
    context = Context()
    try:
        wait_text(log, "recording ", 30.0)
        rclpy.init(context=context, domain_id=ros_domain_id)
        node = Node("tail_publisher", namespace="/axis", context=context)
        state = node.create_publisher(Float64MultiArray, STATE.name, lockstep_qos(100))
        status = node.create_publisher(Float64MultiArray, PLANT_STATUS.name, status_qos())
        deadline = time.monotonic() + 20.0
        while state.get_subscription_count() < 1 or status.get_subscription_count() < 1:
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        time.sleep(0.2)
        codec = RawArray(STATE)
        for k in range(10):
            state.publish(codec.encode((k, k * SAMPLE_TIME, 0.0, 0.0, 5e6, 5e6, 1.0)))
        status.publish(RawArray(PLANT_STATUS).encode(status_row(19, True)))
        for pub in (state, status):
            pub.wait_for_all_acked(Duration(seconds=5.0))
        code = rec.wait(timeout=20)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        _stop(rec)
    text = log.read_text()
    counts = mcap_reader.read_metadata(out)["counts"]
    record_case(Case("the recorder gets states 0..9, then the final status of sample 19",
                     "any", "samples 10..19 counted as lost (never a silent gap at the end): "
                     "exit status 5", f"status {code}; lost{STATE.topic()} "
                     f"{counts.get(f'lost{STATE.topic()}', 0)}", ok=code == 5))
    assert code == 5, text
    assert "samples 10..19 never reached the recorder" in text, text
    assert "recording incomplete: lost_total=10" in text, text
    assert counts[STATE.topic()] == "10" and counts[f"lost{STATE.topic()}"] == "10", counts
    assert not [t for t in CRASH_TEXT if t in text], text


def test_a_recorder_stalled_while_the_run_ends_never_exits_0_with_samples_missing(
        tmp_path, ros_domain_id):
    """The recorder is stopped for 3 s from a quarter into a 0.75 s run of the test's contract
    publisher (the plant's stand-in, launch.sh's Fast DDS profile), which then waits for its
    acknowledgements. Whatever DDS could repair, the recorder either has every message or
    exits 5 with the missing samples counted (before: exit 0 with the end of the run missing,
    the publisher gone after 5 s for all its writers, before the 3 s heartbeat of Fast DDS's
    default profile had the recorder ask for what it missed)."""
    from nodes.node_process import dds_env
    from nodes.script_process import ScriptProcess, script_argv

    out = tmp_path / "stalled.mcap"
    topics = "state,reference,valve_command,controller_diagnostics,plant_status,sample_clock"
    rec = ScriptProcess([resolve_executable("axis_runtime", "recorder_node"), "--ros-args",
                         "-p", f"output_path:={out}", "-p", f"topics:={topics}",
                         "-p", "split_rows:=false", "-p", "drain_time:=0.3"],
                        ros_domain_id, dds_env(ros_domain_id))
    pub = None
    try:
        deadline = time.monotonic() + 30.0
        while "recording " not in rec.stderr_text:
            assert rec.proc.poll() is None and time.monotonic() < deadline, rec.stderr_text
            time.sleep(0.05)
        pub = ScriptProcess(script_argv("contract_publisher.py", "--samples", "3000",
                                        "--rate", "4000", "--depth", "1000"),
                            ros_domain_id, dds_env(ros_domain_id))
        pub.wait_for(lambda s: s == "K 1000", 30)  # the recorder has the run's start
        rec.proc.send_signal(signal.SIGSTOP)
        time.sleep(3.0)
        rec.proc.send_signal(signal.SIGCONT)
        published = json.loads(pub.wait_for(lambda s: s.startswith("DONE "), 30)[5:])["counts"]
        assert pub.wait_exit(20) == 0
        code = rec.wait_exit(20)
    finally:
        rec.proc.send_signal(signal.SIGCONT)
        for p in (rec, pub):
            if p is not None and p.proc.poll() is None:
                p.proc.kill()
                p.proc.wait()
    text = rec.stderr_text
    counts = mcap_reader.read_metadata(out)["counts"]
    got, lost = int(counts.get(STATE.topic(), 0)), int(counts.get(f"lost{STATE.topic()}", 0))
    want = published[STATE.topic()]
    record_case(Case("recorder stopped 3 s while the run ends (contract publisher)", "any",
                     "every message recorded (status 0), or the missing samples counted "
                     "(status 5); never status 0 with samples missing",
                     f"status {code}; states {got} of {want}, {lost} counted lost"
                     + ("; the end missing (final status never arrived)"
                        if counts.get("end_missing") == "1" else ""),
                     ok=(code, got) == (0, want) or (code == 5 and (
                         got + lost >= want or counts.get("end_missing") == "1"))))
    assert code in (0, 5), text
    if code == 0:
        assert got == want and counts.get(PLANT_STATUS.topic()) == str(
            published[PLANT_STATUS.topic()]), (counts, published, text)
    else:  # every missing sample counted, or the run's end said to be missing (the plant
        # gone before the recorder, resumed, got its final status: never repaired)
        assert "recording incomplete" in text, (counts, published, text)
        assert got + lost >= want or (counts.get("end_missing") == "1" and
                                      "went away before its final status" in text), \
            (counts, published, text)
