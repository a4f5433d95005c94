"""``scripts/play.sh BAG|FILE.mcap [--rate X] [--topics T ...] [--loop] [--clock-rate HZ]``.

Main entry: :func:`main`. Republishes a recording's topics as recorded (types, CDR bytes, QoS,
timing) and ``/clock``, so a controller can run against a recorded plant or a plot tool be fed
live. Timing, the clock, ``--loop`` and the exit statuses: docs/NODES.md, "Viewing a run".
"""
from __future__ import annotations

import argparse
import math
import random
import signal
import sys
import time
from array import array
from dataclasses import dataclass, field
from typing import Iterator, Optional, Sequence

import numpy as np
from axis_common.codec import CLOCK_TYPE, encode_clock
from axis_common.contract import CLOCK_TOPIC
from axis_common.yaml_io import YamlError, parse_yaml
from .cli import EXIT_BAD_INPUT, Parser, fail, real, run_cli
from .mcap_reader import RecordingError, iter_messages, resolve_input

__all__ = ["Recording", "PlaybackError", "load_recording", "drop_topic", "events", "main",
           "DEFAULT_CLOCK_RATE", "MAX_CLOCK_RATE"]

DEFAULT_CLOCK_RATE = 100.0
#: Highest --clock-rate [Hz]: one tick per 10 us, beyond what one process can publish.
MAX_CLOCK_RATE = 100_000.0
MIN_DEPTH = 1000
_LATENESS_SAMPLES = 100_000  # lateness values kept for the percentiles (a uniform sample)


class PlaybackError(Exception):
    """Bad input for playback (unknown topic, type not installed, bad option)."""


@dataclass
class Recording:
    """Messages of a recording in log-time order (file order among equal times)."""

    path: str
    topics: dict  # topic -> {"type": str, "qos": str, "encoding": str}
    times: np.ndarray  # int64 ns, sorted
    channel: np.ndarray  # index into topic_order
    payloads: list  # bytes
    topic_order: list
    truncated: bool = False
    problem: str = ""
    recovered: int = 0  # messages recovered in the file (all topics)
    available: list = field(default_factory=list)  # every topic of the file
    corruption: str = ""  # chunks skipped as corrupt ('' if none), see mcap_reader

    @property
    def damaged(self) -> bool:
        return self.truncated or bool(self.corruption)


def load_recording(path: str, topics: Optional[Sequence[str]] = None,
                   optional: Sequence[str] = ()) -> Recording:
    """Read the messages of ``topics`` (default: all), plus ``optional`` ones if recorded.

    Raises :class:`RecordingError` (missing, not MCAP, corrupt) or :class:`PlaybackError`
    (a requested topic is not recorded). A truncated file yields what is readable
    (``truncated`` set).
    """
    want = None if topics is None else set(topics) | set(optional)
    stream = iter_messages(path, want)
    rows = [(m.log_time, m.topic, bytes(m.data)) for m in stream]
    info = stream.info
    available = sorted(info.topics)
    if topics is not None:
        unknown = sorted(set(topics) - set(info.topics))
        if unknown:
            raise PlaybackError(
                f"topic(s) not in {path}: {', '.join(unknown)} (recorded topics: "
                f"{', '.join(available) or 'none'})")
    order = [t for t in available if want is None or t in want]
    index = {t: i for i, t in enumerate(order)}
    meta = {t: {"type": info.topics[t]["type"],
                "qos": info.topics[t]["metadata"].get("offered_qos_profiles", ""),
                "encoding": info.topics[t]["message_encoding"]} for t in order}
    times = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
    chan = np.fromiter((index[r[1]] for r in rows), dtype=np.int64, count=len(rows))
    sort = np.argsort(times, kind="stable")
    payloads = [rows[i][2] for i in sort]
    return Recording(str(path), meta, times[sort], chan[sort], payloads, order, info.truncated,
                     info.problem, info.messages, available, info.corruption)


def drop_topic(rec: Recording, topic: str) -> Recording:
    """``rec`` without ``topic`` (e.g. the recorded /clock when it is synthesised instead)."""
    if topic not in rec.topic_order:
        return rec
    ci = rec.topic_order.index(topic)
    keep = rec.channel != ci
    chan = rec.channel[keep]
    order = [t for t in rec.topic_order if t != topic]
    return Recording(rec.path, {t: v for t, v in rec.topics.items() if t != topic},
                     rec.times[keep], np.where(chan > ci, chan - 1, chan),
                     [p for p, k in zip(rec.payloads, keep.tolist()) if k], order,
                     rec.truncated, rec.problem, rec.recovered, rec.available, rec.corruption)


def events(times: Sequence[int], channel: Sequence[int], clock_period_ns: Optional[int] = None,
           clock_channel: int = -1) -> Iterator[tuple[int, int, int]]:
    """``(time ns, channel, message index)`` of the messages (sorted ``times``) merged, lazily,
    with clock ticks every ``clock_period_ns`` from the first to the last time (message index
    -1, channel ``clock_channel``; a tick goes first among equal times). Memory does not
    depend on the tick rate."""
    n = len(times)
    i = 0
    if clock_period_ns and n:
        for tick in range(int(times[0]), int(times[-1]) + 1, int(clock_period_ns)):
            while i < n and times[i] < tick:
                yield times[i], channel[i], i
                i += 1
            yield tick, clock_channel, -1
    while i < n:
        yield times[i], channel[i], i
        i += 1


class _Lateness:
    """Count, maximum and a bounded uniform sample (reservoir) of lateness values [s]."""

    def __init__(self, keep: int = _LATENESS_SAMPLES) -> None:
        self.n, self.max, self.keep = 0, -math.inf, keep
        self.sample = array("d")
        self._rng = random.Random(0)

    def add(self, value: float) -> None:
        self.n += 1
        if value > self.max:
            self.max = value
        if len(self.sample) < self.keep:
            self.sample.append(value)
        else:
            j = self._rng.randrange(self.n)
            if j < self.keep:
                self.sample[j] = value


def _qos(text: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliability, durability, depth = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 10
    try:
        profiles = parse_yaml(text, "the recorded QoS profiles") if text else None
    except YamlError:  # malformed or outside the bounds: the defaults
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


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="play.sh", description="Republish a recorded run (MCAP) with its recorded timing.")
    ap.add_argument("file", metavar="BAG|FILE.mcap",
                    help="a rosbag2 bag directory (as launch.sh writes: DIR/run) or an MCAP file")
    ap.add_argument("--rate", type=real, default=1.0,
                    help="playback speed factor (2 = twice as fast; default 1)")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                    help="play only these topics (default: all recorded)")
    ap.add_argument("--loop", action="store_true", help="replay until Ctrl-C")
    ap.add_argument("--clock-rate", type=real, default=None, metavar="HZ",
                    help="synthesise /clock at HZ from the log times instead of replaying the "
                    f"recorded one (default: recorded /clock, else {DEFAULT_CLOCK_RATE:g} Hz)")
    ap.add_argument("--no-clock", action="store_true", help="publish no /clock")
    ap.add_argument("--delay", type=real, default=0.2, metavar="S",
                    help="wait S seconds after creating the publishers (discovery; default 0.2)")
    ap.add_argument("--wait-subscribers", type=real, default=0.0, metavar="S",
                    help="before playing, wait up to S seconds until every topic has a "
                    "subscriber")
    return ap


def _fail(message: str) -> int:
    return fail("play.sh", message)


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of play.sh; returns the exit status (docs/NODES.md, "Viewing a run")."""
    return run_cli("play.sh", _main, build_parser().parse_args(argv), interrupted=0)


def _check_args(args) -> Optional[str]:
    """The first bad option, as a one-line message, or None."""
    for name in ("rate", "clock_rate"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            return f"--{name.replace('_', '-')} must be > 0, got {value}"
    if args.clock_rate is not None and args.clock_rate > MAX_CLOCK_RATE:
        return (f"--clock-rate must be <= {MAX_CLOCK_RATE:g} Hz (one tick per "
                f"{1e6 / MAX_CLOCK_RATE:g} us), got {args.clock_rate:g}")
    for name in ("delay", "wait_subscribers"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            return f"--{name.replace('_', '-')} must be a finite number >= 0, got {value}"
    return None


def _main(args) -> int:
    problem = _check_args(args)
    if problem:
        return _fail(problem)
    try:
        _path, note = resolve_input(args.file)
        if note:
            print(f"play.sh: warning: {note}", file=sys.stderr, flush=True)
        rec = load_recording(args.file, args.topics,
                             optional=() if args.no_clock else (CLOCK_TOPIC,))
    except (RecordingError, PlaybackError) as exc:
        return _fail(str(exc))
    if rec.truncated:
        print(f"play.sh: warning: {args.file} is truncated ({rec.problem}); playing the "
              f"{rec.recovered} messages recovered from its complete chunks", file=sys.stderr,
              flush=True)
    if rec.corruption:
        print(f"play.sh: warning: {args.file} is corrupt ({rec.corruption}); playing the "
              f"{rec.recovered} messages of its intact chunks", file=sys.stderr, flush=True)
    synthesize = not args.no_clock and (args.clock_rate is not None
                                        or CLOCK_TOPIC not in rec.available)
    if args.no_clock or synthesize:  # the recorded /clock (if any) is not replayed
        rec = drop_topic(rec, CLOCK_TOPIC)
    if args.topics is None:  # all of them: the ones whose type is not installed are said
        rec = _drop_uninstalled(rec)
    if rec.times.size == 0:
        print(f"play.sh: {args.file}: no messages to play", file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT if rec.damaged else 0
    order = list(rec.topic_order) + ([CLOCK_TOPIC] if synthesize else [])
    period_ns = int(round(1e9 / (args.clock_rate or DEFAULT_CLOCK_RATE))) if synthesize else 0
    types = dict({t: v["type"] for t, v in rec.topics.items()}, **{CLOCK_TOPIC: CLOCK_TYPE})
    try:
        return _play(args, rec, order, types, period_ns)
    except PlaybackError as exc:
        return _fail(str(exc))


def _drop_uninstalled(rec: Recording) -> Recording:
    """``rec`` without the topics whose message type this machine cannot import (a recording
    holds ``/tf``, whose tf2_msgs may not be installed), each said in one warning line; asked
    for by ``--topics``, such a topic is an error instead."""
    from .recording import message_class

    for topic in list(rec.topic_order):
        try:
            message_class(rec.topics[topic]["type"])
        except ImportError as exc:
            print(f"play.sh: warning: {topic} is not played: {exc}", file=sys.stderr,
                  flush=True)
            rec = drop_topic(rec, topic)
    return rec


def _play(args, rec: Recording, order: list, types: dict, period_ns: int) -> int:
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
        publish = [p.publish for p in pubs]  # serialized bytes: Publisher.publish accepts them
        _wait_subscribers(pubs, order, args.wait_subscribers, stop)
        _sleep_until(time.perf_counter() + args.delay, stop)
        times = rec.times.tolist()
        span = (times[-1] - times[0]) * 1e-9 / args.rate
        gap = float(np.median(np.diff(rec.times))) * 1e-9 / args.rate if len(times) > 1 else 0.0
        lateness = _Lateness()
        passes = 0
        start = time.perf_counter() + 0.01
        t_begin = start
        while not stop:
            start = _one_pass(publish, events(times, rec.channel.tolist(), period_ns,
                                              len(order) - 1),
                              rec.payloads, times[0], 1e-9 / args.rate, start, stop, lateness,
                              anchor=passes == 0)
            passes += 1
            if not args.loop:
                break
            start += span + max(gap, 1e-3)
        elapsed = time.perf_counter() - t_begin
        _wait_acked(pubs, 2.0)
        _summary(args, order, passes, elapsed, lateness, stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_BAD_INPUT if rec.damaged else 0


def _one_pass(publish, stream, payloads, t0_ns: int, scale: float, start: float, stop: list,
              lateness: _Lateness, anchor: bool = False) -> float:
    """Publish every event of ``stream`` at ``start + (t - t0) * scale`` (wall clock); returns
    ``start``. ``anchor``: the schedule moves by the time the first publish took beyond its
    target. That first message opens each subscriber's shared-memory port in Fast DDS, which can
    take a third of a second (docs/NODES.md, "Tools beside a running graph"); without the move
    the messages due meanwhile went out at once, one bunch, instead of spaced."""
    now = time.perf_counter
    sleep = time.sleep
    for t_ns, ch, i in stream:
        target = start + (t_ns - t0_ns) * scale
        d = target - now()
        while d > 0.0:
            if stop:
                return start
            sleep(min(d, 0.1))
            d = target - now()
        if stop:
            return start
        publish[ch](payloads[i] if i >= 0 else encode_clock(t_ns))
        late = now() - target
        lateness.add(late)
        if anchor:
            start, anchor = start + max(late, 0.0), False
    return start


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


def _summary(args, order, passes, elapsed, lateness: _Lateness, stop) -> None:
    late = np.asarray(lateness.sample) * 1e3
    stats = (f"; lateness vs schedule p50 {np.percentile(late, 50):.3f} ms, p99 "
             f"{np.percentile(late, 99):.3f} ms, max {lateness.max * 1e3:.3f} ms"
             ) if late.size else ""
    why = f" (stopped by {stop[0]})" if stop else ""
    print(f"play.sh: published {lateness.n} messages on {len(order)} topics ({', '.join(order)}) "
          f"in {elapsed:.3f} s, {passes} pass(es) at rate {args.rate:g}{why}{stats}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
