#!/usr/bin/env python3
"""How closely scripts/play.sh keeps a recording's schedule: deviations, gaps and drift in ms.

    scripts/bench.sh playback [--states 320] [--rates 1,2] [--repeat 1] [--domain-id 64]
                              [--json FILE]

A recording like test/test_playback.py's is written with ``RunWriter``: ``--states`` samples
of ``/axis/state``, spaced 2.5 ms with every 8th gap 7.5 ms (an irregular spacing the player
must follow, not a rate), plus a recorded ``/clock`` every 10 ms. For every rate in
``--rates`` (``--repeat`` rounds, interleaved) ``python -m axis_runtime.playback --topics
/axis/state --rate R --wait-subscribers 10`` (what scripts/play.sh executes) plays it to
``test/nodes/sample_listener.py`` (subscribed to both topics: the player waits for a subscriber
of each, and replays the recorded ``/clock`` too), which notes each message's arrival
(``time.perf_counter``); the states' arrivals are measured.
Printed per run, against the recorded schedule divided by the rate, with the first message's
delay taken out (the median deviation is subtracted): the median, p99 and maximum absolute
deviation of the arrivals, the median of the long and of the short gaps against the recorded
ones, and the last message's error (accumulated drift). The test checks loose behavioural
bounds only (spaced, not at once; the spacing at this rate; long gaps longer than short);
the goals quoted here are the old test's: median deviation < 2 ms, long gap within 1.5 ms and
short gap within 1 ms of the recorded, last message within 250 ms, max deviation < 500 ms.
Figures, not a test: the exit status is 0 whatever they are.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
ROOT = HERE.parents[2]
LISTENER = ROOT / "test" / "nodes" / "sample_listener.py"
STATE_TOPIC = "/axis/state"
CLOCK_EVERY_NS = 10_000_000


def state_times_ns(n: int) -> np.ndarray:
    """Spacing 2.5 ms, every 8th gap 7.5 ms, from 1 s of log time."""
    gaps = np.where(np.arange(n) % 8 == 7, 7_500_000, 2_500_000)
    return np.concatenate([[0], np.cumsum(gaps[:-1])]).astype(np.int64) + 1_000_000_000


def clock_ticks(times: np.ndarray) -> int:
    """The recorded ``/clock`` messages (the player replays them whatever ``--topics``)."""
    return len(range(int(times[0]), int(times[-1]) + 1, CLOCK_EVERY_NS))


def write_recording(path: Path, n: int) -> np.ndarray:
    from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY, RawArray, encode_clock
    from axis_common.contract import STATE
    from axis_runtime.mcap_writer import RunWriter

    times = state_times_ns(n)
    with RunWriter(path) as w:
        w.add_topic(STATE_TOPIC, FLOAT64_MULTIARRAY)
        w.add_topic("/clock", CLOCK_TYPE)
        state, next_clock = RawArray(STATE), int(times[0])
        for k, ns in enumerate(times.tolist()):
            while next_clock <= ns:
                w.write("/clock", encode_clock(next_clock), next_clock, next_clock)
                next_clock += CLOCK_EVERY_NS
            w.write(STATE_TOPIC, state.encode([k, ns * 1e-9, 1e-3 * k, 0.0, 5e6, 4e6, 1.0]), ns, ns)
    return times


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def _wait_line(proc: subprocess.Popen, text: str, timeout_s: float) -> bool:
    """Whether ``proc`` printed a line starting with ``text`` within ``timeout_s``."""
    found = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            if line.startswith(text):
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    return found.wait(timeout_s)


def one(rec: Path, times: np.ndarray, rate: float, domain: int, tmp: Path) -> dict:
    out = tmp / f"got-{rate:g}.json"
    env = _env(domain)
    listener = subprocess.Popen(
        [sys.executable, str(LISTENER), "--topics", STATE_TOPIC, "/clock", "--out", str(out),
         "--expect", str(len(times) + clock_ticks(times)), "--idle", "3"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        if not _wait_line(listener, "READY", 30.0):
            return {"rate": rate, "error": "listener not ready in 30 s"}
        t0 = time.perf_counter()
        player = subprocess.run(
            [sys.executable, "-m", "axis_runtime.playback", str(rec), "--topics", STATE_TOPIC,
             "--rate", repr(rate), "--wait-subscribers", "10"],
            env=env, capture_output=True, text=True, timeout=120)
        play_wall = time.perf_counter() - t0
        listener.wait(timeout=60)
    except subprocess.TimeoutExpired:
        return {"rate": rate, "error": "timed out"}
    finally:
        if listener.poll() is None:
            listener.kill()
            listener.wait()
    if player.returncode != 0 or not out.exists():
        return {"rate": rate, "error": f"player {player.returncode}: {player.stderr[-300:]}"}
    got = [(a, v) for topic, a, v in json.loads(out.read_text())["messages"]
           if topic == STATE_TOPIC]
    if [int(v[0]) for _, v in got] != list(range(len(times))):
        return {"rate": rate, "error": f"{len(got)} of {len(times)} states, or out of order"}
    arrivals = np.array([a for a, _ in got])
    wanted = (times - times[0]) * 1e-9 / rate
    err = (arrivals - arrivals[0]) - wanted
    dev = np.abs(err - np.median(err)) * 1e3  # ms, without the first message's delay
    gaps, recorded = np.diff(arrivals) * 1e3, np.diff(times) * 1e-6 / rate
    long = recorded > 1.5 * recorded.min()
    return {"rate": rate, "states": len(times), "span_s": float(wanted[-1]),
            "median_dev_ms": float(np.median(dev)), "p99_dev_ms": float(np.percentile(dev, 99)),
            "max_dev_ms": float(dev.max()),
            "long_gap_ms": float(np.median(gaps[long])),
            "long_recorded_ms": float(recorded[long][0]),
            "short_gap_ms": float(np.median(gaps[~long])),
            "short_recorded_ms": float(recorded[~long][0]),
            "span_error_ms": float(1e3 * err[-1]), "play_wall_s": play_wall}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=320, help="samples of /axis/state (>= 16)")
    ap.add_argument("--rates", default="1,2", help="playback rates, comma-separated")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--domain-id", type=int, default=64)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    if args.states < 16:
        ap.error("--states must be >= 16 (two long gaps at least)")
    rates = [float(r) for r in args.rates.split(",") if r.strip()]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_playback_") as tmpdir:
        tmp = Path(tmpdir)
        rec = tmp / "run.mcap"
        times = write_recording(rec, args.states)
        for rnd in range(args.repeat):
            for rate in rates:
                rows.append(dict(one(rec, times, rate, args.domain_id, tmp), round=rnd + 1))
                print(f"round {rnd + 1} rate {rate:g}: {rows[-1]}", flush=True)
    print(f"\nplayback of {args.states} states ({1e-9 * (times[-1] - times[0]):.2f} s of log "
          f"time, gaps 2.5 / 7.5 ms) to a listener; goals (the old test's): median dev < 2 ms, "
          f"long gap +-1.5 ms, short gap +-1 ms, last message +-250 ms, max dev < 500 ms")
    print(f"{'round':>5} {'rate':>5} {'med dev ms':>10} {'p99 dev ms':>10} {'max dev ms':>10} "
          f"{'long gap ms':>16} {'short gap ms':>16} {'last err ms':>11} {'play wall s':>11}")
    for r in rows:
        if "error" in r:
            print(f"{r['round']:>5} {r['rate']:>5g}   ERROR {r['error']}")
            continue
        print(f"{r['round']:>5} {r['rate']:>5g} {r['median_dev_ms']:>10.3f} "
              f"{r['p99_dev_ms']:>10.3f} {r['max_dev_ms']:>10.3f} "
              f"{r['long_gap_ms']:>7.3f} (of {r['long_recorded_ms']:.2f}) "
              f"{r['short_gap_ms']:>7.3f} (of {r['short_recorded_ms']:.2f}) "
              f"{r['span_error_ms']:>+11.3f} {r['play_wall_s']:>11.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
