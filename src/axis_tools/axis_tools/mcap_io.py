"""Run recordings as MCAP files (ROS 2 profile), written and read without rosbag2.

A recording is an MCAP file with profile ``ros2`` laid out the way rosbag2's MCAP storage
plugin (Jazzy) lays it out, so ``ros2 bag info/play``, Foxglove and ``mcap-ros2-support`` read it:

* one Schema per message type, ``name`` = ``pkg/msg/Type``, ``encoding`` = ``ros2msg``, data =
  the full .msg text with every nested type appended (:func:`ros2msg_schema`);
* one Channel per topic, ``message_encoding`` = ``cdr``, metadata ``offered_qos_profiles``
  (rosbag2's YAML, :func:`qos_profiles_yaml`) and ``topic_type_hash`` (``RIHS01_...``);
* Message records carrying the CDR bytes exactly as published (``log_time`` = when the recorder
  received it, ``publish_time`` = when it was sent, both ns);
* Metadata records for the run description (scenario, controller, preset, parameters, version).

Writing (:class:`RunWriter`) is cheap on purpose: the recorder stores bytes that rclpy already
serialized; nothing is decoded on the 2 kHz path. Reading (:func:`read_arrays`) decodes
``std_msgs/msg/Float64MultiArray`` itself, taking field names from the messages' layout labels
(``dim[0]`` = ``samples`` x rows, ``dim[1]`` = ``"k,t,..."`` x width), not from the contract
module, and reads files whose writer was killed (every complete chunk comes back).

This module does not import rclpy.
"""
from __future__ import annotations

import io
import json
import os
import re
import struct
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, NamedTuple, Optional, Union

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Metadata, Schema, Statistics
from mcap.writer import CompressionType, IndexType, Writer

try:  # the two optional codecs of mcap; reading a chunk that needs a missing one is an error
    import zstandard as _zstd
except ImportError:  # pragma: no cover - depends on the installation
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = [
    "RecordingError", "MessageDefinitionError", "RunWriter", "ArrayTable", "Arrays",
    "RecordingInfo", "MultiArray", "ros2msg_schema", "type_hash", "qos_profiles_yaml",
    "metadata_strings", "read_arrays", "read_metadata", "topic_counts", "recording_info",
    "export_csv", "decode_float64_multiarray", "FLOAT64_MULTIARRAY", "DEFAULT_CHUNK_SIZE",
    "DEFAULT_COMPRESSION", "LIBRARY",
]

FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"
MCAP_MAGIC = b"\x89MCAP0\r\n"


def _our_version() -> str:
    try:
        from importlib.metadata import version
        return version("axis_tools")
    except Exception:  # not installed as a distribution (source tree on PYTHONPATH)
        return "0.1.0"


__version__ = _our_version()


def _mcap_version() -> str:
    try:
        from importlib.metadata import version
        return version("mcap")
    except Exception:  # pragma: no cover
        return "unknown"


#: ``library`` field of the MCAP header.
LIBRARY = f"axis_tools.mcap_io/{__version__}; mcap-python/{_mcap_version()}"

#: Uncompressed bytes after which a chunk is closed and written (see :class:`RunWriter`).
DEFAULT_CHUNK_SIZE = 256 * 1024
#: Chunk compression of :class:`RunWriter` (measured in scripts/bench_mcap.py, see there).
DEFAULT_COMPRESSION = "zstd" if _zstd is not None else ("lz4" if _lz4 is not None else "none")
#: Wall-clock age after which an open chunk is written even if it is not full [s].
DEFAULT_MAX_CHUNK_AGE = 0.25


class RecordingError(Exception):
    """A recording cannot be read (missing, not MCAP, corrupt) or written."""


class MessageDefinitionError(LookupError):
    """The .msg definition of a message type (or of a type nested in it) is not installed."""


# --------------------------------------------------------------------------------------------
# Schemas: the ros2msg text exactly as rosbag2 (rosbag2_cpp LocalMessageDefinitionSource) writes
# --------------------------------------------------------------------------------------------

# rosbag2 finds field types with this regex over the whole .msg text (comment lines start with
# '#', which the type class excludes) and keeps them in a std::set, i.e. sorted, de-duplicated.
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string"})
_SEPARATOR = "=" * 80 + "\n"
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_RE = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")


def _split_type(type_name: str) -> tuple[str, str, str]:
    m = _TYPE_RE.match(type_name)
    if not m:
        raise MessageDefinitionError(
            f"message type name '{type_name}' is not of the form pkg/msg/Type or pkg/Type")
    return m.group(1), m.group(2) or "msg", m.group(3)


def _share_prefixes() -> list[Path]:
    """Install prefixes searched for ``share/<pkg>/msg/<Type>.msg``, in order.

    AMENT_PREFIX_PATH first (as ament_index does), then this Python's prefix (the pip wheels of
    ROS 2 put ``share/`` there), then the prefixes of installed ``rosidl`` Python packages, then
    ``/opt/ros/$ROS_DISTRO`` (default jazzy).
    """
    out: list[Path] = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(Path(p))
    out += [Path(sys.prefix), Path(sys.base_prefix)]
    for mod in ("std_msgs", "builtin_interfaces", "rclpy"):
        m = sys.modules.get(mod)
        f = getattr(m, "__file__", None) if m else None
        parents = Path(f).resolve().parents if f else ()
        if len(parents) > 4:  # <prefix>/lib/pythonX.Y/site-packages/<mod>/__init__.py
            out.append(parents[4])
    out.append(Path("/opt/ros") / os.environ.get("ROS_DISTRO", "jazzy"))
    seen: set[Path] = set()
    uniq = []
    for p in out:
        if p not in seen:
            seen.add(p)
            uniq.append(p)
    return uniq


def _find_definition_file(type_name: str, ext: str) -> Path:
    pkg, ns, name = _split_type(type_name)
    prefixes = _share_prefixes()
    for prefix in prefixes:
        cand = prefix / "share" / pkg / ns / f"{name}{ext}"
        if cand.is_file():
            return cand
    raise MessageDefinitionError(
        f"no {ext} definition of '{type_name}' found: looked for share/{pkg}/{ns}/{name}{ext} "
        f"under {', '.join(str(p) for p in prefixes)} (install the ROS 2 package '{pkg}' or "
        f"set AMENT_PREFIX_PATH)")


@lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    # bytes as stored: rosbag2 copies the file contents unchanged (comments, trailing newline)
    return _find_definition_file(type_name, ".msg").read_bytes().decode("utf-8")


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # std::set<std::string> order (byte-wise)


@lru_cache(maxsize=None)
def ros2msg_schema(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` as rosbag2 Jazzy stores it in MCAP.

    The root .msg text comes first, unchanged; then, depth-first, each not yet included nested
    type, in sorted order of the names as written in the parent's text (a type without package
    gets the parent's package), as ``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n" + text``.
    Texts are read from the installed ``share/<pkg>/msg/<Type>.msg`` files.

    Raises :class:`MessageDefinitionError` naming the type whose .msg file is missing.
    """
    seen: set[str] = set()

    def append(tname: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(f"nesting too deep resolving '{type_name}'")
        try:
            text = _msg_text(tname)
        except MessageDefinitionError as e:
            if tname == type_name:
                raise
            raise MessageDefinitionError(f"{e} (nested in '{type_name}')") from None
        out = text
        for dep in _msg_dependencies(text, _split_type(tname)[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + _SEPARATOR + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    _split_type(type_name)
    return append(type_name, 50)


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """ROS 2 type hash (``RIHS01_<sha256 hex>``) from the installed ``<Type>.json``, or ''."""
    try:
        path = _find_definition_file(type_name, ".json")
        doc = json.loads(path.read_text())
    except (MessageDefinitionError, OSError, ValueError):
        return ""
    pkg, ns, name = _split_type(type_name)
    full = f"{pkg}/{ns}/{name}"
    for h in doc.get("type_hashes", []):
        if h.get("type_name") == full:
            return str(h.get("hash_string", ""))
    return ""


# rmw's RMW_DURATION_INFINITE, as rosbag2 writes an unset deadline / lifespan / lease duration
_INFINITE = (9223372036, 854775807)


def qos_profiles_yaml(depth: int = 10, reliability: str = "reliable",
                      durability: str = "volatile", history: str = "keep_last",
                      liveliness: str = "automatic", count: int = 1) -> str:
    """``offered_qos_profiles`` channel metadata in rosbag2's format (metadata version >= 9).

    rosbag2 (rosbag2_storage/qos.cpp) emits ``YAML::Dump`` of a sequence with one map per
    offering publisher; policies as rmw strings, durations as ``{sec, nsec}``, infinite =
    ``9223372036 / 854775807``. No trailing newline. ``count`` repeats the profile (one per
    publisher).
    """
    allowed = {"history": ("keep_last", "keep_all", "system_default", "unknown"),
               "reliability": ("reliable", "best_effort", "system_default", "best_available",
                               "unknown"),
               "durability": ("volatile", "transient_local", "system_default",
                              "best_available", "unknown"),
               "liveliness": ("automatic", "manual_by_topic", "system_default",
                              "best_available", "unknown")}
    for key, val in (("history", history), ("reliability", reliability),
                     ("durability", durability), ("liveliness", liveliness)):
        if val not in allowed[key]:
            raise ValueError(f"{key} must be one of {allowed[key]}, not {val!r}")
    sec, nsec = _INFINITE
    dur = f"\n    sec: {sec}\n    nsec: {nsec}"
    one = (f"- history: {history}\n"
           f"  depth: {int(depth)}\n"
           f"  reliability: {reliability}\n"
           f"  durability: {durability}\n"
           f"  deadline:{dur}\n"
           f"  lifespan:{dur}\n"
           f"  liveliness: {liveliness}\n"
           f"  liveliness_lease_duration:{dur}\n"
           f"  avoid_ros_namespace_conventions: false")
    return "\n".join([one] * max(1, int(count)))


def metadata_strings(values: Mapping[str, Any]) -> dict[str, str]:
    """Format a parameter mapping as MCAP metadata strings (round-trip exact).

    floats as ``repr`` (shortest exact), bools ``true``/``false`` (YAML, as ``ros2 param``),
    ints ``str``, str unchanged, sequences / mappings as JSON.
    """
    out = {}
    for k, v in values.items():
        if isinstance(v, str):
            s = v
        elif isinstance(v, (bool, np.bool_)):
            s = "true" if v else "false"
        elif isinstance(v, (int, np.integer)):
            s = str(int(v))
        elif isinstance(v, (float, np.floating)):
            s = repr(float(v))
        elif v is None:
            s = ""
        else:
            s = json.dumps(v, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        out[str(k)] = s
    return out


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

class _FileSink:
    """Unbuffered file for mcap's Writer: every ``write`` goes to the kernel at once.

    mcap's Writer writes to its stream only when a chunk is finished (chunk record, then its
    message indexes) and for out-of-chunk records (header, metadata, summary). With no user-space
    buffer, a finished chunk is in the page cache as soon as it is written, so a SIGKILL of the
    recorder loses only the chunk still being filled (a power loss can lose more unless
    ``fsync_chunks``). Not a RawIOBase on purpose: Writer would wrap that in a BufferedWriter.
    """

    def __init__(self, path: str, fsync_chunks: bool = False):
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0)
        self._fd = os.open(path, flags, 0o644)
        self.pos = 0
        self._fsync = fsync_chunks

    def write(self, data) -> int:
        n = len(data)
        if n:
            mv = memoryview(data)
            off = 0
            while off < n:
                off += os.write(self._fd, mv[off:])
            self.pos += n
            if self._fsync:
                os.fsync(self._fd)
        return n

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:  # nothing is buffered
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)


_U64_MAX = (1 << 64) - 1
_U32_MAX = (1 << 32) - 1
_COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4,
                "zstd": CompressionType.ZSTD}


class RunWriter:
    """Writes one run to ``FILE.mcap`` (profile ``ros2``), from already-serialized CDR bytes.

    Usage::

        w = RunWriter("run.mcap")
        w.add_topic("/axis/state", "std_msgs/msg/Float64MultiArray", qos_profiles_yaml(10))
        w.add_metadata("run", {"scenario": "step", ...})
        w.write("/axis/state", cdr_bytes, log_time_ns, publish_time_ns)
        w.close()

    Chunking and the at-risk window: messages are grouped in chunks of ``chunk_size``
    uncompressed bytes (default 256 KiB); a chunk is also closed when it has been open for
    ``max_chunk_age`` s of wall time (default 0.25 s; checked on each write, so a topic that
    goes silent leaves its last chunk open until the next write or close). The file object is
    unbuffered (:class:`_FileSink`): every finished chunk is handed to the kernel at once, so a
    SIGKILL loses at most the open chunk. With the graph's stream at 2 kHz (CDR per sample:
    state 116 B, reference 108 B, valve command 84 B, diagnostics 452 B, /clock 12 B, i.e.
    5 messages, 772 B + 5 x 31 B of MCAP record overhead = 927 B/sample = 1.85 MB/s) a
    256 KiB chunk holds 1408 messages = 0.141 s of data. At-risk window measured by
    scripts/bench_mcap.py --paced (real-time 2 kHz): chunks written every 0.141 s on
    average, longest gap 0.15-0.21 s (pacing jitter of the shared machine); at lower data
    rates the age limit bounds it at ~0.25 s.

    Compression: ``"zstd"`` (default, level 3), ``"lz4"`` or ``"none"``. Measured on this
    2-core machine (scripts/bench_mcap.py, 20000 samples x 5 topics, medians): the per-message
    cost is the same for all three, ~4.5-5.1 us CPU (mcap's Python record building; the raw
    mcap Writer alone is ~3.5 us), i.e. ~5 % of one core at 10000 msg/s; closing a chunk costs
    0.61 / 0.66 / 0.76 ms (none / lz4 / zstd) every 0.14 s; files are 20.2 / 5.5 / 3.5 MB
    (ratio 0.92 / 3.4 / 5.4). zstd: smallest file for the same CPU.

    Signals: :meth:`close` is idempotent and may be called from a signal handler. If the
    handler interrupted a :meth:`write` of this writer in the same thread, close() only marks
    the file for closing and returns False; the interrupted write finishes the file when it
    completes (the handler must return normally for that; if it raises out of the middle of
    a write, the open chunk can no longer be trusted and close() leaves the file as a killed
    writer would: every complete chunk readable, no summary). From another thread close()
    waits for the write in progress. Writes after close are dropped (``write`` returns False,
    counted in :attr:`dropped`).
    """

    def __init__(self, path: Union[str, os.PathLike], *, compression: str = DEFAULT_COMPRESSION,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 max_chunk_age: Optional[float] = DEFAULT_MAX_CHUNK_AGE,
                 fsync_chunks: bool = False, fsync_on_close: bool = True,
                 library: str = LIBRARY):
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
        if compression == "lz4" and _lz4 is None:
            raise RecordingError("lz4 compression requested but the 'lz4' package is missing")
        if compression == "zstd" and _zstd is None:
            raise RecordingError("zstd compression requested but 'zstandard' is missing")
        self.path = os.fspath(path)
        try:
            self._sink = _FileSink(self.path, fsync_chunks)
        except OSError as e:
            raise RecordingError(f"cannot create recording '{self.path}': {e.strerror}") from e
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self._max_age_ns = None if max_chunk_age is None else int(max_chunk_age * 1e9)
        self._fsync_on_close = fsync_on_close
        self._writer = Writer(self._sink, chunk_size=self.chunk_size,
                              compression=_COMPRESSION[compression], index_types=IndexType.ALL,
                              repeat_channels=True, repeat_schemas=True, use_chunking=True,
                              use_statistics=True, use_summary_offsets=True, enable_crcs=True)
        self._writer.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.RLock()
        self._busy = False
        self._closing = False
        self._close_requested = False
        self._poisoned = False
        self.closed = False
        self.finished = False
        #: messages accepted by write()
        self.messages_written = 0
        #: messages in chunks already handed to the kernel (survive a SIGKILL)
        self.messages_flushed = 0
        #: chunks handed to the kernel
        self.chunks_flushed = 0
        #: writes refused because the writer was closed
        self.dropped = 0
        self._pos_seen = self._sink.pos
        self._chunk_t0: Optional[int] = None

    # -- registration ------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos_profiles: Optional[str] = None,
                  topic_type_hash: Optional[str] = None) -> int:
        """Register ``topic`` (schema once per type, then the channel); returns the channel id.

        ``qos_profiles``: rosbag2 YAML (default: :func:`qos_profiles_yaml` ``(10)``).
        ``topic_type_hash``: default from the installed type description (may be '').
        """
        with self._lock:
            self._check_open()
            if topic in self._channels:
                raise RecordingError(f"topic '{topic}' is already registered in {self.path}")
            pkg, ns, name = _split_type(type_name)
            full = f"{pkg}/{ns}/{name}"
            sid = self._schemas.get(full)
            if sid is None:
                text = ros2msg_schema(full)
                sid = self._writer.register_schema(full, "ros2msg", text.encode("utf-8"))
                self._schemas[full] = sid
            meta = {"offered_qos_profiles":
                    qos_profiles if qos_profiles is not None else qos_profiles_yaml(10),
                    "topic_type_hash":
                    topic_type_hash if topic_type_hash is not None else type_hash(full)}
            cid = self._writer.register_channel(topic, "cdr", sid, meta)
            self._channels[topic] = cid
            self._after_io()
            return cid

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write a Metadata record (string keys and values; see :func:`metadata_strings`).

        Metadata records go outside chunks: they reach the file at once.
        """
        if not isinstance(name, str) or not name:
            raise TypeError("metadata name must be a non-empty str")
        data = dict(values)
        for k, v in data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError(f"metadata '{name}': keys and values must be str "
                                f"(got {k!r}: {type(v).__name__}); use metadata_strings()")
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, data)
            self._pos_seen = self._sink.pos  # not a chunk

    # -- the hot path ------------------------------------------------------------------------
    def write(self, topic: str, data: Union[bytes, bytearray, memoryview], log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> bool:
        """Append one message (CDR bytes as published). Returns False if the writer is closed.

        ``publish_time_ns`` defaults to ``log_time_ns``.
        """
        cid = self._channels.get(topic)
        if cid is None:
            if self.closed:
                self.dropped += 1
                return False
            raise RecordingError(f"topic '{topic}' was not added to {self.path}")
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        # checked here so that a bad argument cannot leave a half-built record in the chunk
        if (type(log_time_ns) is not int or type(publish_time_ns) is not int
                or type(sequence) is not int):
            log_time_ns, publish_time_ns, sequence = (
                int(log_time_ns), int(publish_time_ns), int(sequence))
        if not (0 <= log_time_ns <= _U64_MAX and 0 <= publish_time_ns <= _U64_MAX
                and 0 <= sequence <= _U32_MAX):
            raise ValueError("log/publish time must be uint64 ns and sequence uint32")
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"data must be bytes, not {type(data).__name__}")
        with self._lock:
            self._busy = True
            done = False
            try:
                if self.closed or self._closing:
                    self.dropped += 1
                    done = True
                    return False
                self._writer.add_message(cid, log_time_ns, data, publish_time_ns, sequence)
                self.messages_written += 1
                done = True
                if self._sink.pos != self._pos_seen or self._max_age_ns is not None:
                    self._after_io()
            finally:
                self._busy = False
                if not done:  # interrupted inside mcap's record building
                    self._poisoned = True
                if self._close_requested and not self.closed and not self._closing:
                    self._close_locked()
        return True

    def _after_io(self) -> None:
        pos = self._sink.pos
        if pos != self._pos_seen:  # mcap finished a chunk during this call
            self._pos_seen = pos
            self.chunks_flushed += 1
            self.messages_flushed = self.messages_written
            self._chunk_t0 = None
        elif self._max_age_ns is not None and self.messages_written > self.messages_flushed:
            now = time.monotonic_ns()
            if self._chunk_t0 is None:
                self._chunk_t0 = now
            elif now - self._chunk_t0 >= self._max_age_ns:
                self._writer.flush()  # finishes the open chunk
                self._pos_seen = self._sink.pos
                self.chunks_flushed += 1
                self.messages_flushed = self.messages_written
                self._chunk_t0 = None

    def flush(self) -> None:
        """Finish the open chunk now (it then survives a kill)."""
        with self._lock:
            self._check_open()
            if self.messages_written > self.messages_flushed:
                self._writer.flush()
                self._pos_seen = self._sink.pos
                self.chunks_flushed += 1
                self.messages_flushed = self.messages_written
                self._chunk_t0 = None

    # -- closing -----------------------------------------------------------------------------
    def close(self) -> bool:
        """Finish the file (last chunk, summary, footer) and close it. Idempotent.

        Returns True when the file is closed on return, False when the call interrupted this
        writer's own :meth:`write` (signal handler) and the close was deferred to its end.
        """
        with self._lock:  # re-entrant: a signal handler in the writing thread gets in
            if self.closed:
                return True
            if self._closing:  # a second signal during the close itself
                return False
            if self._busy:
                self._close_requested = True
                return False
            self._close_locked()
            return True

    def _close_locked(self) -> None:
        self._closing = True
        try:
            if not self._poisoned:
                self._writer.finish()
                self.messages_flushed = self.messages_written
                self.finished = True
                if self._fsync_on_close:
                    try:
                        self._sink.fsync()
                    except OSError:
                        pass
        finally:
            self._sink.close()
            self.closed = True
            self._closing = False

    def _check_open(self) -> None:
        if self.closed or self._closing:
            raise RecordingError(f"recording '{self.path}' is closed")

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(self._channels)

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Float64MultiArray CDR
# --------------------------------------------------------------------------------------------

class MultiArray(NamedTuple):
    """A decoded ``std_msgs/msg/Float64MultiArray``."""

    dims: tuple[tuple[str, int, int], ...]  # (label, size, stride) per dimension
    data_offset: int
    data: np.ndarray  # float64, native byte order


_U32 = {"<": struct.Struct("<I").unpack_from, ">": struct.Struct(">I").unpack_from}


def _parse_f64ma(buf: Union[bytes, memoryview]) -> tuple[tuple, int, int, int, str]:
    """Parse the CDR of a Float64MultiArray up to its data.

    Returns ``(dims, data_offset, data_start, n, byteorder)``; data = n float64 at data_start.
    Supports XCDR1 (CDR_LE/BE, what rmw_fastrtps writes) and plain XCDR2 (4-byte max align).
    Raises ValueError for malformed data.
    """
    size = len(buf)
    if size < 4:
        raise ValueError(f"CDR of {size} bytes has no encapsulation header")
    kind = buf[1]
    if kind in (0, 1):
        max_align = 8
    elif kind in (6, 7):
        max_align = 4
    else:
        raise ValueError(f"unsupported CDR encapsulation kind 0x{buf[0]:02x}{kind:02x}")
    bo = "<" if kind & 1 else ">"
    u32 = _U32[bo]
    o = 4
    (ndim,) = u32(buf, o)
    o += 4
    if ndim > 64:
        raise ValueError(f"{ndim} dimensions")
    dims = []
    for _ in range(ndim):
        (ln,) = u32(buf, o)
        o += 4
        if ln == 0 or o + ln > size:
            raise ValueError("bad string length in layout.dim label")
        label = bytes(buf[o:o + ln - 1]).decode("utf-8")
        o += ln
        o += (-(o - 4)) & 3
        dsize, dstride = struct.unpack_from(bo + "II", buf, o)
        o += 8
        dims.append((label, dsize, dstride))
    (data_offset,) = u32(buf, o)
    o += 4
    (n,) = u32(buf, o)
    o += 4
    if n:
        o += (-(o - 4)) & (max_align - 1)
    if o + 8 * n > size:
        raise ValueError(f"data of {n} float64 runs past the end of the {size}-byte message")
    return tuple(dims), data_offset, o, n, bo


def decode_float64_multiarray(cdr: Union[bytes, bytearray, memoryview]) -> MultiArray:
    """Decode the CDR bytes of a ``std_msgs/msg/Float64MultiArray`` (no rclpy needed)."""
    dims, data_offset, start, n, bo = _parse_f64ma(cdr)
    data = np.frombuffer(cdr, dtype=bo + "f8", count=n, offset=start).astype(np.float64)
    return MultiArray(dims, data_offset, data)


def _rows_of(dims: tuple, data_offset: int, nvals: int, channel: str
             ) -> tuple[tuple[str, ...], int, int, int]:
    """(fields, rows, width, row_stride) of a message from its layout (contract convention).

    ``dim[0]`` = rows, ``dim[1]`` = fields (comma-separated label) x width, element (i, j) at
    ``data[data_offset + dim[1].stride * i + j]``. One dimension: a single row of ``dim[0]``.
    No dimension: one row of all data, fields ``data0..``.
    """
    if len(dims) >= 2:
        rows, width, stride = dims[0][1], dims[1][1], dims[1][2]
        label = dims[1][0]
    elif len(dims) == 1:
        rows, width, stride, label = 1, dims[0][1], dims[0][1], dims[0][0]
    else:
        rows, width, stride, label = 1, nvals - data_offset, nvals - data_offset, ""
    stride = stride or width  # a publisher that leaves dim[1].stride 0 means packed rows
    if stride < width:
        raise RecordingError(f"{channel}: row stride {stride} < width {width} in the layout")
    names = tuple(label.split(",")) if label else ()
    if len(names) != width:
        names = tuple(f"data{j}" for j in range(width))
    if rows and data_offset + stride * (rows - 1) + width > nvals:
        raise RecordingError(
            f"{channel}: layout says {rows} rows x {width} (stride {stride}, offset "
            f"{data_offset}) but the message has {nvals} values")
    return names, rows, width, stride


# --------------------------------------------------------------------------------------------
# Reading: a record scanner that tolerates a cut file
# --------------------------------------------------------------------------------------------

_MESSAGE_HDR = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_REC_HDR = struct.Struct("<BQ")


def _decompress(chunk: Chunk) -> bytes:
    c = chunk.compression
    if c == "":
        data = chunk.data
    elif c == "zstd":
        if _zstd is None:
            raise RecordingError("chunk is zstd-compressed but 'zstandard' is not installed")
        data = _zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif c == "lz4":
        if _lz4 is None:
            raise RecordingError("chunk is lz4-compressed but 'lz4' is not installed")
        data = _lz4.decompress(chunk.data)
    else:
        raise RecordingError(f"unsupported chunk compression '{c}'")
    return data


@dataclass
class _Scan:
    path: str
    header: Optional[Header] = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    metadata: list = field(default_factory=list)
    statistics: Optional[Statistics] = None
    footer: bool = False
    truncated: bool = False
    problem: str = ""
    chunks: int = 0
    messages: int = 0
    file_size: int = 0
    valid_bytes: int = 0


MessageSink = Callable[[int, int, int, memoryview], None]  # channel, log, publish, data


def _scan(path: Union[str, os.PathLike], on_message: Optional[MessageSink] = None,
          want_channels: Optional[Callable[[Channel], bool]] = None,
          s: Optional[_Scan] = None, parse_chunks: bool = True) -> _Scan:
    """Walk the records of an MCAP file front to back, stopping cleanly at a cut.

    Every record's length is checked against the file size before its body is read, so a file
    cut anywhere (killed writer, copied while recording) yields every complete record before
    the cut; chunks are checked against their CRC. mcap 1.6.0's own readers do not do this:
    ``make_reader`` / ``read_ros2_messages`` need the footer (on a cut file they fail, e.g.
    RecordLengthLimitExceeded), and ``StreamReader`` takes short reads as data, so a cut
    ends in EndOfFile or, when it falls in a fixed-size field, in ``struct.error``.
    Records are parsed with mcap's record classes; messages inside chunks are parsed here.
    """
    p = os.fspath(path)
    if s is None:
        s = _Scan(path=p)
    try:
        f = open(p, "rb")
    except FileNotFoundError:
        raise RecordingError(f"recording '{p}' does not exist") from None
    except IsADirectoryError:
        raise RecordingError(f"recording '{p}' is a directory, not an MCAP file") from None
    except OSError as e:
        raise RecordingError(f"cannot open recording '{p}': {e.strerror}") from e
    with f:
        size = os.fstat(f.fileno()).st_size
        s.file_size = size
        if size == 0:
            raise RecordingError(f"recording '{p}' is empty (0 bytes): not an MCAP file")
        magic = f.read(8)
        if magic != MCAP_MAGIC:
            if len(magic) < 8 and MCAP_MAGIC.startswith(magic):
                raise RecordingError(
                    f"recording '{p}' is cut inside the MCAP magic ({size} bytes): no data")
            raise RecordingError(
                f"'{p}' is not an MCAP file (starts with {magic[:8]!r}, expected the MCAP "
                f"magic {MCAP_MAGIC!r})")
        pos = 8
        s.valid_bytes = 8
        while True:
            hdr = f.read(9)
            if len(hdr) == 0:
                s.truncated = True
                s.problem = f"file ends at byte {pos} without a footer (writer did not finish)"
                break
            if len(hdr) < 9:
                s.truncated = True
                s.problem = f"file cut inside a record header at byte {pos}"
                break
            opcode, length = _REC_HDR.unpack(hdr)
            end = pos + 9 + length
            if end > size:
                s.truncated = True
                s.problem = (f"file cut inside a record (opcode 0x{opcode:02x}) at byte {pos}: "
                             f"{length} bytes announced, {size - pos - 9} present")
                break
            if opcode == Opcode.CHUNK and not parse_chunks:
                s.chunks += 1
                f.seek(length, io.SEEK_CUR)
            elif opcode in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA,
                          Opcode.FOOTER, Opcode.HEADER, Opcode.STATISTICS):
                body = f.read(length)
                st = ReadDataStream(io.BytesIO(body))
                try:
                    if opcode == Opcode.CHUNK:
                        chunk = Chunk.read(st)
                        _scan_chunk(s, chunk, pos, on_message, want_channels)
                        s.chunks += 1
                    elif opcode == Opcode.SCHEMA:
                        sc = Schema.read(st)
                        s.schemas.setdefault(sc.id, sc)
                    elif opcode == Opcode.CHANNEL:
                        ch = Channel.read(st)
                        s.channels.setdefault(ch.id, ch)
                    elif opcode == Opcode.METADATA:
                        s.metadata.append(Metadata.read(st))
                    elif opcode == Opcode.HEADER:
                        s.header = Header.read(st)
                    elif opcode == Opcode.STATISTICS:
                        s.statistics = Statistics.read(st)
                    elif opcode == Opcode.FOOTER:
                        Footer.read(st)
                        s.footer = True
                except RecordingError:
                    raise
                except Exception as e:
                    raise RecordingError(
                        f"recording '{p}' is corrupt: record opcode 0x{opcode:02x} at byte "
                        f"{pos} cannot be parsed ({type(e).__name__}: {e})") from e
            else:
                f.seek(length, io.SEEK_CUR)
            pos = end
            s.valid_bytes = pos
            if s.footer:
                tail = f.read(8)
                if tail != MCAP_MAGIC:
                    s.truncated = True
                    s.problem = "file cut inside the closing MCAP magic"
                else:
                    s.valid_bytes = pos + 8
                break
    return s


def _scan_chunk(s: _Scan, chunk: Chunk, pos: int, on_message: Optional[MessageSink],
                want: Optional[Callable[[Channel], bool]]) -> None:
    try:
        data = _decompress(chunk)
    except RecordingError:
        raise
    except Exception as e:
        raise RecordingError(f"recording '{s.path}' is corrupt: chunk at byte {pos} does not "
                             f"decompress ({type(e).__name__}: {e})") from e
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise RecordingError(f"recording '{s.path}' is corrupt: CRC mismatch in the chunk at "
                             f"byte {pos}")
    mv = memoryview(data)
    n = len(data)
    o = 0
    unpack_msg = _MESSAGE_HDR.unpack_from
    unpack_rec = _REC_HDR.unpack_from
    wanted: dict[int, bool] = {}
    channels = s.channels
    while o + 9 <= n:
        opcode, length = unpack_rec(data, o)
        end = o + 9 + length
        if end > n:
            raise RecordingError(f"recording '{s.path}' is corrupt: a record overruns the "
                                 f"chunk at byte {pos}")
        if opcode == Opcode.MESSAGE:
            s.messages += 1
            if on_message is not None:
                _, _, cid, _seq, log_t, pub_t = unpack_msg(data, o)
                w = wanted.get(cid)
                if w is None:
                    ch = channels.get(cid)
                    w = wanted[cid] = ch is not None and (want is None or want(ch))
                if w:
                    on_message(cid, log_t, pub_t, mv[o + 31:end])
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            st = ReadDataStream(io.BytesIO(data[o + 9:end]))
            if opcode == Opcode.SCHEMA:
                sc = Schema.read(st)
                s.schemas.setdefault(sc.id, sc)
            else:
                ch = Channel.read(st)
                channels.setdefault(ch.id, ch)
                wanted.pop(ch.id, None)
        o = end


# --------------------------------------------------------------------------------------------
# Public reading API
# --------------------------------------------------------------------------------------------

class ArrayTable(NamedTuple):
    """One Float64MultiArray topic as a table: unpack as ``fields, data, log_times``."""

    fields: tuple[str, ...]
    data: np.ndarray  # float64, rows x width (all rows of all messages, in log-time order)
    log_times: np.ndarray  # int64 ns, one per row (the message's log time, repeated per row)


class Arrays(dict):
    """``read_arrays`` result: ``{topic: ArrayTable}`` plus how complete the file was.

    Attributes: ``truncated`` (no footer: the writer was killed or the file cut),
    ``messages`` (messages recovered in the whole file, all topics), ``problem`` (why
    truncated, '' otherwise), ``path``.
    """

    truncated: bool = False
    messages: int = 0
    problem: str = ""
    path: str = ""


@dataclass
class RecordingInfo:
    path: str
    profile: str
    library: str
    truncated: bool
    problem: str
    chunks: int
    messages: int
    topics: dict  # topic -> {"type", "count", "message_encoding", "metadata"}
    metadata_names: list


def read_arrays(path: Union[str, os.PathLike], topics: Optional[Iterable[str]] = None
                ) -> Arrays:
    """Read every ``std_msgs/msg/Float64MultiArray`` topic (or ``topics``) as tables.

    Field names come from each topic's layout labels (``dim[1].label`` split at commas); a
    message with ``dim[0].size`` rows contributes that many rows. Works on a file whose writer
    was killed or that was cut: every complete chunk is read and the result says
    ``truncated=True``. Raises :class:`RecordingError` for a missing / non-MCAP / corrupt file,
    for a requested topic that is not in the file or is not a Float64MultiArray, and for a
    topic whose labels change within the file.
    """
    want_topics = None if topics is None else (
        {topics} if isinstance(topics, str) else set(topics))
    acc: dict[int, dict] = {}
    p = os.fspath(path)

    def want(ch: Channel) -> bool:
        return want_topics is None or ch.topic in want_topics

    def on_message(cid: int, log_t: int, _pub: int, data: memoryview) -> None:
        a = acc.get(cid)
        if a is None:
            a = acc[cid] = {"parts": [], "times": [], "counts": [], "fields": None,
                            "width": None, "skip": False}
            ch = scan_channels[cid]
            sc = scan_schemas.get(ch.schema_id)
            if sc is None or sc.name != FLOAT64_MULTIARRAY or ch.message_encoding != "cdr":
                a["skip"] = True
        if a["skip"]:
            return
        try:
            dims, data_offset, start, n, bo = _parse_f64ma(data)
        except (ValueError, struct.error, UnicodeDecodeError) as e:
            raise RecordingError(f"'{p}': topic {scan_channels[cid].topic}: malformed "
                                 f"Float64MultiArray CDR ({e})") from None
        fields, rows, width, stride = _rows_of(dims, data_offset, n,
                                               f"'{p}': topic {scan_channels[cid].topic}")
        if a["fields"] is None:
            a["fields"], a["width"] = fields, width
        elif rows and (fields != a["fields"]):
            raise RecordingError(
                f"'{p}': topic {scan_channels[cid].topic}: fields change within the "
                f"recording ({','.join(a['fields'])} -> {','.join(fields)})")
        if rows == 0:
            return
        if bo == "<" and data_offset == 0 and stride == width:
            a["parts"].append(data[start:start + 8 * rows * width].tobytes())
        else:
            vals = np.frombuffer(data, dtype=bo + "f8", count=n, offset=start)
            idx = data_offset + stride * np.arange(rows)[:, None] + np.arange(width)[None, :]
            a["parts"].append(vals[idx].astype("<f8").tobytes())
        a["times"].append(log_t)
        a["counts"].append(rows)

    # the scan fills these as it meets Schema / Channel records (they precede the messages)
    s = _Scan(path=p)
    scan_channels = s.channels
    scan_schemas = s.schemas
    _scan(p, on_message, want, s)
    out = Arrays()
    out.truncated, out.messages, out.problem, out.path = s.truncated, s.messages, s.problem, p
    by_topic = {ch.topic: ch for ch in s.channels.values()}
    if want_topics is not None:
        for t in sorted(want_topics):
            ch = by_topic.get(t)
            if ch is None:
                raise RecordingError(f"'{p}': topic '{t}' is not in the recording (topics: "
                                     f"{', '.join(sorted(by_topic)) or 'none'})")
            sc = s.schemas.get(ch.schema_id)
            if sc is None or sc.name != FLOAT64_MULTIARRAY:
                raise RecordingError(f"'{p}': topic '{t}' is "
                                     f"{sc.name if sc else 'of unknown type'}, not "
                                     f"{FLOAT64_MULTIARRAY}")
    for cid, ch in sorted(s.channels.items()):
        sc = s.schemas.get(ch.schema_id)
        if sc is None or sc.name != FLOAT64_MULTIARRAY or not want(ch):
            continue
        a = acc.get(cid)
        if a is None or a["fields"] is None:
            out[ch.topic] = ArrayTable((), np.zeros((0, 0)), np.zeros(0, dtype=np.int64))
            continue
        width = a["width"]
        counts = np.asarray(a["counts"], dtype=np.int64)
        buf = b"".join(a["parts"])
        arr = np.frombuffer(buf, dtype="<f8").astype(np.float64).reshape(
            int(counts.sum()), width)
        times = np.repeat(np.asarray(a["times"], dtype=np.int64), counts)
        if times.size > 1 and np.any(np.diff(times) < 0):
            order = np.argsort(times, kind="stable")
            arr, times = arr[order], times[order]
        out[ch.topic] = ArrayTable(a["fields"], arr, times)
    return out


def read_metadata(path: Union[str, os.PathLike]) -> dict[str, dict[str, str]]:
    """``{name: {key: value}}`` of the recording's Metadata records (later names win)."""
    s = _scan(path, parse_chunks=False)  # metadata records are outside chunks
    return {m.name: dict(m.metadata) for m in s.metadata}


def _counted_scan(path: Union[str, os.PathLike]) -> tuple[_Scan, dict[int, int]]:
    """Scan with per-channel message counts: from the summary's Statistics record when the
    file is complete (no chunk is decompressed), else by walking every complete chunk."""
    s = _scan(path, parse_chunks=False)
    st = s.statistics
    if s.footer and not s.truncated and st is not None and st.chunk_count == s.chunks:
        s.messages = st.message_count
        return s, dict(st.channel_message_counts)
    counts: dict[int, int] = {}

    def on_message(cid: int, *_):
        counts[cid] = counts.get(cid, 0) + 1

    return _scan(path, on_message), counts


def topic_counts(path: Union[str, os.PathLike]) -> dict[str, int]:
    """Messages per topic present in the file (every registered topic, 0 if none)."""
    s, counts = _counted_scan(path)
    return {ch.topic: counts.get(cid, 0) for cid, ch in sorted(s.channels.items())}


def recording_info(path: Union[str, os.PathLike]) -> RecordingInfo:
    """Header, topics (type, count, channel metadata), completeness of a recording."""
    s, counts = _counted_scan(path)
    topics = {}
    for cid, ch in sorted(s.channels.items()):
        sc = s.schemas.get(ch.schema_id)
        topics[ch.topic] = {"type": sc.name if sc else "", "count": counts.get(cid, 0),
                            "message_encoding": ch.message_encoding,
                            "metadata": dict(ch.metadata)}
    return RecordingInfo(path=s.path, profile=s.header.profile if s.header else "",
                         library=s.header.library if s.header else "", truncated=s.truncated,
                         problem=s.problem, chunks=s.chunks, messages=s.messages,
                         topics=topics, metadata_names=[m.name for m in s.metadata])


def export_csv(path: Union[str, os.PathLike], topic: str, out_csv: Union[str, os.PathLike]
               ) -> int:
    """Write one Float64MultiArray topic as CSV: header row = the layout labels, then one line
    per row (floats in shortest round-trip form). Returns the number of data rows."""
    arrays = read_arrays(path, [topic])
    fields, data, _ = arrays[topic]
    with open(out_csv, "w", newline="") as f:
        f.write(",".join(fields) + "\n")
        for row in data.tolist():
            f.write(",".join(repr(v) for v in row) + "\n")
    return int(data.shape[0])
