"""Writing run recordings: MCAP files (ROS 2 profile) from already-serialized CDR bytes.

Main entry: :class:`RunWriter` (rosbag2's MCAP layout, so ``ros2 bag``, Foxglove and
``mcap-ros2-support`` read it; nothing decoded on the 2 kHz path). The schema, QoS and metadata
helpers of :mod:`axis_runtime.mcap_schema` are re-exported here. The file layout, chunking and
what writing costs: docs/NODES.md, "MCAP files". No rclpy.
"""
from __future__ import annotations

import os
import threading
import time
from typing import Mapping, Optional, Sequence, Union

import numpy as np

from axis_common.codec import FLOAT64_MULTIARRAY
from .mcap_chunks import ChunkedWriter
from .mcap_rows import Records, RowPart, RowRecords
from .mcap_schema import (MessageDefinitionError, RecordingError, full_type_name,
                          metadata_strings, qos_profiles_yaml, ros2msg_schema, split_type_name,
                          type_hash)

try:  # the two optional codecs of mcap
    import zstandard as _zstd
except ImportError:  # pragma: no cover - depends on the installation
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = [
    "RunWriter", "RecordingError", "MessageDefinitionError", "ros2msg_schema", "type_hash",
    "qos_profiles_yaml", "metadata_strings", "split_type_name", "full_type_name",
    "FLOAT64_MULTIARRAY", "DEFAULT_CHUNK_SIZE", "DEFAULT_COMPRESSION", "DEFAULT_MAX_CHUNK_AGE",
    "LIBRARY", "COMPRESSIONS", "__version__",
]


def _our_version() -> str:
    try:
        from importlib.metadata import version
        return version("axis_runtime")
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
LIBRARY = f"axis_runtime.mcap_writer/{__version__}; mcap-python/{_mcap_version()}"

#: Uncompressed bytes after which a chunk is closed and written (see :class:`RunWriter`).
DEFAULT_CHUNK_SIZE = 256 * 1024
#: Chunk compression of :class:`RunWriter`: zstd gives the smallest file for about the same CPU
#: (docs/NODES.md, "MCAP files").
DEFAULT_COMPRESSION = "zstd" if _zstd is not None else ("lz4" if _lz4 is not None else "none")
#: Wall-clock age after which an open chunk is written even if it is not full [s].
DEFAULT_MAX_CHUNK_AGE = 0.25


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

class _FileSink:
    """Unbuffered file for the MCAP writer: every ``write`` goes to the kernel at once.

    The writer (:class:`~axis_runtime.mcap_chunks.ChunkedWriter`) writes to its stream only when
    a chunk is finished (chunk record, then its message indexes) and for out-of-chunk records
    (header, metadata, summary). With no user-space buffer, a finished chunk is in the page
    cache as soon as it is written, so a SIGKILL of the recorder loses only the chunk still
    being filled (a power loss can lose more unless ``fsync_chunks``).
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
            try:
                while off < n:
                    off += os.write(self._fd, mv[off:])
            except OSError:  # a full disk: end the file at the last whole record
                try:
                    os.ftruncate(self._fd, self.pos)
                except OSError:
                    pass
                raise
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
#: The chunk compressions :class:`RunWriter` accepts.
COMPRESSIONS = ("none", "lz4", "zstd")


class RunWriter:
    """Writes one run to ``FILE.mcap`` (profile ``ros2``), from already-serialized CDR bytes.

    Usage::

        w = RunWriter("run.mcap")
        w.add_topic("/axis/state", "std_msgs/msg/Float64MultiArray", qos_profiles_yaml(10))
        w.add_metadata("run", {"scenario": "step", ...})
        w.write("/axis/state", cdr_bytes, log_time_ns, publish_time_ns)
        w.close()

    Chunking: messages are grouped in chunks of ``chunk_size`` uncompressed bytes (default
    256 KiB); a chunk is also closed when it has been open for ``max_chunk_age`` s of wall time
    (default 0.25 s; checked on each write, so a topic that goes silent leaves its last chunk
    open until the next write or close). The file object is unbuffered (:class:`_FileSink`):
    every finished chunk is handed to the kernel at once, so a SIGKILL loses at most the open
    chunk. Compression: ``"zstd"`` (default, level 3), ``"lz4"`` or ``"none"``. The rows of
    blocks go in through :meth:`write_rows` / :meth:`write_records`. The at-risk window and
    what each compression costs: docs/NODES.md, "MCAP files".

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
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}")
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
        self._writer = ChunkedWriter(self._sink, self.chunk_size, compression,
                                     index_dir=os.path.dirname(os.path.abspath(self.path)))
        self._writer.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._channel_meta: dict[str, tuple[str, str, str]] = {}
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
            full = full_type_name(type_name)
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
            self._channel_meta[topic] = (full, meta["offered_qos_profiles"],
                                         meta["topic_type_hash"])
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
            self._writer.add_metadata(name, data)  # not a chunk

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
        return self._append(self._writer.add_message, 1,
                            (cid, log_time_ns, data, publish_time_ns, sequence))

    def channel_id(self, topic: str) -> int:
        """The MCAP channel id of a registered topic (for records built elsewhere)."""
        cid = self._channels.get(topic)
        if cid is None:
            raise RecordingError(f"topic '{topic}' was not added to {self.path}")
        return cid

    def row_records(self, parts: Sequence[tuple[str, bytes, int]]) -> RowRecords:
        """The record layout for :meth:`write_rows`: per part ``(topic, prefix, width)``, a
        message ``prefix`` + the row's first ``width`` doubles on ``topic`` (added before)."""
        return RowRecords([RowPart(self.channel_id(t), p, w) for t, p, w in parts])

    def write_rows(self, rows: RowRecords, values: np.ndarray, log_times: np.ndarray,
                   sequences: Sequence[int]) -> bool:
        """Append every row of ``values`` as one message per part of ``rows`` (row by row, the
        parts in order), each with ``log_times[i]`` as log and publish time [ns, uint64] and
        sequence ``sequences[part] + i`` (mod 2**32): what one :meth:`write` per message
        writes, for a fraction of the CPU. Returns False if the writer is closed."""
        if len(values) == 0:
            return not (self.closed or self._closing)
        return self.write_records(rows.build(values, log_times, sequences))

    def write_records(self, records: Records) -> bool:
        """Append Message records built elsewhere (:class:`~axis_runtime.mcap_rows.Records`:
        back to back, with their channel ids, of this writer, and log times). Returns False
        if the writer is closed."""
        if not len(records.ends):
            return not (self.closed or self._closing)
        return self._append(self._writer.add_records, len(records.ends), records)

    def _append(self, add, count: int, args) -> bool:
        """Call ``add(*args)`` (adds ``count`` messages) unless closed; a close requested by a
        signal handler during the call is done when it returns (see the class docstring)."""
        with self._lock:
            self._busy = True
            done = False
            try:
                if self.closed or self._closing:
                    self.dropped += count
                    done = True
                    return False
                add(*args)
                self.messages_written += count
                done = True
                self._after_io()
            finally:
                self._busy = False
                if not done:  # interrupted inside the record building
                    self._poisoned = True
                if self._close_requested and not self.closed and not self._closing:
                    self._close_locked()
        return True

    def _after_io(self) -> None:
        w = self._writer
        if w.chunk_count != self.chunks_flushed:  # a chunk was finished during this call
            self.chunks_flushed = w.chunk_count
            self._chunk_t0 = None
        self.messages_flushed = self.messages_written - w.open_messages
        if self._max_age_ns is not None and w.open_messages:
            now = time.monotonic_ns()
            if self._chunk_t0 is None:
                self._chunk_t0 = now
            elif now - self._chunk_t0 >= self._max_age_ns:
                self._flush_chunk()

    def _flush_chunk(self) -> None:
        self._writer.flush()  # finishes the open chunk
        self.chunks_flushed = self._writer.chunk_count
        self.messages_flushed = self.messages_written
        self._chunk_t0 = None

    def flush(self) -> None:
        """Finish the open chunk now (it then survives a kill)."""
        with self._lock:
            self._check_open()
            if self._writer.open_messages:
                self._flush_chunk()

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

    def abort(self) -> None:
        """Close the file without writing anything more (after a write failed: a full disk).
        What was written up to the last whole record stays readable."""
        with self._lock:
            if not self.closed:
                self._poisoned = True
                self._close_locked()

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

    def time_range(self) -> Optional[tuple[int, int]]:
        """``(first, last)`` log time of the messages written so far [ns] (``None``: none)."""
        with self._lock:
            return self._writer.time_range()

    def channel_info(self, topic: str) -> tuple[str, str, str]:
        """``(type name, offered_qos_profiles YAML, type hash)`` of a registered topic."""
        return self._channel_meta[topic]

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
