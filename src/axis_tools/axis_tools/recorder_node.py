"""Recorder node: every topic of the graph into one MCAP file (ros2 profile), losslessly.

``ros2 run axis_tools recorder_node --ros-args -p output_path:=run.mcap
-p run_config:=params.yaml`` (parameters: :mod:`axis_tools.recorder_parameters`).

What is stored
    The CDR bytes exactly as published (``raw=True`` subscriptions: nothing is deserialized),
    one channel per topic with the schema, ``offered_qos_profiles`` (of the publishers seen
    when the first message of the topic arrives) and type hash, written by
    :class:`axis_tools.mcap_io.RunWriter`. Metadata record ``run``: labels (scenario,
    controller, preset), software versions, the run_config path, its full text
    (``params_yaml``) and every effective parameter as ``<node>/<name>`` (see
    :func:`run_metadata`). Metadata record ``counts`` at close: messages per topic, total,
    why the recording stopped.

Time stamps
    ``log_time`` = ``publish_time`` = the run's *sample time* (so a replay with ``/clock``
    keeps the simulated timeline): for a ``Float64MultiArray`` the ``t`` of its row 0 (only the
    layout and that one double are decoded); for ``/clock`` the clock value; for every other
    topic (``/rosout``, ``/parameter_events``) the latest sample time seen so far on any array
    topic or ``/clock`` (0 before the first; a log line is stamped with the newest sample of the
    run at the moment the recorder took it).

Nothing lost, and saying so when something is
    Subscriptions are reliable, volatile, keep_last ``queue_depth`` (1000: 0.5 s of the 2 kHz
    state stream). The per-publisher ``publication_sequence_number`` of every message is
    checked: a gap means DDS never delivered a message (it happens when the machine is
    saturated and the publisher's keep_last history is shorter than the reliable repair
    needs); it is logged and counted per topic in ``counts`` (``lost/axis/state``,
    ``lost_total``), so a report knows the file is incomplete.

Cost on the 2 kHz loop (numbers: ``scripts/bench_recording.py``)
    No executor: the subscriptions are read with
    :class:`axis_common.transport.LeanWaiter` (``take_message`` on raw subscriptions, one
    reused wait set, the parameter services served from it). After each read the node sleeps
    ``read_period`` (10 ms), so messages are taken in batches: ~100 wake-ups per second
    instead of ~4600. ``t`` is read at a cached offset (:func:`recording.fast_sample_time_ns`,
    0.4 us). Measured at the graph's 2 kHz stream (4600 msg/s): 14-24 % of one core, 30-50 us
    per message, about 15 us of it in Fast DDS's shared-memory receive thread and ~20 us in
    Python (mostly mcap's record building in ``RunWriter.write``). A subscriber that only
    takes and drops the same topics slows the lockstep loop as much as the recorder does: the
    cost is that of one more DDS reader process on the two cores. ``nice`` can lower the
    Python thread's priority, but a lockstep run uses all the CPU and a niced recorder then
    falls behind its queues, so it defaults to 0.

Stopping
    * ``/axis/plant_status`` with ``finished = 1`` (or ``fault != 0``: the plant ends the run)
      and ``stop_on_finish``: keep recording ``drain_time`` s, then close and exit 0.
    * SIGINT (Ctrl-C) / SIGTERM: rclpy's own handlers are not installed
      (``SignalHandlerOptions.NO``); this node's handlers only set a flag. The loop sees it
      within 50 ms, takes what is still queued (until a pass finds nothing, at most
      ``drain_time``), finishes the file (summary, footer) and exits 0.
    * SIGKILL: every chunk already written stays readable (``RunWriter``: unbuffered file,
      chunks closed every 256 KiB or ``max_chunk_age`` = 0.25 s); at most the open chunk is
      lost.

Exit status: 0 done, 1 an I/O error while recording, 2 bad parameters (missing
``output_path``, existing file without ``overwrite``, unwritable directory, unreadable
``run_config``, unknown topic type) with a one-line message, never a traceback.
"""
from __future__ import annotations

import signal
import struct
import sys
import time
from pathlib import Path
from typing import Optional

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from axis_common.contract import PLANT_STATUS
from axis_common.paramspec import ParamError
from axis_common.ros_params import declare_group, unused_overrides
from axis_common.transport import LeanWaiter, lockstep_qos
from . import mcap_io
from .mcap_io import (FLOAT64_MULTIARRAY, MessageDefinitionError, RecordingError, RunWriter,
                      metadata_strings, qos_profiles_yaml)
from .recorder_parameters import RECORDER
from .recording import (clock_time_ns, fast_sample_time_ns, message_class, parse_topics,
                        renice, run_metadata)

__all__ = ["RecorderNode", "main", "EXIT_BAD_INPUT", "EXIT_IO_ERROR"]

#: QoS written for a topic whose publishers are unknown when its channel is registered
_FALLBACK_QOS = {"/rosout": dict(depth=1000, durability="transient_local"),
                 "/parameter_events": dict(depth=1000)}
EXIT_IO_ERROR = 1
EXIT_BAD_INPUT = 2
_WAIT_S = 0.05  # longest wait between two checks of the stop flag
_BURST = 64  # messages of one topic taken in a row before the next topic's turn


# ------------------------------------------------------------------------------- helpers
def _qos_text(profile) -> str:
    def name(policy) -> str:
        return policy.name.lower()

    return qos_profiles_yaml(depth=profile.depth, reliability=name(profile.reliability),
                             durability=name(profile.durability), history=name(profile.history),
                             liveliness=name(profile.liveliness))


# ------------------------------------------------------------------------------- the node
class _Stream:
    """One recorded topic: its lean subscription, time-stamp rule and counters.

    ``lost`` counts gaps in the publisher's ``publication_sequence_number`` (rmw message info),
    for the graph's single-publisher topics (arrays, ``/clock``): a message the DDS layer
    never delivered, so the file can say it is incomplete.
    """

    __slots__ = ("topic", "type_name", "sub", "kind", "count", "registered", "track",
                 "last_seq", "lost", "layout")

    def __init__(self, topic: str, type_name: str, kind: str) -> None:
        self.topic, self.type_name, self.kind = topic, type_name, kind
        self.sub = None
        self.count = 0
        self.registered = False
        self.track = kind != "latest"
        self.last_seq: Optional[int] = None
        self.lost = 0
        self.layout: Optional[tuple] = None  # see array_layout


class RecorderNode(Node):
    """The recorder (see the module docstring). Raises ParamError / RecordingError."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.values = p = declare_group(self, RECORDER)
        renice(int(p["nice"]))
        typos = unused_overrides(self)
        if typos:  # a shared parameter file may carry other nodes' names: warn only
            self.get_logger().warning(f"ignoring parameters the recorder does not declare: "
                                      f"{', '.join(typos)}")
        topics = parse_topics(str(p["topics"]))
        classes = {}
        for topic, type_name in topics.items():
            try:
                mcap_io.ros2msg_schema(type_name)
                classes[topic] = message_class(type_name)
            except (MessageDefinitionError, ImportError) as exc:
                raise ParamError(f"parameter 'topics': {topic}: {exc}") from None
        meta = run_metadata(str(p["run_config"]),
                            {k: str(p[k]) for k in ("scenario", "controller", "preset")})
        self.writer = self._open_writer(p)
        self.writer.add_metadata("run", meta)
        self.stop_reason = ""
        self.finish_deadline: Optional[float] = None
        self.latest_ns = 0
        self.streams: list[_Stream] = []
        qos = lockstep_qos(int(p["queue_depth"]))
        self.waiter = LeanWaiter(self)
        for topic, type_name in topics.items():
            kind = ("status" if topic == PLANT_STATUS.topic else
                    "array" if type_name == FLOAT64_MULTIARRAY else
                    "clock" if type_name == "rosgraph_msgs/msg/Clock" else "latest")
            stream = _Stream(topic, type_name, kind)
            stream.sub = self.waiter.subscribe(classes[topic], topic, qos, raw=True)
            self.streams.append(stream)
        self.get_logger().info(
            f"recording {len(topics)} topics to {self.writer.path} "
            f"(scenario={meta['scenario'] or '?'}, controller={meta['controller'] or '?'}, "
            f"preset={meta['preset'] or '?'})")

    @staticmethod
    def _open_writer(p) -> RunWriter:
        path = str(p["output_path"])
        if not path:
            raise ParamError("parameter 'output_path' is required (the MCAP file to write), "
                             "e.g. --ros-args -p output_path:=run.mcap")
        target = Path(path)
        if target.is_dir():
            raise ParamError(f"output_path '{path}' is a directory; give a file name")
        if target.exists() and not p["overwrite"]:
            raise ParamError(f"output_path '{path}' exists; remove it or set "
                             f"overwrite:=true")
        parent = target.parent
        for up in (parent, *parent.parents):  # the nearest existing ancestor must be a dir
            if up.exists():
                if not up.is_dir():
                    raise RecordingError(f"cannot create '{path}': '{up}' is not a directory")
                break
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordingError(f"cannot create the directory '{parent}' of '{path}': "
                                 f"{exc.strerror or exc}") from None
        return RunWriter(path, compression=str(p["compression"]),
                         chunk_size=int(p["chunk_size"]),
                         max_chunk_age=float(p["max_chunk_age"]))

    # -- recording --------------------------------------------------------------------
    def _register(self, stream: _Stream) -> None:
        profiles = []
        try:
            profiles = [i.qos_profile for i in self.get_publishers_info_by_topic(stream.topic)]
        except Exception:  # graph query failed: fall back to the known profile
            pass
        if profiles:
            qos = "\n".join(_qos_text(q) for q in profiles)
        else:
            qos = qos_profiles_yaml(**_FALLBACK_QOS.get(stream.topic, {"depth": 10}))
        self.writer.add_topic(stream.topic, stream.type_name, qos)
        stream.registered = True

    def _stamp(self, stream: _Stream, data: bytes) -> int:
        kind = stream.kind
        if kind == "latest":
            return self.latest_ns
        if kind == "clock":
            ns = clock_time_ns(data)
        else:
            ns, stream.layout = fast_sample_time_ns(stream.layout, data)
        if ns is None:
            return self.latest_ns
        if ns > self.latest_ns:
            self.latest_ns = ns
        if kind == "status":
            self._check_finished(data)
        return ns

    def _check_finished(self, data: bytes) -> None:
        try:
            arr = mcap_io.decode_float64_multiarray(data)
            fields = arr.dims[1][0].split(",")
            row = arr.data[arr.data_offset + (arr.dims[0][1] - 1) * arr.dims[1][2]:]
            finished = row[fields.index("finished")] == 1.0
            fault = row[fields.index("fault")]
        except (ValueError, IndexError, struct.error, UnicodeDecodeError):
            return
        if (finished or fault != 0.0) and self.finish_deadline is None \
                and self.values["stop_on_finish"]:
            why = "finished" if finished else f"fault {fault:g}"
            self.get_logger().info(f"plant status: run {why}; recording "
                                   f"{self.values['drain_time']} s more")
            self.finish_deadline = time.monotonic() + float(self.values["drain_time"])
            self.stop_reason = self.stop_reason or f"plant {why}"

    def drain(self) -> int:
        """Take and write every queued message of every topic; returns how many.

        Round robin, at most ``_BURST`` messages of one topic at a time, so that a topic
        arriving faster than it is written cannot starve the others' queues.
        """
        total = 0
        write = self.writer.write
        busy = True
        while busy:
            busy = False
            for stream in self.streams:
                take = stream.sub.handle.take_message  # raw: (cdr bytes, message info)
                msg_type = stream.sub.msg_type
                for _ in range(_BURST):
                    got = take(msg_type, True)
                    if got is None:
                        break
                    data = got[0]
                    if stream.track:
                        self._sequence(stream, got[1].get("publication_sequence_number"))
                    if not stream.registered:
                        self._register(stream)
                    ns = self._stamp(stream, data)
                    write(stream.topic, data, ns, ns, stream.count & 0xFFFFFFFF)
                    stream.count += 1
                    total += 1
                else:
                    busy = True
        return total

    def _sequence(self, stream: _Stream, seq: Optional[int]) -> None:
        last = stream.last_seq
        stream.last_seq = seq
        if seq is None or last is None or seq <= last + 1:
            return  # in order, unknown, or another publisher's numbering
        if stream.sub.publisher_count() > 1:
            stream.track = False  # several publishers: their numbers interleave
            return
        missing = seq - last - 1
        if not stream.lost:
            self.get_logger().warning(
                f"{stream.topic}: {missing} message(s) were published but never delivered "
                f"(publication sequence {last} -> {seq}); the recording is incomplete")
        stream.lost += missing

    def request_stop(self, reason: str) -> None:
        """Signal handlers call this: only sets the flag (the loop finishes the file)."""
        self.stop_reason = reason
        self.finish_deadline = 0.0  # now, also during the drain after a finished run

    def spin(self) -> None:
        read_period = float(self.values["read_period"])
        waiter = self.waiter
        while waiter.ok():
            deadline = self.finish_deadline
            if deadline is not None and time.monotonic() >= deadline:
                break
            timeout = _WAIT_S if deadline is None else \
                max(0.0, min(_WAIT_S, deadline - time.monotonic()))
            waiter.wait(timeout)
            if self.drain() and read_period > 0.0 and self.finish_deadline is None:
                time.sleep(read_period)
        self._final_drain()

    def _final_drain(self) -> None:
        limit = time.monotonic() + max(0.05, float(self.values["drain_time"]))
        while self.waiter.ok() and time.monotonic() < limit:
            if not self.drain():
                self.waiter.wait(0.02)
                if not self.drain():
                    break

    def finish(self) -> dict[str, int]:
        """Register silent topics, write the ``counts`` record, close; returns the counts."""
        counts = {s.topic: s.count for s in self.streams}
        if not self.writer.closed:
            for stream in self.streams:
                if not stream.registered:
                    self._register(stream)
            lost = {f"lost{s.topic}": s.lost for s in self.streams if s.lost}
            self.writer.add_metadata("counts", metadata_strings(
                {**counts, "total": sum(counts.values()), **lost,
                 "lost_total": sum(lost.values()),
                 "stopped_by": self.stop_reason or "shutdown"}))
            self.writer.close()
        return counts

    def destroy_node(self) -> None:
        self.waiter.close()
        super().destroy_node()


def _fatal(message: str) -> None:
    print(f"[FATAL] [recorder]: {message}", file=sys.stderr, flush=True)


def main(args: Optional[list[str]] = None) -> int:
    """Console-script entry point: record until finished / SIGINT / SIGTERM."""
    node = None
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # bad --ros-args
            _fatal(f"cannot initialise ROS (bad --ros-args?): {exc}")
            return EXIT_BAD_INPUT
        try:
            node = RecorderNode()
        except (ParamError, RecordingError) as exc:
            _fatal(str(exc))
            return EXIT_BAD_INPUT
        except Exception as exc:  # rcl / DDS errors: a message, not a traceback
            _fatal(f"cannot start: {type(exc).__name__}: {exc}")
            return EXIT_IO_ERROR

        def on_signal(signum, _frame) -> None:
            node.request_stop(signal.Signals(signum).name)

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        try:
            node.spin()
        except (OSError, RecordingError) as exc:
            _fatal(f"recording failed: {exc}")
            node.stop_reason = f"error: {exc}"
            try:
                node.finish()
            except Exception:
                node.writer.close()
            return EXIT_IO_ERROR
        counts = node.finish()
        lost = {s.topic: s.lost for s in node.streams if s.lost}
        if lost:
            node.get_logger().warning("messages published but never delivered to the recorder: "
                                      + ", ".join(f"{t} {n}" for t, n in lost.items()))
        node.get_logger().info(
            f"closed {node.writer.path} ({node.stop_reason or 'shutdown'}): "
            + ", ".join(f"{t} {n}" for t, n in counts.items())
            + f"; total {sum(counts.values())}")
        return 0
    except KeyboardInterrupt:  # Ctrl-C before the handlers were installed
        if node is not None and not node.writer.closed:
            node.finish()
        return 0
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:
                pass
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
