"""Recorder node: every topic of the graph into one MCAP file (ros2 profile), losslessly.

``ros2 run ppc_controller recorder_node --ros-args -p output_path:=run.mcap
-p run_config:=params.yaml`` (parameters: :mod:`ppc_controller.recorder_parameters`).

What is stored
    The CDR bytes exactly as published (``raw=True`` subscriptions: nothing is deserialized),
    one channel per topic with the schema, ``offered_qos_profiles`` (of the publishers seen
    when the first message of the topic arrives) and type hash, written by
    :class:`ppc_controller.mcap_io.RunWriter`. Metadata record ``run``: labels (scenario,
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

Cost on the 2 kHz loop
    No executor: the subscriptions are read with
    :class:`hydraulic_plant.transport.LeanWaiter` (``take_message`` on raw subscriptions, one
    reused wait set, the parameter services served from it). After each read the node sleeps
    ``read_period`` (10 ms): messages queue in the subscriptions (reliable, volatile,
    keep_last ``queue_depth`` = 1000, i.e. 0.5 s of the 2 kHz state stream) and are taken in
    batches, so the recorder wakes ~100 times per second instead of ~4400 (measured in
    ``scripts/bench_recording.py``).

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

import datetime as _dt
import importlib
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Mapping, Optional

import rclpy
import yaml
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from hydraulic_plant.contract import ALL_ARRAYS, CLOCK_TOPIC, PLANT_STATUS
from hydraulic_plant.paramspec import ParamError
from . import mcap_io
from hydraulic_plant.ros_params import declare_group, unused_overrides
from hydraulic_plant.transport import LeanWaiter, lockstep_qos
from .mcap_io import (FLOAT64_MULTIARRAY, MessageDefinitionError, RecordingError, RunWriter,
                      metadata_strings, qos_profiles_yaml)
from .recorder_parameters import RECORDER

__all__ = ["DEFAULT_TOPICS", "RecorderNode", "main", "message_class", "parse_topics",
           "run_metadata", "sample_time_ns", "clock_time_ns", "software_versions"]

#: topic -> type recorded by default
DEFAULT_TOPICS: dict[str, str] = {
    **{c.topic: FLOAT64_MULTIARRAY for c in ALL_ARRAYS},
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    "/rosout": "rcl_interfaces/msg/Log",
}
#: QoS written for a topic whose publishers are unknown when its channel is registered
_FALLBACK_QOS = {"/rosout": dict(depth=1000, durability="transient_local"),
                 "/parameter_events": dict(depth=1000)}
EXIT_IO_ERROR = 1
EXIT_BAD_INPUT = 2
_WAIT_S = 0.05  # longest wait between two checks of the stop flag


# ------------------------------------------------------------------------------- helpers
def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type`` (``std_msgs/msg/Float64MultiArray`` ->
    ``std_msgs.msg.Float64MultiArray``). Raises ``ImportError`` with the reason."""
    pkg, ns, name = mcap_io._split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"message type '{type_name}' is not importable as {pkg}.{ns}.{name} "
                          f"({exc}); install its ROS 2 package") from None


def parse_topics(text: str) -> dict[str, str]:
    """``topics`` parameter -> ``{topic: type}``. Empty: :data:`DEFAULT_TOPICS`.

    Entries are separated by commas or blanks: ``/name`` (a default topic) or
    ``/name=pkg/msg/Type``. Raises :class:`ParamError` for an entry without a known type.
    """
    entries = [e for e in re.split(r"[,\s]+", text.strip()) if e]
    if not entries:
        return dict(DEFAULT_TOPICS)
    out: dict[str, str] = {}
    for entry in entries:
        name, _, type_name = entry.partition("=")
        name = name if name.startswith("/") else "/" + name
        type_name = type_name or DEFAULT_TOPICS.get(name, "")
        if not type_name:
            raise ParamError(f"parameter 'topics': '{name}' is not a graph topic; give its type "
                             f"as {name}=pkg/msg/Type (graph topics: {', '.join(DEFAULT_TOPICS)})")
        out[name] = type_name
    return out


_F64 = {"<": struct.Struct("<d").unpack_from, ">": struct.Struct(">d").unpack_from}
_CLOCK = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}


def sample_time_ns(cdr: bytes) -> Optional[int]:
    """``t`` of row 0 of a contract ``Float64MultiArray`` (CDR) in ns, or ``None``.

    Only the layout and the one double are decoded (:func:`mcap_io._parse_f64ma`, ~3 us).
    ``None`` if the message is malformed, has no rows, is not labelled ``k,t,...`` or its
    ``t`` is negative or not finite.
    """
    try:
        dims, offset, start, n, bo = mcap_io._parse_f64ma(cdr)
        if len(dims) < 2 or dims[0][1] < 1 or not dims[1][0].startswith("k,t") or n < offset + 2:
            return None
        t = _F64[bo](cdr, start + 8 * (offset + 1))[0]
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    if not 0.0 <= t < 1.8e10:  # also refuses nan
        return None
    return int(round(t * 1e9))


def clock_time_ns(cdr: bytes) -> Optional[int]:
    """Time of a ``rosgraph_msgs/Clock`` (CDR) in ns, or ``None``."""
    try:
        sec, nsec = _CLOCK["<" if cdr[1] & 1 else ">"](cdr, 4)
    except (IndexError, struct.error):
        return None
    return sec * 1_000_000_000 + nsec if sec >= 0 else None


def _package_version(package: str) -> str:
    try:
        from ament_index_python.packages import get_package_share_directory
        text = Path(get_package_share_directory(package), "package.xml").read_text()
        m = re.search(r"<version>\s*([^<\s]+)\s*</version>", text)
        if m:
            return m.group(1)
    except Exception:  # not installed in an ament prefix (source tree)
        pass
    try:
        from importlib.metadata import version
        return version(package)
    except Exception:
        return "unknown"


def _git_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty",
                              "--abbrev=12"], capture_output=True, text=True, timeout=2.0)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def software_versions() -> dict[str, str]:
    """Versions of the project's packages (package.xml), its git revision and mcap."""
    versions = {f"version/{p}": _package_version(p)
                for p in ("ppc_controller", "hydraulic_plant", "reference_gen")}
    versions["software_version"] = versions["version/ppc_controller"]
    rev = _git_revision()
    if rev:
        versions["software_revision"] = rev
    versions["mcap_library"] = mcap_io.LIBRARY
    return versions


def _flatten(tree: Mapping, prefix: str = "") -> dict[str, object]:
    flat: dict[str, object] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


_LABEL_RE = re.compile(r"\b(scenario|controller|preset)\s*[=:]\s*([A-Za-z0-9_.-]+)")


def run_metadata(run_config: str = "", labels: Optional[Mapping[str, str]] = None
                 ) -> dict[str, str]:
    """The ``run`` metadata record (string -> string).

    From ``run_config`` (a ROS params YAML ``node: {ros__parameters: {...}}``, e.g. the
    ``params.yaml`` of ``simulation.write_outputs``): every parameter as ``<node>/<name>`` (nested
    keys joined with dots, values by :func:`mcap_io.metadata_strings`: floats exact), the whole
    text as ``params_yaml``. Labels ``scenario``, ``controller``, ``preset``, first found wins:
    ``labels`` (non-empty values), a top-level ``labels:`` mapping of the YAML, ``key=value``
    in its leading comment lines, then ``reference_gen/scenario`` and
    ``ppc_controller/controller_type``. Plus :func:`software_versions` and ``recorded_at``.
    Raises :class:`ParamError` if the file cannot be read or is not a parameter file.
    """
    meta: dict[str, object] = {}
    found: dict[str, str] = {}
    if run_config:
        path = Path(run_config)
        try:
            text = path.read_text()
            data = yaml.safe_load(text) or {}
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamError(f"run_config '{run_config}' cannot be read: "
                             f"{getattr(exc, 'strerror', None) or exc}") from None
        except yaml.YAMLError as exc:
            raise ParamError(f"run_config '{run_config}' is not valid YAML: {exc}") from None
        if not isinstance(data, dict):
            raise ParamError(f"run_config '{run_config}': expected node: {{ros__parameters: ...}}")
        file_labels = data.pop("labels", None)
        for line in text.splitlines():
            if not line.startswith("#"):
                break
            for key, value in _LABEL_RE.findall(line):
                found.setdefault(key, value)
        if isinstance(file_labels, dict):
            found.update({k: str(v) for k, v in file_labels.items()
                          if k in ("scenario", "controller", "preset")})
        for node, section in data.items():
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if not isinstance(params, dict):
                raise ParamError(f"run_config '{run_config}': section '{node}' has no "
                                 f"'ros__parameters' mapping")
            for name, value in _flatten(params).items():
                meta[f"{str(node).lstrip('/')}/{name}"] = value
        meta["run_config"] = str(path.resolve())
        meta["params_yaml"] = text
    fallback = {"scenario": meta.get("reference_gen/scenario"),
                "controller": meta.get("ppc_controller/controller_type")}
    for key in ("scenario", "controller", "preset"):
        given = (labels or {}).get(key) or found.get(key) or fallback.get(key) or ""
        meta[key] = str(given)
    meta.update(software_versions())
    meta["recorded_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return metadata_strings(meta)


def _qos_text(profile) -> str:
    def name(policy) -> str:
        return policy.name.lower()

    return qos_profiles_yaml(depth=profile.depth, reliability=name(profile.reliability),
                             durability=name(profile.durability), history=name(profile.history),
                             liveliness=name(profile.liveliness))


# ------------------------------------------------------------------------------- the node
class _Stream:
    """One recorded topic: its lean subscription, time-stamp rule and counters."""

    __slots__ = ("topic", "type_name", "sub", "kind", "count", "registered")

    def __init__(self, topic: str, type_name: str, kind: str) -> None:
        self.topic, self.type_name, self.kind = topic, type_name, kind
        self.sub = None
        self.count = 0
        self.registered = False


class RecorderNode(Node):
    """The recorder (see the module docstring). Raises ParamError / RecordingError."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.values = p = declare_group(self, RECORDER)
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
        ns = clock_time_ns(data) if kind == "clock" else sample_time_ns(data)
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
        """Take and write every queued message of every topic; returns how many."""
        n = 0
        write = self.writer.write
        for stream in self.streams:
            take = stream.sub.take
            while (data := take()) is not None:
                if not stream.registered:
                    self._register(stream)
                ns = self._stamp(stream, data)
                write(stream.topic, data, ns, ns, stream.count & 0xFFFFFFFF)
                stream.count += 1
                n += 1
        return n

    def request_stop(self, reason: str) -> None:
        """Signal handlers call this: only sets the flag (the loop finishes the file)."""
        if not self.stop_reason or self.finish_deadline is not None:
            self.stop_reason = reason
        self.finish_deadline = self.finish_deadline or 0.0  # "now"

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
            total = sum(counts.values())
            self.writer.add_metadata("counts", metadata_strings(
                {**counts, "total": total, "stopped_by": self.stop_reason or "shutdown"}))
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
