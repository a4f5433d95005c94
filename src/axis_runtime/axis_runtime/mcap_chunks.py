"""An MCAP writer that takes whole blocks of prebuilt Message records (the recorder's hot path).

Main entry: :class:`ChunkedWriter` (the bytes mcap's ``Writer`` writes with
:class:`~axis_runtime.mcap_writer.RunWriter`'s settings, tested byte for byte; many records per
:meth:`~ChunkedWriter.add_records` call, per-chunk bookkeeping with numpy). Why, and the record
layouts: docs/NODES.md, "MCAP files". No rclpy.
"""
from __future__ import annotations

import struct
import tempfile
import zlib
from typing import Dict, Optional

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)

__all__ = ["ChunkedWriter", "MAGIC", "MESSAGE_HEADER"]

#: the 8 bytes at the start and end of every MCAP file
MAGIC = struct.pack("<8B", 137, 77, 67, 65, 80, 48, 13, 10)
#: opcode, record length, channel id, sequence, log_time, publish_time of a Message record
MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
#: opcode, length, start and end time, uncompressed size and CRC, compression name length
_CHUNK_HEAD = struct.Struct("<BQQQQII")
_FOOTER_HEAD = struct.Struct("<BQQQ")


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _compressor(compression: str):
    """``(name in the Chunk record, function)``: the calls mcap's Writer makes."""
    if compression == "zstd":
        import zstandard
        return "zstd", zstandard.compress
    if compression == "lz4":
        import lz4.frame
        return "lz4", lz4.frame.compress
    if compression == "none":
        return "", lambda data: data
    raise ValueError(f"unknown compression {compression!r}")


class _OpenChunk:
    """The chunk being filled: its record bytes and, per message, channel, log time, offset.

    Single messages go to Python lists; blocks to arrays. The message index wants the
    messages of a channel in write order, which is offset order, so the two are merged by
    sorting on the offset when the chunk is closed.
    """

    __slots__ = ("data", "messages", "ch", "log", "off", "pieces")

    def __init__(self) -> None:
        self.data = bytearray()
        self.messages = 0
        self.ch: list[int] = []
        self.log: list[int] = []
        self.off: list[int] = []
        self.pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def reset(self) -> None:
        self.data = bytearray()
        self.messages = 0
        self.ch, self.log, self.off = [], [], []
        self.pieces = []

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Channel ids, log times and offsets of every message, in write order."""
        parts = list(self.pieces)
        if self.ch:
            parts.append((np.array(self.ch, np.uint16), np.array(self.log, np.uint64),
                          np.array(self.off, np.uint64)))
        ch, log, off = (np.concatenate([p[i] for p in parts]) for i in range(3))
        if len(parts) > 1:
            order = np.argsort(off, kind="stable")
            ch, log, off = ch[order], log[order], off[order]
        return ch, log, off

    def time_range(self) -> Optional[tuple[int, int]]:
        if not self.messages:
            return None
        _, log, _ = self.arrays()
        return int(log.min()), int(log.max())


class ChunkedWriter:
    """MCAP file writer, output equal to mcap's ``Writer`` (docs/NODES.md, "MCAP files").

    ``stream`` needs ``write`` and ``tell``. Not thread-safe (RunWriter holds the lock).
    """

    def __init__(self, stream, chunk_size: int, compression: str = "zstd",
                 index_dir: Optional[str] = None) -> None:
        self._stream = stream
        self._chunk_size = int(chunk_size)
        self._compression, self._compress = _compressor(compression)
        self._chunk = _OpenChunk()
        self._schemas: Dict[int, Schema] = {}
        self._channels: Dict[int, Channel] = {}
        #: the summary's Chunk Index records, serialized as each chunk is written, kept in an
        #: unnamed temporary file in ``index_dir`` (the recording's directory: the same disk;
        #: gone with the process): memory stays flat however long the recording
        #: (docs/NODES.md, "MCAP files")
        self._chunk_indexes = tempfile.TemporaryFile(prefix=".mcap-chunk-index-",
                                                     dir=index_dir)
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: Dict[int, int] = {}  # channel -> messages, in order of first message
        self._message_count = 0
        self._start = self._end = 0
        self._metadata_count = 0
        #: chunks written to the stream
        self.chunk_count = 0

    @property
    def open_messages(self) -> int:
        """Messages in the chunk not yet written (what a SIGKILL would lose)."""
        return self._chunk.messages

    # -- records outside the hot path ---------------------------------------------------
    def start(self, profile: str, library: str) -> None:
        self._stream.write(MAGIC)
        self._stream.write(_record(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Like mcap's Writer: the Schema record goes into the open chunk."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        self._chunk.data += _record(schema)
        self._maybe_close_chunk()
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Dict[str, str]) -> int:
        """Like mcap's Writer: the Channel record goes into the open chunk."""
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels[channel.id] = channel
        self._chunk.data += _record(channel)
        self._maybe_close_chunk()
        return channel.id

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """A Metadata record, outside chunks: written at once (the open chunk stays open)."""
        offset = self._stream.tell()
        record = _record(Metadata(name=name, metadata=data))
        self._metadata_count += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record),
                                                    name=name))
        self._stream.write(record)

    # -- messages ----------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data, publish_time: int,
                    sequence: int = 0) -> None:
        """One Message record (arguments as mcap's ``Writer.add_message``)."""
        chunk = self._chunk
        buf = chunk.data
        chunk.ch.append(channel_id)
        chunk.log.append(log_time)
        chunk.off.append(len(buf))
        buf += MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence,
                                   log_time, publish_time)
        buf += data
        chunk.messages += 1
        if len(buf) > self._chunk_size:
            self._close_chunk()

    def add_records(self, records, starts: np.ndarray, ends: np.ndarray, channels: np.ndarray,
                    log_times: np.ndarray) -> None:
        """Append whole Message records: ``records`` (bytes-like) holds them back to back,
        record i in ``records[starts[i]:ends[i]]`` (``ends[i] == starts[i + 1]``) on channel
        ``channels[i]`` (uint16) with log time ``log_times[i]`` (uint64). A chunk is closed
        after the record that fills it, exactly where one ``add_message`` per record would
        close it. ``channels`` and ``log_times`` are kept (not copied) until the chunk is
        written: the caller must not change them afterwards."""
        n = len(ends)
        chunk = self._chunk
        base, first = len(chunk.data), int(starts[0])
        if base + int(ends[-1]) - first <= self._chunk_size:  # the usual case: all fit
            chunk.data += memoryview(records)[first:int(ends[-1])]
            chunk.pieces.append((channels, log_times, (starts + (base - first)).astype(np.uint64)))
            chunk.messages += n
            return
        view = memoryview(records)
        pos = 0
        while pos < n:
            chunk = self._chunk
            base, first = len(chunk.data), int(starts[pos])
            # record i fills the chunk if base + ends[i] - first > chunk_size
            full = max(pos, int(np.searchsorted(ends, self._chunk_size - base + first,
                                                side="right")))
            stop = min(full + 1, n)
            chunk.data += view[first:int(ends[stop - 1])]
            offsets = starts[pos:stop] + (base - first)
            chunk.pieces.append((channels[pos:stop], log_times[pos:stop],
                                 offsets.astype(np.uint64)))
            chunk.messages += stop - pos
            pos = stop
            if full < n:
                self._close_chunk()

    # -- chunks ------------------------------------------------------------------------
    def _maybe_close_chunk(self) -> None:
        if len(self._chunk.data) > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        """Compress and write the open chunk, then its message indexes (as mcap's Writer:
        two writes), and account for it in the chunk index and the statistics."""
        chunk = self._chunk
        if not chunk.messages:
            return
        ch, log, off = chunk.arrays()
        start, end = int(log.min()), int(log.max())
        data = chunk.data
        compressed = self._compress(data)
        name = self._compression.encode()
        # the Chunk record (mcap.records.Chunk.write's layout, without its BytesIO copies)
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, 40 + len(name) + len(compressed), start, end,
                                len(data), zlib.crc32(data), len(name))
        record = b"".join((head, name, struct.pack("<Q", len(compressed)), compressed))
        offset = self._stream.tell()
        self._stream.write(record)
        indexes, index_offsets = self._message_indexes(ch, log, off, offset + len(record))
        self._stream.write(indexes)
        self._chunk_indexes.write(_record(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=offset,
            chunk_length=len(record), message_index_offsets=index_offsets,
            message_index_length=len(indexes), compression=self._compression,
            compressed_size=len(compressed), uncompressed_size=len(data))))
        self._account(chunk.messages, start, end)
        self.chunk_count += 1
        chunk.reset()

    def _message_indexes(self, ch: np.ndarray, log: np.ndarray, off: np.ndarray,
                         at: int) -> tuple[bytes, Dict[int, int]]:
        """The Message Index records of a chunk (one per channel, channels in the order of
        their first message in the chunk, entries in write order) and where each starts in
        the file. One stable sort by the channel's rank groups the entries."""
        ids, first, inverse, counts = np.unique(ch, return_index=True, return_inverse=True,
                                                return_counts=True)
        by_first = np.argsort(first, kind="stable")
        rank = np.empty_like(by_first)
        rank[by_first] = np.arange(len(ids))
        order = np.argsort(rank[inverse], kind="stable")
        entries = np.empty((len(ch), 2), "<u8")
        entries[:, 0] = log[order]
        entries[:, 1] = off[order]
        body = entries.tobytes()
        parts, offsets, pos, pos_entries = [], {}, at, 0
        for i in by_first.tolist():
            cid, k = int(ids[i]), int(counts[i])
            offsets[cid] = pos
            parts.append(_MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 16 * k, cid, 16 * k))
            parts.append(body[pos_entries:pos_entries + 16 * k])
            pos += 15 + 16 * k
            pos_entries += 16 * k
            self._counts[cid] = self._counts.get(cid, 0) + k
        return b"".join(parts), offsets

    def _account(self, messages: int, start: int, end: int) -> None:
        self._start = start if self._message_count == 0 else min(self._start, start)
        self._end = max(self._end, end)
        self._message_count += messages

    def time_range(self) -> Optional[tuple[int, int]]:
        """``(first, last)`` log time of every message so far (also the open chunk's), or
        ``None`` before the first."""
        ranges = [r for r in (self._chunk.time_range(),) if r is not None]
        if self._message_count:
            ranges.append((self._start, self._end))
        if not ranges:
            return None
        return min(r[0] for r in ranges), max(r[1] for r in ranges)

    def flush(self) -> None:
        """Close the open chunk now (nothing else is buffered)."""
        self._close_chunk()
        flush = getattr(self._stream, "flush", None)
        if flush is not None:
            flush()

    def _chunk_index_pieces(self, size: int = 1 << 20):
        """The serialized Chunk Index records, read back in pieces of ``size`` bytes."""
        self._chunk_indexes.flush()
        self._chunk_indexes.seek(0)
        while piece := self._chunk_indexes.read(size):
            yield piece

    # -- the end -----------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, Data End, the summary section, its offsets, the footer, the magic
        (does not close the stream)."""
        self._close_chunk()
        self._stream.write(_record(DataEnd(0)))
        summary_start = self._stream.tell()
        statistics = Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=self._counts, chunk_count=self.chunk_count,
            message_count=self._message_count, metadata_count=self._metadata_count,
            message_start_time=self._start, message_end_time=self._end,
            schema_count=len(self._schemas))
        groups = ((Opcode.SCHEMA, self._schemas.values()),
                  (Opcode.CHANNEL, self._channels.values()),
                  (Opcode.STATISTICS, (statistics,)),
                  (Opcode.CHUNK_INDEX, None),
                  (Opcode.ATTACHMENT_INDEX, ()),
                  (Opcode.METADATA_INDEX, self._metadata_indexes))
        written, crc, offsets = 0, 0, []
        for opcode, records in groups:  # written piece by piece, the CRC carried along
            pieces = self._chunk_index_pieces() if records is None else map(_record, records)
            group_start = written
            for piece in pieces:
                self._stream.write(piece)
                crc, written = zlib.crc32(piece, crc), written + len(piece)
            offsets.append(SummaryOffset(group_opcode=opcode,
                                         group_start=summary_start + group_start,
                                         group_length=written - group_start))
        offset_start = summary_start + written
        tail = b"".join(_record(record) for record in offsets)
        crc = zlib.crc32(_FOOTER_HEAD.pack(Opcode.FOOTER, 20, summary_start, offset_start),
                         zlib.crc32(tail, crc))
        self._stream.write(tail)
        self._stream.write(_record(Footer(summary_start=summary_start,
                                          summary_offset_start=offset_start,
                                          summary_crc=crc)))
        self._stream.write(MAGIC)
        self._chunk_indexes.close()
