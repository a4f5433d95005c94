"""Run identity: a node never acts on a message of another run, and says whose it was.

* The wire format: ``samples@<run id>`` in ``layout.dim[0]``; the fast decoder of one run does
  not decode another's; :class:`RunIdentity` adopts the first id and refuses any other.
* Real graphs (scripts/launch.sh, real DDS):
  - two graphs in one namespace on one ROS_DOMAIN_ID: a graph that meets the other's
    messages stops with exit status 4 naming the foreign run (the second one does at once:
    its recorder sees the first's states), and no recording holds a message of the other run;
  - a stray node publishing well-formed commands of u = +10 V: the plant stops with fault 4
    before applying one, naming the stray node, and no end stop is reached;
  - a recorder left over from an earlier run (no stop on finish): the next run's first
    message closes its file with the earlier run complete in it, exit status 4.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from process_helpers import stop_processes, wait_text
from reliability_table import Case, record_case
from ros_helpers import REPO_ROOT, resolve_executable

from axis_common.codec import (RawArray, decode_rows, label_run, make_array_message,
                               message_run, samples_label)
from axis_common.common_params import RUN_ID
from axis_common.contract import COMMAND, PLANT_STATUS, STATE
from axis_common.paramspec import ParamError
from axis_common.run_identity import ForeignRun, RunIdentity, RunRows

# untimed: lockstep graphs and in-process checks: no outcome depends on wall-clock timing
pytestmark = [pytest.mark.faults, pytest.mark.untimed]

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
ROW = (3.0, 0.0015, 0.001, 0.0, 5e6, 5e6, 1.0)


def _serialize(msg) -> bytes:
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


# ------------------------------------------------------------------------------- wire format
@pytest.mark.unit
def test_labels_carry_the_run_id_and_rclpy_agrees_on_the_bytes():
    assert samples_label("") == "samples" and samples_label("ab12") == "samples@ab12"
    assert label_run("samples") == "" and label_run("samples@ab12") == "ab12"
    assert label_run("rows") is None and label_run("samples@") is None
    codec = RawArray(STATE, 1, "ab12")
    ours = codec.encode(ROW)
    theirs = _serialize(make_array_message(STATE, 1, ROW, run_id="ab12"))
    assert len(theirs) == len(ours) and codec.decode(theirs) == ROW  # padding may differ
    assert message_run(ours) == "ab12"
    assert message_run(_serialize(make_array_message(STATE, 1, ROW))) == ""
    rows, problem = decode_rows(ours, STATE)
    assert problem is None and rows == [ROW]


@pytest.mark.unit
def test_the_fast_decoder_of_one_run_refuses_another_runs_bytes():
    mine, theirs = RawArray(STATE, 1, "run-a"), RawArray(STATE, 1, "run-b")
    assert mine.decode(mine.encode(ROW)) == ROW
    assert mine.decode(theirs.encode(ROW)) is None  # same length, other label
    assert mine.decode(RawArray(STATE).encode(ROW)) is None


@pytest.mark.unit
def test_identity_adopts_the_first_id_and_refuses_any_other():
    run = RunIdentity("")
    run.check(RawArray(STATE, 1, "first").encode(ROW), "/axis/state")
    assert run.id == "first" and run.adopted
    with pytest.raises(ForeignRun, match="run 'second', not of this run 'first'"):
        run.check(RawArray(STATE, 1, "second").encode(ROW), "/axis/state")
    with pytest.raises(ForeignRun, match="no run id"):
        run.check(RawArray(STATE).encode(ROW), "/axis/state")


@pytest.mark.unit
def test_rows_decoder_passes_its_run_warns_on_malformed_and_raises_on_foreign():
    warnings = []
    rows = RunRows(COMMAND, RunIdentity("r1"), "/axis/valve_command", warnings.append)
    assert rows.rows(RawArray(COMMAND, 2, "r1").encode((0, 0.0, 1.0, 1, 5e-4, 2.0))) == \
        ((0, 0.0, 1.0, 1, 5e-4, 2.0), 2)
    assert rows.rows(b"\x00\x01\x00\x00junk") == ((), 0) and rows.bad == 1 and warnings
    with pytest.raises(ForeignRun, match="/axis/valve_command: a message of run 'r2'"):
        rows.rows(RawArray(COMMAND, 1, "r2").encode((0, 0.0, 10.0)))


@pytest.mark.parametrize("bad", ["has space", "a" * 33, "semi;colon", "ünï"])
@pytest.mark.unit
def test_run_id_parameter_is_validated(bad):
    with pytest.raises(ParamError, match="run_id"):
        RUN_ID.validate(bad)
    assert RUN_ID.validate("A-b_9") == "A-b_9"


# ------------------------------------------------------------------------------- helpers
def _env(domain_id: int) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               ROS_DOMAIN_ID=str(domain_id))
    env.pop("AXIS_PARENT_PID", None)
    return env


def _launch(out: Path, domain_id: int, *args: str) -> subprocess.Popen:
    log = open(out.parent / f"{out.name}.out", "w")
    return subprocess.Popen(["bash", LAUNCH, "--out", str(out), *args], env=_env(domain_id),
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def _text(out: Path) -> str:
    parts = [(out.parent / f"{out.name}.out").read_text(errors="replace")]
    parts += [p.read_text(errors="replace") for p in sorted(out.glob("*.log"))]
    return "\n".join(parts)


def _tails(out: Path, lines: int = 6) -> str:
    """The last ``lines`` lines of launch.sh's output and of each node log of ``out``."""
    parts = []
    for path in [out.parent / f"{out.name}.out", *sorted(out.glob("*.log"))]:
        text = path.read_text(errors="replace").splitlines() if path.exists() else ["(none)"]
        parts.append(f"== {path.name}\n" + "\n".join(text[-lines:]))
    return "\n".join(parts)


def _runs_in(mcap: Path) -> dict[str, int]:
    """Run id -> number of array messages in a recording (read back independently)."""
    from axis_runtime import mcap_reader

    found: dict[str, int] = {}
    for message in mcap_reader.iter_messages(mcap):
        # the labelled arrays (not the sample clock, nor joint_states: a JointState has no
        # place for a run id, docs/NODES.md "Run identity")
        if message.topic.startswith("/axis/") and message.topic not in ("/axis/sample_clock",
                                                                        "/axis/joint_states"):
            run = message_run(message.data)
            found[run] = found.get(run, 0) + 1
    return found


# ------------------------------------------------------------------------------- real graphs
@pytest.mark.slow
def test_two_graphs_on_one_domain_stop_on_each_others_messages(tmp_path, ros_domain_id):
    one, two = tmp_path / "one", tmp_path / "two"
    # runs long enough for the second graph to start within it (60 s of lockstep, some 40 s of
    # wall time); once one graph has ended, the other is interrupted (Ctrl-C: status 130)
    first = _launch(one, ros_domain_id, "--duration", "60", "--run-id", "graph1")
    interrupted = None
    try:
        wait_text(one / "hydraulic_plant.log", "present: starting", 60.0)
        second = _launch(two, ros_domain_id, "--duration", "60", "--run-id", "graph2")
        try:
            deadline = time.monotonic() + 90.0
            while first.poll() is None and second.poll() is None:
                assert time.monotonic() < deadline, "neither graph ended within 90 s"
                time.sleep(0.1)
            interrupted = first if first.poll() is None else second
            interrupted.send_signal(signal.SIGINT)
            codes = (first.wait(timeout=30), second.wait(timeout=30))
        except (subprocess.TimeoutExpired, AssertionError):
            codes = None  # say what every node logged last, once both are stopped
        finally:
            stop_processes(second)
    finally:
        stop_processes(first)
    texts = (_text(one), _text(two))
    if codes is None:
        pytest.fail("a graph did not end within 90 s; the last lines of each log:\n"
                    + "\n".join(_tails(out) for out in (one, two)))
    # the graph that meets the other's messages stops (4); the other may have stopped because
    # a peer of its own stopped on a foreign message (3), or was interrupted here (130)
    ended = codes[0] if interrupted is second else codes[1]
    other = codes[1] if interrupted is second else codes[0]
    assert 4 in codes and ended in {3, 4} and other in {3, 4, 130}, (codes, texts)
    # named by the foreign message's run, or (the check that fired first in a clean-clone
    # run) by a second publisher of a topic that has one: "a second graph in this namespace"
    assert any("foreign publisher" in t and ("run 'graph1'" in t or "run 'graph2'" in t
                                             or "a second graph in this namespace" in t)
               for t in texts), texts
    # each recorder opens its recording before any message, so both exist; the first graph
    # ran for seconds before the second started: its recording holds its own run's messages
    # (the second's may hold none: its recorder met the first's states at once)
    runs = {}
    for out, run in ((one, "graph1"), (two, "graph2")):
        assert (out / "run").exists(), (out, sorted(p.name for p in out.iterdir()))
        runs[run] = _runs_in(out / "run")
        assert set(runs[run]) <= {run}, (out, runs[run])
    assert runs["graph1"].get("graph1", 0) > 0, runs
    record_case(Case("two graphs in one namespace on one ROS_DOMAIN_ID", "lockstep",
                     "the graph that meets the other's messages stops (status 4) naming the "
                     "foreign run and its publishers; no recording mixes runs",
                     f"statuses {codes[0]} and {codes[1]}; every recording holds its own run "
                     f"only", ok=True))


def test_a_stray_command_publisher_stops_the_plant_before_it_acts(tmp_path, ros_domain_id):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.transport import lockstep_qos
    from axis_runtime import mcap_reader

    out = tmp_path / "run"
    proc = _launch(out, ros_domain_id, "--duration", "60")
    context = Context()
    try:
        wait_text(out / "hydraulic_plant.log", "present: starting", 60.0)
        rclpy.init(context=context, domain_id=ros_domain_id)
        node = Node("stray_commander", namespace="/axis", context=context)
        pub = node.create_publisher(Float64MultiArray, COMMAND.name, lockstep_qos(10))
        deadline = time.monotonic() + 60.0
        k = 0
        while proc.poll() is None and time.monotonic() < deadline:
            # well formed, any k ahead of the plant, full valve opening: what drove the piston
            # into its end stop in 8.75 ms before
            pub.publish(make_array_message(COMMAND, 1, (float(k), k * 5e-4, 10.0)))
            k += 20
            time.sleep(0.01)
        code = proc.wait(timeout=30)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        stop_processes(proc)
    text = _text(out)
    plant_log = (out / "hydraulic_plant.log").read_text()
    assert code == 4, text
    assert "foreign publisher" in plant_log and "/axis/stray_commander" in plant_log, plant_log
    assert "end stop" not in plant_log and "volume" not in plant_log, plant_log
    statuses = [m for m in mcap_reader.iter_messages(out / "run")
                if m.topic == PLANT_STATUS.topic()]
    rows, _ = decode_rows(statuses[-1].data, PLANT_STATUS)
    assert rows[-1][PLANT_STATUS.index("fault")] == 4.0
    assert set(_runs_in(out / "run")) == {_launch_run_id(out)}
    counts = mcap_reader.read_metadata(out / "run")["counts"]
    assert COMMAND.topic() not in counts  # the recorder reads the plant's applied commands
    record_case(Case("stray publisher of well-formed commands u = +10 V", "lockstep",
                     "the plant stops before applying one (fault 4, status 4) naming the "
                     "publisher; no end stop; nothing of the stray's in the recording",
                     f"status {code}; plant names /axis/stray_commander; final status fault 4; "
                     f"recording of this run only", ok=True))


def _launch_run_id(out: Path) -> str:
    for line in (out.parent / f"{out.name}.out").read_text().splitlines():
        if "launch.sh: run " in line:
            return line.split("launch.sh: run ", 1)[1].split(":", 1)[0]
    raise AssertionError("no run id line")


def test_a_leftover_recorder_does_not_append_the_next_run(tmp_path, ros_domain_id):
    from test_nodes_lockstep import fastdds_profile

    env = _env(ros_domain_id)
    profile = tmp_path / "fastdds.xml"  # discovery as fast as the launched nodes'
    profile.write_text(fastdds_profile())
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    stale = tmp_path / "stale.mcap"
    log = open(tmp_path / "stale.log", "w")
    rec = subprocess.Popen(
        [resolve_executable("axis_runtime", "recorder_node"), "--ros-args",
         "-p", f"output_path:={stale}", "-p", "stop_on_finish:=false",
         "-p", "peer_lost_time:=0.0"],
        env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        wait_text(tmp_path / "stale.log", "recording ", 30.0)
        first = _launch(tmp_path / "a", ros_domain_id, "--duration", "1", "--no-record",
                        "--run-id", "earlier")
        assert first.wait(timeout=90) == 0, _text(tmp_path / "a")
        time.sleep(1.0)
        assert rec.poll() is None, (tmp_path / "stale.log").read_text()  # still there: stale
        second = _launch(tmp_path / "b", ros_domain_id, "--duration", "4", "--no-record",
                         "--run-id", "later")
        assert second.wait(timeout=90) == 0, _text(tmp_path / "b")
        code = rec.wait(timeout=30)
    finally:
        stop_processes(rec)
    text = (tmp_path / "stale.log").read_text()
    assert code == 4, text
    assert "run id earlier (adopted" in text and "run 'later', not of this run 'earlier'" in text
    from axis_runtime import mcap_reader

    assert not mcap_reader.recording_info(stale).truncated  # closed properly
    counts = mcap_reader.read_metadata(stale)["counts"]
    assert counts["run_id"] == "earlier" and counts["stopped_by"].startswith("foreign run")
    assert set(_runs_in(stale)) == {"earlier"}
    states = [m for m in mcap_reader.iter_messages(stale) if m.topic == STATE.topic()]
    ks = sorted({int(decode_rows(m.data, STATE)[0][0][0]) for m in states})
    # run 1 to its end (the plant did not wait for this recorder, which has the default
    # discovery period: it may have matched after the first states), nothing of run 2
    assert ks and ks == list(range(ks[0], 2001)), (ks[:3], ks[-3:], len(ks))
    record_case(Case("recorder left over from an earlier run", "lockstep",
                     "the next run's first message closes its file (status 4): the earlier "
                     "run stays complete in it, nothing of the next is appended",
                     f"status {code}; file closed with run 'earlier' only, states "
                     f"{ks[0]}..{ks[-1]}", ok=True))


def test_a_run_id_of_digits_only_stays_a_string_for_every_node(tmp_path, ros_domain_id):
    """launch.sh passes the id to the recorder on its command line, where ROS reads a value as
    YAML: 12 random hex digits are all decimal digits in about 1 of 300 runs (once an int, the
    recorder refused it and the run failed). The id must reach every node as the string."""
    from axis_runtime import mcap_reader

    out = tmp_path / "run"
    proc = _launch(out, ros_domain_id, "--duration", "0.5", "--run-id", "012345678901")
    try:
        assert proc.wait(timeout=90) == 0, _text(out)
    finally:
        stop_processes(proc)
    assert set(_runs_in(out / "run")) == {"012345678901"}
    assert mcap_reader.read_metadata(out / "run")["counts"]["run_id"] == "012345678901"
