"""Recorder node: every topic of one graph (its namespace) into one MCAP file, losslessly.

``ros2 run axis_runtime recorder_node --ros-args -r __ns:=/axis -p output_path:=run.mcap
-p run_config:=params.yaml`` (parameters: :mod:`axis_runtime.recorder_parameters`). Main entry:
:class:`RecorderNode`. What it stores, its time stamps, how it detects losses and foreign runs,
when it stops and its exit statuses: docs/NODES.md, "Recording".
"""
from __future__ import annotations

import signal
import sys
import time
from typing import NoReturn, Optional

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from axis_common.codec import (CLOCK_TYPE, FLOAT64_MULTIARRAY, SampleTimeReader,
                               decode_clock_ns, decode_rows)
from axis_common.contract import (DEFAULT_NAMESPACE, DIAGNOSTICS_NAME, JOINT_STATE_TYPE,
                                  JOINT_STATES, PLANT_LOG, PLANT_STATUS, REFERENCE, STATE,
                                  qualify)
from axis_common.node_support import (EXIT_DATA_LOST, EXIT_FOREIGN, arm_parent_death,
                                      end_process, teardown)
from axis_common.health import (DIAGNOSTIC_ARRAY_TYPE, DIAGNOSTICS_TOPIC, TASKS,
                                DiagnosticsPublisher, recorder_health)
from axis_common.paramspec import ParamError
from axis_common.ros_params import declare_group, node_options, unused_overrides
from axis_common.run_identity import ForeignRun, RunIdentity
from axis_common.transport import NodeLoop, lockstep_qos
from .bag import BagTopic, bagfile_information, serialized_metadata, write_metadata
from .mcap_writer import (MessageDefinitionError, RecordingError, metadata_strings,
                          qos_profiles_yaml, ros2msg_schema)
from .recorder_output import open_output
from .recorder_parameters import RECORDER
from .recorder_rows import RowQueue
from .recorder_tf import TfStreams
from .recording import message_class, parse_topics, qos_text, renice, run_metadata

__all__ = ["RecorderNode", "main", "EXIT_BAD_INPUT", "EXIT_IO_ERROR"]

#: QoS written for a topic whose publishers are unknown when its channel is registered
_FALLBACK_QOS = {"/rosout": dict(depth=1000, durability="transient_local"),
                 "/robot_description": dict(depth=1, durability="transient_local"),
                 "/parameter_events": dict(depth=1000)}
EXIT_IO_ERROR = 1
EXIT_BAD_INPUT = 2
_WAIT_S = 0.05  # longest wait between two checks of the stop flag
_PEER_CHECK_S = 0.2  # wall time between two checks for the plant's publisher (peer_lost_time)
#: relative names of the streams whose rows are contiguous in k (checked for gaps)
_CONTIGUOUS = (STATE.name, PLANT_LOG.name, REFERENCE.name, DIAGNOSTICS_NAME)
#: relative names of the batched streams written one row per message
_SPLIT = (PLANT_LOG.name, REFERENCE.name, DIAGNOSTICS_NAME)
#: relative names of the plant's own per-sample streams: rows 0 .. k of a run whose final
#: plant_status says finished at sample k (the last state, the last plant_log row)
_UP_TO_FINAL = (STATE.name, PLANT_LOG.name)


#: message types whose first field is a std_msgs/Header: stamped with the header's stamp (the
#: nodes write the sample time there), not with the latest sample time seen
HEADER_FIRST = frozenset((JOINT_STATE_TYPE, DIAGNOSTIC_ARRAY_TYPE))


# ------------------------------------------------------------------------------- the node
class _Stream:
    """One recorded topic: its subscription, time-stamp rule and counters.

    ``lost`` counts samples missing between two messages of a contiguous stream (a gap in k);
    ``repeated`` rows whose k was already recorded (the plant resends state 0 once).
    """

    __slots__ = ("topic", "type_name", "sub", "kind", "count", "registered", "track",
                 "next_k", "lost", "repeated", "restarts", "times", "foreign", "split")

    def __init__(self, topic: str, type_name: str, kind: str, track: bool) -> None:
        self.topic, self.type_name, self.kind = topic, type_name, kind
        self.sub = None
        self.count = 0
        self.registered = False
        self.track = track
        self.next_k: Optional[int] = None
        self.lost = 0
        self.repeated = 0
        self.restarts = 0
        self.foreign = 0  # messages of another run, not written
        self.split = False  # a batched topic, written one row per message
        self.times = SampleTimeReader()


class RecorderNode(Node):
    """The recorder (docs/NODES.md, "Recording"). Raises ParamError / RecordingError."""

    def __init__(self) -> None:
        super().__init__("recorder", namespace=DEFAULT_NAMESPACE, **node_options())
        self.values = p = declare_group(self, RECORDER)
        renice(int(p["nice"]))
        typos = unused_overrides(self)
        if typos:  # a shared parameter file may carry other nodes' names: warn only
            self.get_logger().warning(f"ignoring parameters the recorder does not declare: "
                                      f"{', '.join(typos)}")
        self.namespace = self.get_namespace()
        topics = parse_topics(str(p["topics"]), self.namespace)
        classes = {}
        for topic, type_name in topics.items():
            try:
                ros2msg_schema(type_name)
                classes[topic] = message_class(type_name)
            except (MessageDefinitionError, ImportError) as exc:
                raise ParamError(f"parameter 'topics': {topic}: {exc}") from None
        meta = run_metadata(str(p["run_config"]),
                            {k: str(p[k]) for k in ("scenario", "controller", "preset")},
                            namespace=self.namespace)
        self.run_identity = RunIdentity(str(p["run_id"]), self)
        self.foreign = ""  # the first foreign message's description
        self.closing_foreign = False
        self.write_error: Optional[OSError] = None
        self.state_topic = STATE.topic(self.namespace)
        if self.run_identity.known:
            meta["run_id"] = self.run_identity.id
        self.writer, self.bag_dir = open_output(p)
        self.writer.add_metadata("run", meta)
        self.stop_reason = ""
        self.finish_deadline: Optional[float] = None
        self.final_k: Optional[int] = None  # the sample of the latest "finished" plant_status
        self.status_k: Optional[int] = None  # the sample of the latest plant_status
        #: the plant went away before any final status (finished or fault): the run's end
        #: never reached the recorder, however many samples that was
        self.end_missing = False
        self.latest_ns = 0
        self.streams: list[_Stream] = []
        self.received = 0
        self.status_topic = PLANT_STATUS.topic(self.namespace)
        self.peer_lost_time = float(p["peer_lost_time"])
        self._plant_seen = False
        self._plant_gone_since: Optional[float] = None
        self._next_peer_check = 0.0
        qos = lockstep_qos(int(p["queue_depth"]))
        self.loop = NodeLoop(self)
        status = PLANT_STATUS.topic(self.namespace)
        contiguous = {qualify(n, self.namespace) for n in _CONTIGUOUS}
        split = {qualify(n, self.namespace) for n in _SPLIT} if p["split_rows"] else set()
        self.rows = RowQueue(self.writer)  # written when a drain ends
        self.log_topic = PLANT_LOG.topic(self.namespace)
        self.state_view = None  # /axis/state rebuilt from plant_log (unless state is recorded)
        if self.log_topic in split and STATE.topic(self.namespace) not in topics:
            self.state_view = _Stream(STATE.topic(self.namespace), FLOAT64_MULTIARRAY, "view",
                                      False)
        if meta.get("hydraulic_plant/run_mode") == "realtime":
            # the controller skips states it never received while behind: gaps in its
            # diagnostics are its own (it logs them), not samples lost on the way here
            contiguous.discard(qualify(DIAGNOSTICS_NAME, self.namespace))
        for topic, type_name in topics.items():
            kind = ("status" if topic == status else
                    "array" if type_name == FLOAT64_MULTIARRAY else
                    "clock" if type_name == CLOCK_TYPE else
                    "stamped" if type_name in HEADER_FIRST else "latest")
            stream = _Stream(topic, type_name, kind, topic in contiguous)
            stream.split = topic in split
            stream.sub = self.create_subscription(
                classes[topic], topic, lambda data, s=stream: self._on_message(s, data), qos,
                raw=True)
            self.streams.append(stream)
        joints = qualify(JOINT_STATES, self.namespace)
        self.tf = TfStreams(joints, meta, lambda t, n: _Stream(t, n, "view", False),
                            self._register, self.rows.add_one) if joints in topics else None
        #: plant_log's stream until the run's first rows are on disk (drain), then None
        self.first_rows = next((s for s in self.streams if s.topic == self.log_topic), None)
        self.health = DiagnosticsPublisher(self, TASKS["recorder"], lambda: self.run_identity.id)
        self._health_at, self._lost_reported = 0.0, 0  # wall time of the next status
        self.get_logger().info(
            f"recording {len(topics)} topics of {self.namespace or '/'} to "
            f"{self.bag_dir or self.writer.path} "
            f"(scenario={meta['scenario'] or '?'}, controller={meta['controller'] or '?'}, "
            f"preset={meta['preset'] or '?'})")

    def _bag_information(self, counts: dict[str, int]) -> dict:
        topics = []
        for topic in self.writer.topics:
            type_name, qos, digest = self.writer.channel_info(topic)
            topics.append(BagTopic(topic, type_name, qos, digest, counts.get(topic, 0)))
        first, last = self.writer.time_range() or (0, 0)
        return bagfile_information(self.bag_dir, topics, first, last,
                                   {"run_id": self.run_identity.id})

    # -- recording --------------------------------------------------------------------
    def _register(self, stream: _Stream, like: Optional[str] = None) -> None:
        """Add the topic's channel, with the QoS of its publishers (of ``like``'s for a view
        the recorder writes itself). What is queued is written first: the file keeps the
        order of arrival."""
        self._flush()
        profiles = []
        try:
            profiles = [i.qos_profile for i in self.get_publishers_info_by_topic(
                like or stream.topic)]
        except Exception:  # graph query failed: fall back to the known profile
            pass
        if profiles:
            qos = "\n".join(qos_text(q) for q in profiles)
        else:
            qos = qos_profiles_yaml(**_FALLBACK_QOS.get(stream.topic, {"depth": 10}))
        self.writer.add_topic(stream.topic, stream.type_name, qos)
        stream.registered = True

    def _stamp(self, stream: _Stream, data: bytes) -> int:
        kind = stream.kind
        if kind == "latest":
            return self.latest_ns
        if kind == "stamped":  # the header's stamp: a Time first, as a Clock's
            ns = decode_clock_ns(data)
            return self.latest_ns if ns is None else ns
        if kind == "clock":
            ns = decode_clock_ns(data)
        elif stream.track:
            head = stream.times.head(data)
            ns = None if head is None else head[1]
            if head is not None:
                self._check_contiguous(stream, head[0], head[2])
        else:
            ns = stream.times(data)
        if kind != "clock" and kind != "latest":
            self._check_run(stream)
        if ns is None:
            return self.latest_ns
        if ns > self.latest_ns:
            self.latest_ns = ns
        if kind == "status":
            self._check_finished(data)
        return ns

    def _foreign(self, stream: _Stream, text: str) -> None:
        """A message of another run: never written. On the plant's topics (another plant in
        this namespace: a new run) the file is closed; elsewhere (a stray publisher) the
        message is dropped and counted, and the exit status says so."""
        stream.foreign += 1
        if not self.foreign:
            self.foreign = text
        if stream.kind == "status" or stream.topic in (self.state_topic, self.log_topic):
            self.get_logger().error(f"foreign publisher: {text}; closing the recording")
            self.stop_reason = self.stop_reason or f"foreign run: {text}"
            self.closing_foreign = True
            self.finish_deadline = 0.0
        elif stream.foreign == 1:
            self.get_logger().error(f"foreign publisher: {text}; not recording its messages")

    def _check_run(self, stream: _Stream) -> None:
        """The message just read belongs to this run (adopting the first id seen), else
        :class:`ForeignRun`."""
        found, run = stream.times.run, self.run_identity
        if found is None or found == run.id:
            return
        if not run.known and found:
            run.adopt(found)
            self.get_logger().info(f"run id {found} (adopted from {stream.topic})")
            return
        raise ForeignRun(run.describe(stream.topic, found))

    def _check_contiguous(self, stream: _Stream, k: int, rows: int) -> None:
        expected = stream.next_k
        if expected is None or k == expected:
            stream.next_k = k + rows
        elif k > expected:
            missing = k - expected
            if not stream.lost:
                self.get_logger().warning(
                    f"{stream.topic}: samples {expected}..{k - 1} never reached the recorder "
                    f"({missing} sample(s)); the recording is incomplete")
            stream.lost += missing
            stream.next_k = k + rows
        elif k == 0 and expected > 1:
            stream.restarts += 1
            self.get_logger().warning(
                f"{stream.topic}: the sample index restarted at 0 after {expected - 1}: "
                f"another run is being recorded into {self.writer.path}")
            stream.next_k = rows
        else:
            stream.repeated += min(rows, expected - k)
            stream.next_k = max(expected, k + rows)

    def _check_finished(self, data: bytes) -> None:
        rows, _problem = decode_rows(data, PLANT_STATUS)
        if not rows:
            return
        row = rows[-1]
        self.status_k = int(row[PLANT_STATUS.index("k")])
        finished = row[PLANT_STATUS.index("finished")] == 1.0
        fault = row[PLANT_STATUS.index("fault")]
        if finished and fault == 0.0:
            self.final_k = int(row[PLANT_STATUS.index("k")])
        if (finished or fault != 0.0) and self.finish_deadline is None \
                and self.values["stop_on_finish"]:
            why = "finished" if finished else f"fault {fault:g}"
            self.get_logger().info(f"plant status: run {why}; recording "
                                   f"{self.values['drain_time']} s more")
            self.finish_deadline = time.monotonic() + float(self.values["drain_time"])
            self.stop_reason = self.stop_reason or f"plant {why}"

    def _on_message(self, stream: _Stream, data: bytes) -> None:
        """Subscription callback: stamp and write one message of this run."""
        if self.closing_foreign or self.write_error is not None:
            return
        try:
            ns = self._stamp(stream, data)
        except ForeignRun as exc:
            self._foreign(stream, str(exc))
            return
        try:
            if not stream.registered:
                self._register(stream)
            if stream.split:
                self._write_rows(stream, data, ns)
            else:
                self._write_one(stream, data, ns)
        except OSError as exc:  # a full disk: stop writing, keep what is written
            self._write_failed(exc)
            return
        self.received += 1

    def _write_one(self, stream: _Stream, data, ns: int) -> None:
        self.rows.add_one(stream.topic, data, ns, stream.count)
        stream.count += 1
        if self.tf is not None and stream.topic == self.tf.source:  # the 3D view's streams
            self.tf.write(data, ns)

    def _write_rows(self, stream: _Stream, data: bytes, ns: int) -> None:
        """A batched topic: every row as a message of its own, stamped with its own t (so a
        plot of data[i] has every sample); plant_log rows also as the states they hold
        (queued, :mod:`axis_runtime.recorder_rows`)."""
        block = self.rows.parse(data, ns)
        if block is None:  # not a samples array: as it came
            self._write_one(stream, data, ns)
            return
        view = self.state_view if stream.topic == self.log_topic else None
        if view is not None and not view.registered:
            self._register(view, like=stream.topic)
        last = self.rows.add_block(block, stream, view, self.run_identity.id)
        self.latest_ns = max(self.latest_ns, ns if last is None else last)

    def _flush(self) -> None:
        """Write what the callbacks queued (one call per drain)."""
        try:
            self.rows.flush()
        except OSError as exc:  # a full disk: stop writing, keep what is written
            self._write_failed(exc)

    def _write_failed(self, exc: OSError) -> None:
        self.write_error = exc
        self.stop_reason = f"error: {exc.strerror or exc}"
        self.finish_deadline = 0.0

    def drain(self) -> int:
        """Serve every event already queued at the executor (each callback queues its
        message), then write them all; returns how many messages were taken."""
        start = self.received
        ok, spin_once = self.loop.ok, self.loop.executor.spin_once
        while ok():
            before = self.received
            spin_once(timeout_sec=0.0)
            if self.received == before:
                break
        self._flush()
        if self.first_rows is not None and self.first_rows.count and not self.writer.closed:
            # the chunk holding the run's first samples goes to disk at once (not after
            # max_chunk_age): a recorder killed early in a run still leaves its start
            self.writer.flush()
            self.first_rows = None
        return self.received - start

    def request_stop(self, reason: str) -> None:
        """Signal handlers call this: only sets the flag (the loop finishes the file)."""
        self.stop_reason = reason
        self.finish_deadline = 0.0  # now, also during the drain after a finished run

    def _check_plant_present(self, now: float) -> None:
        """peer_lost_time: stop once plant_status has had a publisher and has none any more."""
        if self.peer_lost_time <= 0.0 or now < self._next_peer_check \
                or self.finish_deadline is not None:
            return
        self._next_peer_check = now + _PEER_CHECK_S
        try:  # matched at the DDS level (the graph cache lags when a participant goes)
            present = any(s.sub.get_publisher_count() > 0 for s in self.streams
                          if s.kind == "status")
        except Exception:  # noqa: BLE001 - context going down: the loop ends anyway
            return
        if present:
            self._plant_seen, self._plant_gone_since = True, None
            return
        if not self._plant_seen:
            return
        if self._plant_gone_since is None:
            self._plant_gone_since = now
        elif now - self._plant_gone_since >= self.peer_lost_time:
            why = (f"plant lost ({self.status_topic} has had no publisher for "
                   f"{self.peer_lost_time:g} s, without a final status)")
            self.end_missing = True
            self.get_logger().warning(f"{why}: closing the recording")
            self.stop_reason = self.stop_reason or why
            self.finish_deadline = now

    def spin(self) -> None:
        read_period = float(self.values["read_period"])
        loop = self.loop
        while loop.ok():
            self._check_plant_present(time.monotonic())
            self._diagnose(time.monotonic())
            deadline = self.finish_deadline
            if deadline is not None and time.monotonic() >= deadline:
                break
            timeout = _WAIT_S if deadline is None else \
                max(0.0, min(_WAIT_S, deadline - time.monotonic()))
            before = self.received
            loop.wait(timeout)
            if self.received != before:
                self.drain()
                if read_period > 0.0 and self.finish_deadline is None:
                    time.sleep(read_period)
        self._final_drain()

    def _diagnose(self, now: float, last: bool = False):
        """The recorder's status on /diagnostics about once a second of wall time; returns
        the message published (None when it was not time yet)."""
        if not last and now < self._health_at:
            return None
        self._health_at = now + 1.0
        lost = sum(s.lost for s in self.streams)
        error = "" if self.write_error is None else str(self.write_error)
        msg = self.health.publish(recorder_health(lost, self._lost_reported, error,
                                                  self.received, self.latest_ns * 1e-9),
                                  self.latest_ns * 1e-9)
        self._lost_reported = lost
        return msg

    def _record_own_status(self, msg) -> None:
        """The recorder's last status into its own file too: it comes after the last drain
        (a loss counted at the end, :meth:`_count_missing_tail`, would otherwise be on
        /diagnostics for the viewers but not in the recording)."""
        from rclpy.serialization import serialize_message

        stream = next((s for s in self.streams if s.topic == DIAGNOSTICS_TOPIC), None)
        if stream is None or msg is None:
            return
        if not stream.registered:
            self._register(stream)
        if self.writer.write(stream.topic, serialize_message(msg), self.latest_ns):
            stream.count += 1

    def _final_drain(self) -> None:
        limit = time.monotonic() + max(0.05, float(self.values["drain_time"]))
        while self.loop.ok() and time.monotonic() < limit:
            before = self.received
            self.loop.wait(0.02)
            self.drain()
            if self.received == before:
                break

    def close(self) -> None:
        """Destroy the node (what :func:`~axis_common.node_support.teardown` calls)."""
        self.destroy_node()

    def _count_missing_tail(self) -> None:
        """The run finished at sample k (its final plant_status): rows the plant's per-sample
        streams never delivered after the last one recorded (up to k) are lost too. A gap
        between two messages is counted as it comes (``_check_contiguous``); a stream whose
        last messages never arrived (the plant gone before DDS repaired what the recorder
        missed: a recorder stalled for longer than the plant waits for acknowledgements) has
        no message after the gap to show it, and the file would end short without a word."""
        if self.final_k is None or self.closing_foreign or self.write_error is not None:
            return
        sample_streams = {qualify(n, self.namespace) for n in _UP_TO_FINAL}
        for stream in self.streams:
            if stream.topic not in sample_streams or not stream.track:
                continue
            first = 0 if stream.next_k is None else stream.next_k
            if first > self.final_k:
                continue
            missing = self.final_k + 1 - first
            self.get_logger().warning(
                f"{stream.topic}: samples {first}..{self.final_k} never reached the recorder "
                f"(the plant's final status is sample {self.final_k}; {missing} sample(s)); "
                f"the recording is incomplete")
            stream.lost += missing
            stream.next_k = self.final_k + 1

    def finish(self) -> dict[str, int]:
        """Register silent topics, write the ``counts`` record, close; returns the counts."""
        views = [self.state_view] if self.state_view is not None else []
        views += list(self.tf.streams) if self.tf is not None else []
        if not self.writer.closed:
            self._count_missing_tail()
            # for the viewers and the file: after the drain
            self._record_own_status(self._diagnose(time.monotonic(), last=True))
        counts = {s.topic: s.count for s in (*self.streams, *views)}
        if not self.writer.closed:
            self.rows.flush()
            for stream in self.streams:
                if not stream.registered:
                    self._register(stream)
            lost = {f"lost{s.topic}": s.lost for s in self.streams if s.lost}
            foreign = {f"foreign{s.topic}": s.foreign for s in self.streams if s.foreign}
            restarts = sum(s.restarts for s in self.streams)
            self.writer.add_metadata("counts", metadata_strings(
                {**counts, "total": sum(counts.values()), **lost,
                 "lost_total": sum(lost.values()), "restarts": restarts,
                 **foreign, "run_id": self.run_identity.id,
                 **({"end_missing": 1} if self.end_missing else {}),
                 "stopped_by": self.stop_reason or "shutdown"}))
            information = self._bag_information(counts) if self.bag_dir else None
            if information is not None:  # what the rosbag2 MCAP storage plugin writes
                self.writer.add_metadata("rosbag2", {
                    "serialized_metadata": serialized_metadata(information)})
            self.writer.close()
            if information is not None:
                write_metadata(self.bag_dir, information)
        return counts

    def destroy_node(self) -> None:
        self.loop.close()
        super().destroy_node()


def _fatal(message: str) -> None:
    print(f"[FATAL] [recorder]: {message}", file=sys.stderr, flush=True)


def main(args: Optional[list[str]] = None) -> NoReturn:
    """Console-script entry point: record until finished / SIGINT / SIGTERM; the node is then
    destroyed and rclpy shut down under the nodes' teardown watchdog (the file is closed by
    then: a middleware that hangs in its teardown cannot keep the process alive), and the
    process ends with the status at once (``end_process``: not through the interpreter's
    finalization, where no watchdog is armed any more)."""
    arm_parent_death()  # started by launch.sh: a SIGTERM when it dies, even by SIGKILL
    holder: list[RecorderNode] = []
    code = EXIT_IO_ERROR
    try:
        code = _record(args, holder)
    finally:
        teardown(holder, "recorder", code)
    end_process(code)


def _record(args: Optional[list[str]], holder: list) -> int:
    node = None
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # bad --ros-args
            _fatal(f"cannot initialise ROS (bad --ros-args?): {exc}")
            return EXIT_BAD_INPUT
        try:
            node = RecorderNode()
            holder.append(node)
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
            if node.write_error is not None:
                raise node.write_error
        except (OSError, RecordingError) as exc:
            if isinstance(exc, OSError):
                node.writer.abort()  # nothing more: what is on disk stays readable
                _fatal(f"recording failed: {exc.strerror or exc} after "
                       f"{node.writer.messages_flushed} messages; those stay readable in "
                       f"{node.writer.path}")
                return EXIT_IO_ERROR
            _fatal(f"recording failed: {exc}")
            node.stop_reason = f"error: {exc}"
            try:
                node.finish()
            except Exception:  # noqa: BLE001 - the file must still end readable
                node.writer.abort()
            return EXIT_IO_ERROR
        counts = node.finish()
        lost = {s.topic: s.lost for s in node.streams if s.lost}
        node.get_logger().info(
            f"closed {node.writer.path} ({node.stop_reason or 'shutdown'}): "
            + ", ".join(f"{t} {n}" for t, n in counts.items())
            + f"; total {sum(counts.values())}")
        if node.foreign:
            return EXIT_FOREIGN
        if node.end_missing:
            last = "none" if node.status_k is None else f"sample {node.status_k}"
            node.get_logger().error(
                f"recording incomplete: the plant went away before its final status (its last "
                f"status: {last}), so the run's end never reached the recorder"
                + (f"; lost_total={sum(lost.values())} samples in the gaps" if lost else ""))
            return EXIT_DATA_LOST
        if lost:
            node.get_logger().error(
                f"recording incomplete: lost_total={sum(lost.values())} samples never reached "
                f"the recorder (" + ", ".join(f"{t} {n}" for t, n in lost.items()) + ")")
            return EXIT_DATA_LOST
        return 0
    except KeyboardInterrupt:  # Ctrl-C before the handlers were installed
        if node is not None and not node.writer.closed:
            node.finish()
        return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
