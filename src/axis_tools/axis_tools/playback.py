"""``scripts/play.sh FILE.mcap [--rate X] [--topics T ...] [--loop] [--clock-rate HZ]``.

Republishes a recording's topics with their recorded types and timing, and ``/clock``, so a
controller can run against a recorded plant or a plot tool can be fed live.

* Types: each channel's schema name (``std_msgs/msg/Float64MultiArray``) is imported as
  ``std_msgs.msg.Float64MultiArray``; the recorded CDR bytes are published as they are
  (``publish_raw``: nothing is deserialized).
* QoS: the recorded ``offered_qos_profiles`` (reliability, durability), with a keep_last depth
  of at least 1000 so that reliable repair can still resend a sample a busy subscriber missed.
* Timing: message ``i`` is published at wall time ``start + (log_time_i - log_time_0) / rate``
  on an absolute schedule (``time.perf_counter``), so sleep errors do not accumulate; messages
  with the same log time go out back to back in file order. Lateness (publish time minus
  schedule) is summarised at the end.
* ``/clock``: the recorded ``/clock`` is replayed if the file has it; otherwise, or with
  ``--clock-rate``, a ``rosgraph_msgs/Clock`` is synthesised from the log times at HZ (default
  100 Hz). ``--no-clock`` publishes none.
* ``--loop`` replays until Ctrl-C (the next pass starts one median message spacing after the
  last message).

Exit status: 0 played (or stopped with Ctrl-C / SIGTERM); 2 bad input: missing file, not MCAP,
corrupt, unknown topic (the message names it and lists the recorded ones), a type that is not
installed, or a truncated file -- which is still played as far as it is readable, with a
warning saying how many messages were recovered. Never a traceback.
"""
from __future__ import annotations

import argparse
import math
import signal
import struct
import sys
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
import yaml

from .mcap_io import RecordingError, _scan, _Scan

__all__ = ["Recording", "load_recording", "clock_cdr", "schedule", "main"]

CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
DEFAULT_CLOCK_RATE = 100.0
MIN_DEPTH = 1000
EXIT_BAD_INPUT = 2


class PlaybackError(Exception):
    """Bad input for playback (unknown topic, type not installed, bad option)."""


@dataclass
class Recording:
    """Messages of a recording in log-time order (file order among equal times)."""

    path: str
    topics: dict  # topic -> {"type": str, "qos": str}
    times: np.ndarray  # int64 ns, sorted
    channel: np.ndarray  # index into topic_order
    payloads: list  # bytes
    topic_order: list
    truncated: bool = False
    problem: str = ""
    recovered: int = 0  # messages recovered in the file (all topics)
    available: list = field(default_factory=list)  # every topic of the file


def load_recording(path: str, topics: Optional[Sequence[str]] = None,
                   optional: Sequence[str] = ()) -> Recording:
    """Read the messages of ``topics`` (default: all), plus ``optional`` ones if recorded.

    Raises :class:`RecordingError` (missing, not MCAP, corrupt) or :class:`PlaybackError`
    (a requested topic is not recorded). A truncated file yields what is readable
    (``truncated`` set).
    """
    want = None if topics is None else set(topics) | set(optional)
    rows: list = []  # (log_time, channel id, payload)
    s = _Scan(path=str(path))

    def wanted(ch) -> bool:
        return want is None or ch.topic in want

    def on_message(cid: int, log_t: int, _pub: int, data) -> None:
        rows.append((log_t, cid, bytes(data)))

    _scan(path, on_message, wanted, s)
    by_topic = {ch.topic: ch for ch in s.channels.values()}
    available = sorted(by_topic)
    if want is not None:
        unknown = sorted(set(topics) - set(by_topic))
        if unknown:
            raise PlaybackError(
                f"topic(s) not in {path}: {', '.join(unknown)} (recorded topics: "
                f"{', '.join(available) or 'none'})")
    order = [t for t in available if want is None or t in want]
    index = {by_topic[t].id: i for i, t in enumerate(order)}
    info = {}
    for t in order:
        ch = by_topic[t]
        sc = s.schemas.get(ch.schema_id)
        info[t] = {"type": sc.name if sc else "",
                   "qos": ch.metadata.get("offered_qos_profiles", ""),
                   "encoding": ch.message_encoding}
    times = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
    chan = np.fromiter((index.get(r[1], -1) for r in rows), dtype=np.int64, count=len(rows))
    sort = np.argsort(times, kind="stable")
    payloads = [rows[i][2] for i in sort]
    return Recording(str(path), info, times[sort], chan[sort], payloads, order, s.truncated,
                     s.problem, s.messages, available)


def clock_cdr(ns: int) -> bytes:
    """CDR (little endian) of a ``rosgraph_msgs/Clock`` holding ``ns`` nanoseconds."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nsec)


def schedule(times_ns: np.ndarray, rate: float) -> np.ndarray:
    """Wall-clock offsets [s] of the messages from the first one: log-time spacing / rate."""
    if times_ns.size == 0:
        return np.zeros(0)
    return (times_ns - times_ns[0]).astype(np.float64) * (1e-9 / rate)


def _qos(text: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliability, durability, depth = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 10
    try:
        profiles = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        profiles = None
    if isinstance(profiles, list) and profiles and isinstance(profiles[0], dict):
        p = profiles[0]
        if p.get("reliability") == "best_effort":
            reliability = ReliabilityPolicy.BEST_EFFORT
        if p.get("durability") == "transient_local":
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        if isinstance(p.get("depth"), int) and p["depth"] > 0:
            depth = p["depth"]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(depth, MIN_DEPTH),
                      reliability=reliability, durability=durability)


def _with_clock(rec: Recording, mode: str, rate_hz: float
                ) -> tuple[list, np.ndarray, np.ndarray, list]:
    """(topic_order, times, channel, payloads) with /clock replayed, synthesised or dropped."""
    order, times, chan, payloads = list(rec.topic_order), rec.times, rec.channel, rec.payloads
    if CLOCK_TOPIC in order and mode in ("synthesize", "none"):  # drop the recorded clock
        ci = order.index(CLOCK_TOPIC)
        keep = chan != ci
        times, chan = times[keep], chan[keep]
        payloads = [p for p, k in zip(payloads, keep) if k]
        chan = np.where(chan > ci, chan - 1, chan)
        order.pop(ci)
    if mode == "synthesize" and times.size:
        period = int(round(1e9 / rate_hz))
        ticks = np.arange(times[0], times[-1] + 1, period, dtype=np.int64)
        order.append(CLOCK_TOPIC)
        ci = len(order) - 1
        times = np.concatenate([ticks, times])  # clock first among equal times
        chan = np.concatenate([np.full(ticks.size, ci, dtype=np.int64), chan])
        payloads = [clock_cdr(t) for t in ticks.tolist()] + payloads
        sort = np.argsort(times, kind="stable")
        times, chan = times[sort], chan[sort]
        payloads = [payloads[i] for i in sort]
    return order, times, chan, payloads


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="play.sh", description="Republish a recorded run (MCAP) with its recorded timing.")
    ap.add_argument("file", metavar="FILE.mcap")
    ap.add_argument("--rate", type=float, default=1.0,
                    help="playback speed factor (2 = twice as fast; default 1)")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                    help="play only these topics (default: all recorded)")
    ap.add_argument("--loop", action="store_true", help="replay until Ctrl-C")
    ap.add_argument("--clock-rate", type=float, default=None, metavar="HZ",
                    help="synthesise /clock at HZ from the log times instead of replaying the "
                    f"recorded one (default: recorded /clock, else {DEFAULT_CLOCK_RATE:g} Hz)")
    ap.add_argument("--no-clock", action="store_true", help="publish no /clock")
    ap.add_argument("--delay", type=float, default=0.2, metavar="S",
                    help="wait S seconds after creating the publishers (discovery; default 0.2)")
    ap.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                    help="before playing, wait up to S seconds until every topic has a "
                    "subscriber")
    return ap


def _fail(message: str) -> int:
    print(f"play.sh: error: {message}", file=sys.stderr, flush=True)
    return EXIT_BAD_INPUT


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of play.sh; returns the exit status (see the module docstring)."""
    args = build_parser().parse_args(argv)
    try:
        return _main(args)
    except KeyboardInterrupt:
        return 0
    except Exception as exc:  # never a traceback for a user
        print(f"play.sh: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1


def _main(args) -> int:
    for name in ("rate", "clock_rate"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            return _fail(f"--{name.replace('_', '-')} must be > 0, got {value}")
    try:
        rec = load_recording(args.file, args.topics,
                             optional=() if args.no_clock else (CLOCK_TOPIC,))
    except (RecordingError, PlaybackError) as exc:
        return _fail(str(exc))
    if rec.truncated:
        print(f"play.sh: warning: {args.file} is truncated ({rec.problem}); playing the "
              f"{rec.recovered} messages recovered from its complete chunks", file=sys.stderr,
              flush=True)
    if args.no_clock:
        clock_mode = "none"
    elif args.clock_rate is not None or CLOCK_TOPIC not in rec.available:
        clock_mode = "synthesize"
    else:
        clock_mode = "recorded"
    if args.delay < 0:
        return _fail(f"--delay must be >= 0, got {args.delay}")
    order, times, chan, payloads = _with_clock(rec, clock_mode,
                                               args.clock_rate or DEFAULT_CLOCK_RATE)
    if times.size == 0:
        print(f"play.sh: {args.file}: no messages to play", file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT if rec.truncated else 0
    types = dict({t: v["type"] for t, v in rec.topics.items()}, **{CLOCK_TOPIC: CLOCK_TYPE})
    try:
        return _play(args, rec, order, types, times, chan, payloads)
    except PlaybackError as exc:
        return _fail(str(exc))


def _play(args, rec: Recording, order: list, types: dict, times: np.ndarray, chan: np.ndarray,
          payloads: list) -> int:
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from .recording import message_class

    classes = {}
    for topic in order:
        enc = rec.topics.get(topic, {}).get("encoding", "cdr")
        if enc != "cdr":
            raise PlaybackError(f"{topic}: message encoding '{enc}' cannot be published "
                                "(only cdr)")
        try:
            classes[topic] = message_class(types[topic])
        except ImportError as exc:
            raise PlaybackError(f"{topic}: {exc}") from None
    stop: list = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *_: stop.append("SIGINT"))
    signal.signal(signal.SIGTERM, lambda *_: stop.append("SIGTERM"))
    node = Node("player", enable_rosout=False, start_parameter_services=False)
    try:
        pubs = [node.create_publisher(classes[t], t, _qos(rec.topics.get(t, {}).get("qos", "")))
                for t in order]
        publish = [p.handle.publish_raw for p in pubs]
        _wait_subscribers(pubs, order, args.wait_subscribers, stop)
        _sleep_until(time.perf_counter() + args.delay, stop)
        offsets = schedule(times, args.rate)
        gap = float(np.median(np.diff(offsets))) if offsets.size > 1 else 0.0
        lateness: list = []
        passes = 0
        start = time.perf_counter() + 0.01
        t_begin = start
        while not stop:
            _one_pass(publish, chan, payloads, offsets, start, stop, lateness)
            passes += 1
            if not args.loop:
                break
            start += (offsets[-1] if offsets.size else 0.0) + max(gap, 1e-3)
        elapsed = time.perf_counter() - t_begin
        _wait_acked(pubs, 2.0)
        _summary(args, rec, order, len(lateness), passes, elapsed, lateness, stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_BAD_INPUT if rec.truncated else 0


def _one_pass(publish, chan, payloads, offsets, start, stop, lateness) -> None:
    now = time.perf_counter
    sleep = time.sleep
    chan_list = chan.tolist()
    for i, off in enumerate(offsets.tolist()):
        target = start + off
        d = target - now()
        while d > 0.0:
            if stop:
                return
            sleep(min(d, 0.1))
            d = target - now()
        if stop:
            return
        publish[chan_list[i]](payloads[i])
        lateness.append(now() - target)


def _wait_acked(pubs, timeout_s: float) -> None:
    """Let reliable delivery (and repair) of the last messages finish before exiting."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for p in pubs:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        p.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))


def _sleep_until(deadline: float, stop: list) -> None:
    while not stop and (d := deadline - time.perf_counter()) > 0:
        time.sleep(min(d, 0.1))


def _wait_subscribers(pubs, order, timeout_s: float, stop: list) -> None:
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while not stop and time.monotonic() < deadline:
        missing = [t for p, t in zip(pubs, order) if p.get_subscription_count() < 1]
        if not missing:
            return
        time.sleep(0.02)
    if not stop:
        print(f"play.sh: warning: no subscriber after {timeout_s:g} s on: "
              f"{', '.join(t for p, t in zip(pubs, order) if p.get_subscription_count() < 1)}",
              file=sys.stderr, flush=True)


def _summary(args, rec, order, n, passes, elapsed, lateness, stop) -> None:
    late = np.asarray(lateness) * 1e3
    stats = (f"; lateness vs schedule p50 {np.percentile(late, 50):.3f} ms, p99 "
             f"{np.percentile(late, 99):.3f} ms, max {late.max():.3f} ms") if late.size else ""
    why = f" (stopped by {stop[0]})" if stop else ""
    print(f"play.sh: published {n} messages on {len(order)} topics ({', '.join(order)}) in "
          f"{elapsed:.3f} s, {passes} pass(es) at rate {args.rate:g}{why}{stats}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
