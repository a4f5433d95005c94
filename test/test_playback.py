"""scripts/play.sh with real processes and real DDS, and its option checks and clock merge.

A recording is written with ``RunWriter`` (state at 400 Hz with a jitter pattern in its
spacing, reference, and either a recorded ``/clock`` or, as the recorder now writes a graph,
the plant's ``/axis/sample_clock`` only); ``play.sh`` republishes it and
``test/nodes/sample_listener.py`` writes down every message it receives with its arrival time.
Messages are encoded with :mod:`axis_common.codec` (what the nodes publish).

Timing: the player publishes on an absolute wall-clock schedule, so errors do not add up;
what remains is DDS latency on localhost (0.1-1 ms) and the shared VM: a plain ``time.sleep``
loop here was measured overshooting by 20-100 ms once or twice per second under the other
sessions' load (host scheduling), for the player and the listener alike. A stall delays the
messages due during it, which then go out back to back. So the checks are behaviour a stall
cannot fake or break, with bounds a correct player meets on a loaded machine: order and values
exact; the messages spread over at least half of the recorded span (not sent at once) and
end within 1 s of it (no drift of seconds); the median gap is the recorded one at this rate
within a factor 0.6-1.5 (a player ignoring ``--rate`` is off by 2); the long gaps of the
recording's irregular spacing stay longer than its short ones (by 1.5 x in the median, where
the recording has 3 x: not a fixed rate). How close the player keeps to the schedule
(deviations, gaps, drift in ms) is ``scripts/bench.sh playback``'s figure, not a test's.
"""
from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY, RawArray, encode_clock  # noqa: E402
from axis_common.contract import REFERENCE, SAMPLE_CLOCK, STATE, qualify  # noqa: E402
from axis_runtime import mcap_reader, playback  # noqa: E402
from axis_runtime.mcap_writer import RunWriter  # noqa: E402
from ros_helpers import REPO_ROOT  # noqa: E402

from nodes.script_process import ScriptProcess, script_argv  # noqa: E402

pytestmark = pytest.mark.graph

PLAY_SH = str(REPO_ROOT / "scripts" / "play.sh")
N_STATE = 320
CLOCK_EVERY_NS = 10_000_000
STATE_TOPIC, REFERENCE_TOPIC = STATE.topic(), REFERENCE.topic()
SAMPLE_CLOCK_TOPIC = qualify(SAMPLE_CLOCK)  # /axis/sample_clock


def state_times_ns() -> np.ndarray:
    """Recorded spacing 2.5 ms, every 8th gap 7.5 ms: playback must follow it, not a rate."""
    gaps = np.where(np.arange(N_STATE) % 8 == 7, 7_500_000, 2_500_000)
    return np.concatenate([[0], np.cumsum(gaps[:-1])]).astype(np.int64) + 1_000_000_000


def write_recording(path: Path, with_clock: bool = True, chunk_size: int = 256 * 1024) -> None:
    """``with_clock``: a recorded ``/clock``; else the graph's ``/axis/sample_clock``."""
    times = state_times_ns()
    clock_topic = "/clock" if with_clock else SAMPLE_CLOCK_TOPIC
    with RunWriter(path, chunk_size=chunk_size) as w:
        w.add_topic(STATE_TOPIC, FLOAT64_MULTIARRAY)
        w.add_topic(REFERENCE_TOPIC, FLOAT64_MULTIARRAY)
        w.add_topic(clock_topic, CLOCK_TYPE)
        state, ref = RawArray(STATE), RawArray(REFERENCE)
        next_clock = int(times[0])
        for k, ns in enumerate(times.tolist()):
            while next_clock <= ns:
                w.write(clock_topic, encode_clock(next_clock), next_clock, next_clock)
                next_clock += CLOCK_EVERY_NS
            t = ns * 1e-9
            w.write(STATE_TOPIC, state.encode([k, t, 1e-3 * k, 0.0, 5e6, 4e6, 1.0]), ns, ns)
            if k % 10 == 0:
                w.write(REFERENCE_TOPIC, ref.encode([k, t, 0.01, 0.0, 0.0, 0.0]), ns, ns)


def env_for(domain_id: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


def play(domain_id: int, *args, timeout: float = 60) -> subprocess.CompletedProcess:
    """``python -m axis_runtime.playback`` (what play.sh executes after sourcing env.sh; the
    script itself is run by the bad-input test). On a timeout the player's threads are dumped
    (faulthandler, SIGABRT) into the failure message."""
    env = dict(env_for(domain_id), PYTHONFAULTHANDLER="1")
    argv = [sys.executable, "-m", "axis_runtime.playback", *map(str, args)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        out, err = proc.communicate()
        raise AssertionError(f"playback did not finish in {timeout} s:\n{out}\n{err}") from None
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


def listen(domain_id: int, out: Path, topics, expect: int) -> ScriptProcess:
    proc = ScriptProcess(script_argv("sample_listener.py", "--topics", *topics, "--out",
                                     str(out), "--expect", str(expect), "--idle", "3"),
                         domain_id)
    proc.wait_for(lambda s: s == "READY", 30)
    return proc


def received(out: Path) -> dict[str, list]:
    by_topic: dict[str, list] = {}
    for topic, arrival, value in json.loads(out.read_text())["messages"]:
        by_topic.setdefault(topic, []).append((arrival, value))
    return by_topic


def assert_spacing(arrivals, times_ns, rate: float) -> None:
    """The arrivals follow the recorded spacing / rate (bounds robust to a few stalls)."""
    arrivals = np.asarray(arrivals)
    times = np.asarray(times_ns)
    span, wanted = arrivals[-1] - arrivals[0], (times[-1] - times[0]) * 1e-9 / rate
    gaps, recorded = np.diff(arrivals), np.diff(times) * 1e-9 / rate
    long = recorded > 1.5 * recorded.min()
    stats = {"span_s": float(span), "wanted_span_s": float(wanted),
             "gap_ratio": float(np.median(gaps / recorded)),
             "long_gap_ms": float(1e3 * np.median(gaps[long])),
             "short_gap_ms": float(1e3 * np.median(gaps[~long]))}
    assert (np.diff(arrivals) >= 0).all()
    assert 0.5 * wanted <= span <= wanted + 1.0, stats  # spaced, not at once; no drift
    assert 0.6 <= stats["gap_ratio"] <= 1.5, stats  # the recorded spacing at this rate
    assert stats["long_gap_ms"] > 1.5 * stats["short_gap_ms"], stats  # not a fixed rate


# the arrivals' wall-clock spacing: a listener starved for CPU by other tests reads in
# bunches (a median gap of 0.11-0.28 of the recorded one, the span right)
@pytest.mark.serial
def test_plays_recorded_samples_in_order_with_recorded_spacing(ros_domain_id, tmp_path):
    rec = tmp_path / "run.mcap"
    write_recording(rec)
    times = state_times_ns()
    n_clock = len(range(int(times[0]), int(times[-1]) + 1, CLOCK_EVERY_NS))
    out = tmp_path / "got.json"
    lis = listen(ros_domain_id, out, [STATE_TOPIC, REFERENCE_TOPIC, "/clock"], N_STATE + n_clock)
    proc = play(ros_domain_id, rec, "--topics", STATE_TOPIC, "--wait-subscribers", "10")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert lis.wait_exit(30) == 0
    got = received(out)
    assert REFERENCE_TOPIC not in got  # --topics filters
    state = got[STATE_TOPIC]
    assert [int(v[0]) for _, v in state] == list(range(N_STATE))  # order, nothing lost
    assert all(v[2] == 1e-3 * k and v[1] == times[k] * 1e-9 for k, (_, v) in enumerate(state))
    assert_spacing([a for a, _ in state], times, 1.0)
    clock = [v for _, v in got["/clock"]]  # the recorded /clock, replayed even though
    assert clock == list(range(int(times[0]), int(times[-1]) + 1, CLOCK_EVERY_NS))  # filtered


# the arrivals' wall-clock spacing: a listener starved for CPU by other tests reads in
# bunches (a median gap of 0.11-0.28 of the recorded one, the span right)
@pytest.mark.serial
def test_rate_and_synthesised_clock(ros_domain_id, tmp_path):
    """A graph recording (sample_clock, no /clock): /clock is synthesised from the log times,
    the recorded sample clock is replayed as it is."""
    rec = tmp_path / "noclock.mcap"
    write_recording(rec, with_clock=False)
    times = state_times_ns()
    period = 5_000_000  # --clock-rate 200
    ticks = list(range(int(times[0]), int(times[-1]) + 1, period))
    recorded = list(range(int(times[0]), int(times[-1]) + 1, CLOCK_EVERY_NS))
    out = tmp_path / "got.json"
    lis = listen(ros_domain_id, out, [STATE_TOPIC, "/clock", SAMPLE_CLOCK_TOPIC],
                 N_STATE + len(ticks) + len(recorded))
    proc = play(ros_domain_id, rec, "--topics", STATE_TOPIC, SAMPLE_CLOCK_TOPIC, "--rate", "2",
                "--clock-rate", "200", "--wait-subscribers", "10")
    assert proc.returncode == 0, proc.stderr
    assert lis.wait_exit(30) == 0
    got = received(out)
    state = got[STATE_TOPIC]
    assert [int(v[0]) for _, v in state] == list(range(N_STATE))
    assert_spacing([a for a, _ in state], times, 2.0)
    assert [v for _, v in got["/clock"]] == ticks  # simulated time, from the log times
    assert [v for _, v in got[SAMPLE_CLOCK_TOPIC]] == recorded
    assert f"published {N_STATE + len(ticks) + len(recorded)} messages on 3 topics" in proc.stdout


@pytest.mark.unit
def test_clock_ticks_are_merged_lazily_clock_first():
    times, chan = [10, 20, 20, 35], [0, 1, 0, 1]
    got = list(playback.events(times, chan, 10, clock_channel=2))
    assert got == [(10, 2, -1), (10, 0, 0), (20, 2, -1), (20, 1, 1), (20, 0, 2), (30, 2, -1),
                   (35, 1, 3)]
    assert list(playback.events(times, chan)) == [(10, 0, 0), (20, 1, 1), (20, 0, 2),
                                                  (35, 1, 3)]
    # one tick per ns over 100 s of log time: nothing is precomputed
    huge = playback.events([0, 100 * 10**9], [0, 0], 1, clock_channel=1)
    assert list(itertools.islice(huge, 3)) == [(0, 1, -1), (0, 0, 0), (1, 1, -1)]


@pytest.mark.parametrize("args,needle", [
    (["--delay", "nan"], "argument --delay: nan is not a finite number"),
    (["--delay", "-1"], "--delay must be a finite number >= 0"),
    (["--wait-subscribers", "-0.5"], "--wait-subscribers must be a finite number >= 0"),
    (["--wait-subscribers", "nan"], "argument --wait-subscribers: nan is not a finite number"),
    (["--clock-rate", "1e8"], "--clock-rate must be <= 100000 Hz"),
    (["--clock-rate", "0"], "--clock-rate must be > 0"),
    (["--rate", "inf"], "argument --rate: inf is not a finite number"),
    (["--rate", "0"], "--rate must be > 0"),
])
@pytest.mark.unit
def test_bad_options_are_refused_before_reading(tmp_path, capsys, args, needle):
    missing = tmp_path / "missing.mcap"  # options are checked first: no 'does not exist'
    try:
        status = playback.main([str(missing), *args])
    except SystemExit as stop:  # refused by the argument parser (the number grammar)
        status = stop.code
    assert status == 2
    err = capsys.readouterr().err
    assert needle in err and "does not exist" not in err and len(err.splitlines()) == 1, err


def test_bad_input_exits_2_with_a_message(ros_domain_id, tmp_path):
    rec = tmp_path / "run.mcap"
    write_recording(rec, chunk_size=8 * 1024)
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    cut = tmp_path / "cut.mcap"
    data = rec.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    recovered = mcap_reader.read_arrays(cut).messages
    cases = {
        "missing": ([tmp_path / "missing.mcap"], ["does not exist"]),
        "not mcap": ([text], ["not an MCAP file"]),
        "unknown topic": ([rec, "--topics", "/axis/nope"],
                          ["/axis/nope", "recorded topics", STATE_TOPIC, "/clock"]),
        "truncated": ([cut, "--rate", "20", "--no-clock"],
                      ["truncated", f"{recovered} messages recovered"]),
    }
    procs = {name: subprocess.Popen([PLAY_SH, *map(str, args)], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, env=env_for(ros_domain_id))
             for name, (args, _) in cases.items()}
    outputs = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=60)
        outputs[name] = stdout
        assert proc.returncode == 2, (name, stdout, stderr)
        assert "Traceback" not in stdout + stderr, name
        for needle in cases[name][1]:
            assert needle in stderr, (name, stderr)
    arrays = mcap_reader.read_arrays(cut)
    played = sum(t.data.shape[0] for t in arrays.values())  # one row per message here
    assert 0 < played and f"published {played} messages" in outputs["truncated"]


def test_a_looped_playback_ends_on_sigint_with_status_0(ros_domain_id, tmp_path):
    """--loop until Ctrl-C: the pass in progress stops, the summary is printed, status 0 (a
    stop inside a pass once ended the loop with a TypeError, status 1)."""
    import time

    rec = tmp_path / "loop.mcap"
    write_recording(rec)
    proc = subprocess.Popen([sys.executable, "-m", "axis_runtime.playback", str(rec), "--loop"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env_for(ros_domain_id))
    time.sleep(3.0)  # start-up, then inside a pass (each takes 1 s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, (out, err)
    assert "Traceback" not in err and "error" not in err and "published" in out + err, (out, err)
