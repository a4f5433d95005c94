"""Reading run recordings (MCAP, ROS 2 profile) without rosbag2, also when the writer was killed.

Main entries: :func:`iter_messages`, :func:`recording_info`, :func:`read_arrays`,
:func:`read_metadata`, :func:`topic_counts`, :func:`export_csv`; every failure is a
:class:`~axis_runtime.mcap_schema.RecordingError` with a one-line reason. How a cut or corrupt
file is read, and why not with mcap's own readers: docs/NODES.md, "MCAP files". No rclpy.
"""
from __future__ import annotations

import io
import os
import stat
import struct
import zlib
from dataclasses import dataclass, field
from typing import Iterable, Iterator, NamedTuple, Optional, Union

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Metadata, Schema, Statistics

from axis_common.codec import FLOAT64_MULTIARRAY, CodecError, parse_array
from .mcap_schema import MCAP_MAGIC, RecordingError

try:  # the two optional codecs of mcap; reading a chunk that needs a missing one is an error
    import zstandard as _zstd
except ImportError:  # pragma: no cover - depends on the installation
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = ["MessageRecord", "MessageStream", "iter_messages", "RecordingInfo",
           "recording_info", "ArrayTable", "Arrays", "read_arrays", "read_metadata",
           "topic_counts", "export_csv", "RecordingError", "MCAP_MAGIC", "FLOAT64_MULTIARRAY",
           "resolve_input"]

PathLike = Union[str, os.PathLike]
_MESSAGE_HDR = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_REC_HDR = struct.Struct("<BQ")
_KINDS = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}
_TOP_LEVEL = (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA, Opcode.FOOTER,
              Opcode.HEADER, Opcode.STATISTICS)


class MessageRecord(NamedTuple):
    """One message of a recording."""

    topic: str
    type_name: str  # schema name, ``std_msgs/msg/Float64MultiArray`` ('' if no schema)
    encoding: str  # message encoding of the channel (``cdr``)
    log_time: int  # ns
    publish_time: int  # ns
    sequence: int
    data: memoryview  # the serialized message (CDR), a view into its decompressed chunk
    channel_id: int


@dataclass
class RecordingInfo:
    """What a recording holds and how complete it is.

    ``topics``: ``{topic: {"type", "count", "message_encoding", "metadata"}}`` in channel order
    (``metadata`` = the channel's: ``offered_qos_profiles``, ``topic_type_hash``);
    ``metadata``: ``{name: {key: value}}`` of the Metadata records (a later record of a name
    wins), ``metadata_names`` their names in file order; ``truncated``: no footer (the writer
    was killed or the file cut), ``problem`` says why ('' otherwise); ``messages``: messages
    in the whole file (recovered ones if truncated or corrupt); ``corrupt_chunks``: chunks
    skipped because they did not parse, decompress or match their CRC, ``lost_messages`` the
    messages their message indexes list (None if a skipped chunk had no index), ``corruption``
    a one-line account ('' if none). :attr:`damaged`: truncated or a chunk skipped.
    """

    path: str
    profile: str
    library: str
    truncated: bool
    problem: str
    chunks: int
    messages: int
    topics: dict
    metadata: dict = field(default_factory=dict)
    metadata_names: list = field(default_factory=list)
    corrupt_chunks: int = 0
    lost_messages: Optional[int] = 0
    corruption: str = ""
    damaged = property(lambda self: self.truncated or self.corrupt_chunks > 0)


@dataclass
class _State:
    """What a scan has met so far."""

    path: str
    header: Optional[Header] = None
    schemas: dict = field(default_factory=dict)  # id -> Schema
    channels: dict = field(default_factory=dict)  # id -> Channel
    metadata: list = field(default_factory=list)  # Metadata records, file order
    counts: dict = field(default_factory=dict)  # channel id -> messages
    statistics: Optional[Statistics] = None
    footer: bool = False
    truncated: bool = False
    problem: str = ""
    chunks: int = 0
    messages: int = 0
    corrupt_chunks: int = 0
    lost_messages: int = 0  # listed by the message indexes of the skipped chunks
    unindexed: int = 0  # skipped chunks whose message index was not met (loss unknown)
    first_corrupt: str = ""
    awaiting_index: int = 0  # 1: the last chunk was skipped, its indexes follow; 2: met

    def skip_chunk(self, pos: int, why: str) -> None:
        self.corrupt_chunks += 1
        self.unindexed += 1
        self.first_corrupt = self.first_corrupt or f"first at byte {pos}: {why}"
        self.awaiting_index = 1

    def info(self) -> RecordingInfo:
        topics = {}
        for cid, ch in sorted(self.channels.items()):
            sc = self.schemas.get(ch.schema_id)
            topics[ch.topic] = {"type": sc.name if sc else "", "count": self.counts.get(cid, 0),
                                "message_encoding": ch.message_encoding,
                                "metadata": dict(ch.metadata)}
        h, n = self.header, self.corrupt_chunks
        lost = None if self.unindexed else self.lost_messages
        return RecordingInfo(self.path, h.profile if h else "", h.library if h else "",
                             self.truncated, self.problem, self.chunks, self.messages, topics,
                             {m.name: dict(m.metadata) for m in self.metadata},
                             [m.name for m in self.metadata], self.corrupt_chunks, lost,
                             f"{n} corrupt chunk{'s' * (n > 1)} skipped ({self.first_corrupt}):"
                             f" {'an unknown number of' if lost is None else lost} messages "
                             f"lost, every other chunk read" if n else "")


# --------------------------------------------------------------------------------------------
# The scanner
# --------------------------------------------------------------------------------------------

def resolve_input(path: PathLike) -> tuple[str, str]:
    """What the tools accept as a recording: a rosbag2 bag directory (its MCAP file, see
    :func:`axis_runtime.bag.resolve`) or an MCAP file. Returns ``(MCAP path, warning or '')``;
    raises :class:`RecordingError` for a directory that is not a bag."""
    from .bag import resolve

    target, warning = resolve(path)
    return os.fspath(target), warning


def _open(p: str):
    """``(file, size)`` positioned after the magic; RecordingError for anything not MCAP.

    A bag directory opens its MCAP file. The path is checked before it is opened: a FIFO
    would block and a device never end."""
    p = resolve_input(p)[0]
    try:
        mode = os.stat(p).st_mode
        if stat.S_ISDIR(mode):
            raise RecordingError(f"recording '{p}' is a directory, not an MCAP file")
        if not stat.S_ISREG(mode):
            raise RecordingError(f"recording '{p}' is not a regular file ("
                                 f"{_KINDS.get(stat.S_IFMT(mode), 'special')}): not an MCAP file")
        f = open(p, "rb")
    except FileNotFoundError:
        raise RecordingError(f"recording '{p}' does not exist") from None
    except OSError as e:
        raise RecordingError(f"cannot open recording '{p}': {e.strerror}") from e
    try:
        size = os.fstat(f.fileno()).st_size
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
    except BaseException:
        f.close()
        raise
    return f, size


def _decompress(chunk: Chunk) -> bytes:
    c = chunk.compression
    if c == "":
        return chunk.data
    if c == "zstd":
        if _zstd is None:
            raise RecordingError("chunk is zstd-compressed but 'zstandard' is not installed")
        return _zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if c == "lz4":
        if _lz4 is None:
            raise RecordingError("chunk is lz4-compressed but 'lz4' is not installed")
        return _lz4.decompress(chunk.data)
    raise RecordingError(f"unsupported chunk compression '{c}'")


def _records(st: _State, read_chunks: bool, want: Optional[frozenset]
             ) -> Iterator[tuple[int, int, int, int, memoryview]]:
    """Walk the file's records into ``st``; yield ``(channel id, sequence, log time, publish
    time, data)`` of every message of a topic in ``want`` (None: all) in file order.

    ``read_chunks=False`` skips the chunks (header, metadata, summary records only).
    """
    f, size = _open(st.path)
    with f:
        pos = 8
        while True:
            hdr = f.read(9)
            if len(hdr) < 9:
                st.truncated = True
                st.problem = (f"file ends at byte {pos} without a footer (writer did not finish)"
                              if not hdr else f"file cut inside a record header at byte {pos}")
                return
            opcode, length = _REC_HDR.unpack(hdr)
            end = pos + 9 + length
            if end > size:
                st.truncated = True
                st.problem = (f"file cut inside a record (opcode 0x{opcode:02x}) at byte {pos}: "
                              f"{length} bytes announced, {size - pos - 9} present")
                return
            if opcode == Opcode.MESSAGE_INDEX and st.awaiting_index and length >= 6:
                # an index of the skipped chunk (one per channel): 16 bytes per message
                st.unindexed -= st.awaiting_index == 1
                st.awaiting_index = 2
                st.lost_messages += struct.unpack("<I", f.read(6)[2:])[0] // 16
                f.seek(length - 6, io.SEEK_CUR)
            elif opcode == Opcode.CHUNK and not read_chunks:
                st.chunks += 1
                f.seek(length, io.SEEK_CUR)
            elif opcode == Opcode.CHUNK:
                st.awaiting_index = 0
                try:
                    record = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
                except Exception as e:  # noqa: BLE001 - a damaged chunk header
                    st.skip_chunk(pos, f"the record does not parse ({type(e).__name__})")
                else:
                    yield from _chunk_messages(st, record, pos, want)
                st.chunks += 1
            elif opcode in _TOP_LEVEL:
                st.awaiting_index = 0
                _parse_record(st, opcode, f.read(length), pos)
            else:
                f.seek(length, io.SEEK_CUR)
            pos = end
            if st.footer:
                if f.read(8) != MCAP_MAGIC:
                    st.truncated = True
                    st.problem = "file cut inside the closing MCAP magic"
                return


def _parse_record(st: _State, opcode: int, body: bytes, pos: int):
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.SCHEMA:
            sc = Schema.read(stream)
            st.schemas.setdefault(sc.id, sc)
        elif opcode == Opcode.CHANNEL:
            ch = Channel.read(stream)
            st.channels.setdefault(ch.id, ch)
        elif opcode == Opcode.METADATA:
            st.metadata.append(Metadata.read(stream))
        elif opcode == Opcode.HEADER:
            st.header = Header.read(stream)
        elif opcode == Opcode.STATISTICS:
            st.statistics = Statistics.read(stream)
        elif opcode == Opcode.FOOTER:
            Footer.read(stream)
            st.footer = True
    except Exception as e:
        raise RecordingError(
            f"recording '{st.path}' is corrupt: record opcode 0x{opcode:02x} at byte {pos} "
            f"cannot be parsed ({type(e).__name__}: {e})") from e
    return None


def _chunk_messages(st: _State, chunk: Chunk, pos: int, want: Optional[frozenset]
                    ) -> Iterator[tuple[int, int, int, int, memoryview]]:
    """The messages of one chunk; a chunk that does not decompress, fails its CRC or holds a
    record overrunning it (a chunk written without CRC) is skipped (``st.skip_chunk``): a bad
    CRC before any of its messages is yielded, an overrun from that record on."""
    try:
        data = _decompress(chunk)
    except RecordingError:
        raise  # a codec that is not installed: every chunk would fail
    except Exception as e:  # noqa: BLE001
        return st.skip_chunk(pos, f"does not decompress ({type(e).__name__})")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        return st.skip_chunk(pos, "CRC mismatch")
    if len(data) != chunk.uncompressed_size:
        return st.skip_chunk(pos, f"{len(data)} bytes, {chunk.uncompressed_size} announced")
    mv = memoryview(data)
    n = len(data)
    o = 0
    unpack_msg, unpack_rec = _MESSAGE_HDR.unpack_from, _REC_HDR.unpack_from
    wanted: dict[int, bool] = {}
    channels, counts = st.channels, st.counts
    while o + 9 <= n:
        opcode, length = unpack_rec(data, o)
        end = o + 9 + length
        if end > n or (opcode == Opcode.MESSAGE and length < 22):  # only without a CRC
            return st.skip_chunk(pos, "a record overruns the chunk (its earlier messages read)")
        if opcode == Opcode.MESSAGE:
            _, _, cid, seq, log_t, pub_t = unpack_msg(data, o)
            st.messages += 1
            counts[cid] = counts.get(cid, 0) + 1
            w = wanted.get(cid)
            if w is None:
                ch = channels.get(cid)
                w = wanted[cid] = ch is not None and (want is None or ch.topic in want)
            if w:
                yield cid, seq, log_t, pub_t, mv[o + 31:end]
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            _parse_record(st, opcode, data[o + 9:end], pos)
            wanted.clear()
        o = end


# --------------------------------------------------------------------------------------------
# Public reading API
# --------------------------------------------------------------------------------------------

class MessageStream:
    """The messages of one recording, in file order (see :func:`iter_messages`).

    Iterate it for :class:`MessageRecord` records. :attr:`info` describes the file as far as
    the iteration has read it: complete (counts, truncation) once ``done`` (the last record
    was read). :meth:`close` (or leaving a ``with`` block) stops early and closes the file.
    """

    def __init__(self, path: PathLike, topics: Optional[Iterable[str]] = None) -> None:
        self.path = os.fspath(path)
        _open(self.path)[0].close()  # a missing / non-MCAP file fails here, not at next()
        want = None if topics is None else frozenset(
            (topics,) if isinstance(topics, str) else topics)
        self._state = _State(self.path)
        self._gen = self._generate(want)
        self.done = False

    def _generate(self, want: Optional[frozenset]) -> Iterator[MessageRecord]:
        st = self._state
        seen: dict[int, tuple[str, str, str]] = {}  # channel id -> (topic, type, encoding)
        for cid, seq, log_t, pub_t, data in _records(st, True, want):
            meta = seen.get(cid)
            if meta is None:
                ch = st.channels[cid]
                sc = st.schemas.get(ch.schema_id)
                meta = (ch.topic, sc.name if sc else "", ch.message_encoding)
                if sc is not None:
                    seen[cid] = meta
            yield MessageRecord(meta[0], meta[1], meta[2], log_t, pub_t, seq, data, cid)
        self.done = True

    def __iter__(self) -> Iterator[MessageRecord]:
        return self._gen  # the generator itself: no Python call per message in a for loop

    def __next__(self) -> MessageRecord:
        return next(self._gen)

    @property
    def info(self) -> RecordingInfo:
        return self._state.info()

    def close(self) -> None:
        """Stop early (closes the file)."""
        self._gen.close()

    def __enter__(self) -> "MessageStream":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def iter_messages(path: PathLike, topics: Optional[Iterable[str]] = None) -> MessageStream:
    """Iterate over the messages of ``topics`` (default: every topic) of a recording.

    Yields :class:`MessageRecord` in file order (the writer's order; a recorder writes in
    arrival order, which is log-time order per topic except ``/diagnostics``: stamped with
    each status's own sample time, several nodes' statuses can arrive out of that order;
    readers that merge by time, as rosbags does, order them by it). Works on a file whose
    writer was killed or that was cut: every complete chunk is read and ``stream.info.truncated`` is then True;
    a corrupt chunk is skipped and counted (``stream.info.corrupt_chunks``). A topic in
    ``topics`` that the file lacks is simply not met (see ``stream.info.topics``). Raises
    :class:`RecordingError` at once for a missing / empty / non-regular / non-MCAP file, and
    during the iteration for a corrupt record outside the chunks.
    """
    return MessageStream(path, topics)


def recording_info(path: PathLike, *, count_messages: bool = True) -> RecordingInfo:
    """Header, topics (type, count, channel metadata), Metadata records, completeness.

    No message is decoded. Per-topic counts come from the summary's Statistics record when
    the file is complete (no chunk is decompressed), else from walking every complete chunk.
    ``count_messages=False`` never opens a chunk: counts are then 0 and, in a file without a
    summary (cut), only the topics declared outside chunks are listed -- enough for metadata.
    """
    st = _State(os.fspath(path))
    for _ in _records(st, False, frozenset()):
        pass
    stats = st.statistics
    if not count_messages:
        return st.info()
    if st.footer and not st.truncated and stats is not None and stats.chunk_count == st.chunks:
        st.messages = stats.message_count
        st.counts = dict(stats.channel_message_counts)
        return st.info()
    full = _State(st.path)
    for _ in _records(full, True, frozenset()):
        pass
    return full.info()


def read_metadata(path: PathLike) -> dict[str, dict[str, str]]:
    """``{name: {key: value}}`` of the recording's Metadata records (later names win)."""
    return recording_info(path, count_messages=False).metadata  # they are outside chunks


def topic_counts(path: PathLike) -> dict[str, int]:
    """Messages per topic present in the file (every registered topic, 0 if none)."""
    return {t: v["count"] for t, v in recording_info(path).topics.items()}


class ArrayTable(NamedTuple):
    """One Float64MultiArray topic as a table: unpack as ``fields, data, log_times``."""

    fields: tuple[str, ...]
    data: np.ndarray  # float64, rows x width (all rows of all messages, in log-time order)
    log_times: np.ndarray  # int64 ns, one per row (the message's log time, repeated per row)


class Arrays(dict):
    """``read_arrays`` result: ``{topic: ArrayTable}`` plus how complete the file was.

    Attributes: ``truncated`` (no footer: the writer was killed or the file cut),
    ``messages`` (messages recovered in the whole file, all topics), ``problem`` (why
    truncated, '' otherwise), ``path``, and as in :class:`RecordingInfo` ``corrupt_chunks``,
    ``lost_messages``, ``corruption`` and ``damaged``.
    """

    truncated: bool = False
    messages: int = 0
    problem: str = ""
    path: str = ""
    corrupt_chunks: int = 0
    lost_messages: Optional[int] = 0
    corruption: str = ""
    damaged = property(lambda self: self.truncated or self.corrupt_chunks > 0)


def _table_shape(dims: tuple, data_offset: int, nvals: int, where: str
                 ) -> tuple[tuple[str, ...], int, int, int]:
    """(fields, rows, width, row_stride) of a message from its layout (contract convention).

    ``dim[0]`` = rows, ``dim[1]`` = fields (comma-separated label) x width, element (i, j) at
    ``data[data_offset + dim[1].stride * i + j]``. One dimension: a single row of ``dim[0]``.
    No dimension: one row of all data, fields ``data0..``.
    """
    if len(dims) >= 2:
        rows, width, stride, label = dims[0][1], dims[1][1], dims[1][2], dims[1][0]
    elif len(dims) == 1:
        rows, width, stride, label = 1, dims[0][1], dims[0][1], dims[0][0]
    else:
        rows, width, stride, label = 1, nvals - data_offset, nvals - data_offset, ""
    stride = stride or width  # a publisher that leaves dim[1].stride 0 means packed rows
    if stride < width:
        raise RecordingError(f"{where}: row stride {stride} < width {width} in the layout")
    names = tuple(label.split(",")) if label else ()
    if len(names) != width:
        names = tuple(f"data{j}" for j in range(width))
    if rows and data_offset + stride * (rows - 1) + width > nvals:
        raise RecordingError(
            f"{where}: layout says {rows} rows x {width} (stride {stride}, offset "
            f"{data_offset}) but the message has {nvals} values")
    return names, rows, width, stride


class _Accumulator:
    """The rows of one topic. A message whose bytes before the data equal the previous one's
    (same size: one stream's batches of one row count, as the nodes encode them) reuses that
    message's parsed layout; any other is parsed by :func:`axis_common.codec.parse_array`."""

    __slots__ = ("parts", "times", "counts", "fields", "width", "_last")

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.times: list[int] = []
        self.counts: list[int] = []
        self.fields: Optional[tuple] = None
        self.width = 0
        self._last: Optional[tuple] = None  # (size, head bytes, layout, shape)

    def add(self, buf: memoryview, log_time: int, where: str) -> None:
        last = self._last
        if last is not None and len(buf) == last[0] and buf[:len(last[1])] == last[1]:
            layout, (fields, rows, width, stride) = last[2], last[3]
        else:
            try:
                layout = parse_array(buf)
            except CodecError as e:
                raise RecordingError(f"{where}: malformed Float64MultiArray CDR ({e})") from None
            fields, rows, width, stride = shape = _table_shape(
                layout.dims, layout.data_offset, layout.n, where)
            if self.fields is None:
                self.fields, self.width = fields, width
            elif rows and fields != self.fields:
                raise RecordingError(f"{where}: fields change within the recording "
                                     f"({','.join(self.fields)} -> {','.join(fields)})")
            self._last = (len(buf), bytes(buf[:layout.data_start]), layout, shape)
        if rows == 0:
            return
        start, off = layout.data_start, layout.data_offset
        if layout.byteorder == "<" and off == 0 and stride == width:
            self.parts.append(buf[start:start + 8 * rows * width].tobytes())
        else:
            vals = np.frombuffer(buf, dtype=layout.byteorder + "f8", count=layout.n,
                                 offset=start)
            idx = off + stride * np.arange(rows)[:, None] + np.arange(width)[None, :]
            self.parts.append(vals[idx].astype("<f8").tobytes())
        self.times.append(log_time)
        self.counts.append(rows)

    def table(self) -> ArrayTable:
        if self.fields is None:
            return ArrayTable((), np.zeros((0, 0)), np.zeros(0, dtype=np.int64))
        counts = np.asarray(self.counts, dtype=np.int64)
        arr = np.frombuffer(b"".join(self.parts), dtype="<f8").astype(np.float64).reshape(
            int(counts.sum()), self.width)
        times = np.repeat(np.asarray(self.times, dtype=np.int64), counts)
        if times.size > 1 and np.any(np.diff(times) < 0):
            order = np.argsort(times, kind="stable")
            arr, times = arr[order], times[order]
        return ArrayTable(self.fields, arr, times)


def read_arrays(path: PathLike, topics: Optional[Iterable[str]] = None) -> Arrays:
    """Read every ``std_msgs/msg/Float64MultiArray`` topic (or ``topics``) as tables.

    Field names come from each topic's layout labels (``dim[1].label`` split at commas); a
    message with ``dim[0].size`` rows contributes that many rows. Works on a file whose writer
    was killed or that was cut: every complete chunk is read and the result says
    ``truncated=True``; a corrupt chunk is skipped (``corrupt_chunks``, ``lost_messages``).
    Raises :class:`RecordingError` for a missing / non-MCAP file, a corrupt record,
    for a requested topic that is not in the file or is not a Float64MultiArray, and for a
    topic whose labels change within the file.
    """
    want = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
    p = os.fspath(path)
    acc: dict[str, _Accumulator] = {}
    stream = iter_messages(p, want)
    for m in stream:
        if m.type_name != FLOAT64_MULTIARRAY or m.encoding != "cdr":
            continue
        a = acc.get(m.topic)
        if a is None:
            a = acc[m.topic] = _Accumulator()
        a.add(m.data, m.log_time, f"'{p}': topic {m.topic}")
    info = stream.info
    for t in sorted(want or ()):
        if t not in info.topics:
            raise RecordingError(f"'{p}': topic '{t}' is not in the recording (topics: "
                                 f"{', '.join(sorted(info.topics)) or 'none'})")
        if info.topics[t]["type"] != FLOAT64_MULTIARRAY:
            raise RecordingError(f"'{p}': topic '{t}' is "
                                 f"{info.topics[t]['type'] or 'of unknown type'}, not "
                                 f"{FLOAT64_MULTIARRAY}")
    out = Arrays()
    out.truncated, out.messages, out.problem, out.path = (info.truncated, info.messages,
                                                          info.problem, p)
    out.corrupt_chunks, out.lost_messages, out.corruption = (
        info.corrupt_chunks, info.lost_messages, info.corruption)
    for t, v in info.topics.items():
        if v["type"] == FLOAT64_MULTIARRAY and (want is None or t in want):
            out[t] = (acc.get(t) or _Accumulator()).table()
    return out


def export_csv(path: PathLike, topic: str, out_csv: PathLike) -> int:
    """Write one Float64MultiArray topic as CSV: header row = the layout labels, then one line
    per row (floats in shortest round-trip form). Returns the number of data rows."""
    arrays = read_arrays(path, [topic])
    fields, data, _ = arrays[topic]
    with open(out_csv, "w", newline="") as f:
        f.write(",".join(fields) + "\n")
        for row in data.tolist():
            f.write(",".join(repr(v) for v in row) + "\n")
    return int(data.shape[0])
