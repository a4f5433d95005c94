"""The recorder's write path: what one drain of the subscriptions took, written in one call.

Main entry: :class:`RowQueue` (callbacks only queue; :meth:`RowQueue.flush` builds the records of
all queued blocks of a layout at once and hands them to ``RunWriter.write_records``). The bytes
equal one ``RunWriter.write`` per message (test/test_recorder_rows.py). Why:
docs/NODES.md, "Recording". No rclpy.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Optional

import numpy as np

from axis_common.codec import CodecError, RawArray, encode_array, label_run, parse_array
from axis_common.contract import STATE
from .mcap_chunks import MESSAGE_HEADER
from .mcap_rows import Records, RowRecords, sample_times_ns, valid_times_ns
from .mcap_writer import RunWriter

__all__ = ["Block", "RowQueue", "one_row_prefix"]

_U32 = 0xFFFFFFFF


class Block(NamedTuple):
    """A samples x fields message, located (its doubles start at ``start``)."""

    data: bytes
    dtype: str  # "<f8" or ">f8"
    start: int
    rows: int
    width: int
    prefix: bytes  # the CDR bytes before the doubles of a one-row message of this layout
    fallback_ns: int  # the stamp of a row whose t is not a valid time
    last_ns: Optional[int]  # the stamp of the last row (None: no rows)


def one_row_prefix(row_label: str, field_label: str, width: int) -> bytes:
    """CDR bytes before the doubles of a one-row message (what RowSplitter writes)."""
    dims = ((row_label, 1, width), (field_label, width, width))
    return encode_array(dims, [0.0] * width)[:-8 * width]


class _Group:
    """The queued blocks of one record layout (same parts, byte order), rows contiguous in
    sequence numbers."""

    __slots__ = ("records", "dtype", "width", "views", "rows", "fallbacks", "first", "next")

    def __init__(self, records: RowRecords, dtype: str, width: int, sequences: list) -> None:
        self.records, self.dtype, self.width = records, dtype, width
        self.views: list[memoryview] = []
        self.rows = 0
        self.fallbacks: list[tuple[int, int]] = []  # (rows, fallback ns) per block
        self.first, self.next = list(sequences), list(sequences)

    def build(self) -> Records:
        """The records of all queued rows: the blocks' doubles joined into one array, so the
        numpy calls are per group and drain, not per block."""
        values = np.frombuffer(b"".join(self.views), self.dtype).reshape(self.rows, self.width)
        if self.width > 1:
            times = valid_times_ns(values[:, 1])
            if times is None:  # a row without a valid t: its block's stamp
                rows, ns = zip(*self.fallbacks)
                times = sample_times_ns(values[:, 1], np.repeat(np.array(ns, np.uint64), rows))
        else:
            rows, ns = zip(*self.fallbacks)
            times = np.repeat(np.array(ns, np.uint64), rows)
        return self.records.build(values, times, self.first)


class RowQueue:
    """Queues the recorder's messages and writes them to ``writer`` in one call per drain.

    Items are kept in arrival order as ranges of records of a *source* (a :class:`_Group`, or
    the single messages), so :meth:`flush` can interleave them exactly as they came.
    """

    def __init__(self, writer: RunWriter) -> None:
        self.writer = writer
        self._layouts: dict[int, tuple] = {}
        self._records: dict[tuple, RowRecords] = {}
        self._state: dict[str, bytes] = {}
        self._groups: dict[tuple, _Group] = {}
        self._singles: list[bytes] = []
        self._single_meta: list[tuple[int, int]] = []  # (channel id, log time)
        self._items: list[list] = []  # [source key, first record, end record]
        #: messages queued, not yet written
        self.pending = 0

    # -- parsing -----------------------------------------------------------------------
    def parse(self, data, fallback_ns: int) -> Optional[Block]:
        """``data`` as a :class:`Block`, or ``None`` if it is not a two-dimensional samples
        array (the recorder then writes it as it came). A row whose ``t`` is not a valid time
        is stamped ``fallback_ns``."""
        layout = self._layout(data)
        if layout is None:
            return None
        dtype, start, rows, width, prefix = layout
        last = None
        if rows:
            last = fallback_ns
            if width > 1:
                at = start + 8 * ((rows - 1) * width + 1)  # t of the last row
                (t,) = struct.unpack_from(dtype[0] + "d", data, at)
                if 0.0 <= t < 1.8e10:
                    last = int(round(t * 1e9))
        return Block(data, dtype, start, rows, width, prefix, fallback_ns, last)

    def _layout(self, data) -> Optional[tuple]:
        """``(dtype, data start, rows, width, one-row prefix)`` of a samples array. The bytes
        before the doubles are the same in every block of a stream, so the last layout of each
        message size is kept and reused when those bytes match (no parsing)."""
        cached = self._layouts.get(len(data))
        if cached is not None and data[:cached[1]] == cached[0]:
            return cached[2]
        try:
            layout = parse_array(data)
        except CodecError:
            return None
        if len(layout.dims) != 2 or label_run(layout.dims[0][0]) is None:
            return None
        (l0, rows, _), (l1, width, _) = layout.dims
        if rows * width != layout.n or width < 1 or layout.data_offset:
            return None
        found = (layout.byteorder + "f8", layout.data_start, rows, width,
                 one_row_prefix(l0, l1, width))
        self._layouts[len(data)] = (bytes(data[:layout.data_start]), layout.data_start, found)
        return found

    # -- queueing ----------------------------------------------------------------------
    def add_block(self, block: Block, stream, view=None, run_id: str = "") -> Optional[int]:
        """Queue every row of ``block`` as a message of ``stream`` (anything with ``topic``
        and ``count``, the messages so far: the next sequence number) and, with a ``view``,
        the row's leading fields also as a ``state`` message of run ``run_id`` on ``view``
        (not for a block narrower than a state). Both counts are advanced. Returns the stamp
        of the last row (``None``: no rows)."""
        if not block.rows:
            return None
        parts = [(stream.topic, block.prefix, block.width)]
        sequences = [stream.count]
        if view is not None and block.width >= STATE.width:
            parts.append((view.topic, self._state_prefix(run_id), STATE.width))
            sequences.append(view.count)
        else:
            view = None
        key = (tuple(parts), block.dtype)
        group = self._groups.get(key)
        if group is not None and group.next != sequences:  # a gap: write what came before
            self.flush()
            group = None
        if group is None:
            group = self._groups[key] = _Group(self._row_records(parts), block.dtype,
                                               block.width, sequences)
        size = 8 * block.rows * block.width
        group.views.append(memoryview(block.data)[block.start:block.start + size])
        group.fallbacks.append((block.rows, block.fallback_ns))
        n = len(parts)
        self._push(key, group.rows * n, (group.rows + block.rows) * n)
        group.rows += block.rows
        group.next = [s + block.rows for s in sequences]
        self.pending += block.rows * n
        stream.count += block.rows
        if view is not None:
            view.count += block.rows
        return block.last_ns

    def add_one(self, topic: str, data, ns: int, sequence: int) -> None:
        """Queue one message as it came (``ns`` = log and publish time)."""
        cid = self.writer.channel_id(topic)
        self._push(None, len(self._singles), len(self._singles) + 1)
        self._singles.append(MESSAGE_HEADER.pack(0x05, 22 + len(data), cid, sequence & _U32,
                                                 ns, ns) + bytes(data))
        self._single_meta.append((cid, ns))
        self.pending += 1

    def _push(self, key, lo: int, hi: int) -> None:
        items = self._items
        if items and items[-1][0] == key and items[-1][2] == lo:
            items[-1][2] = hi
        else:
            items.append([key, lo, hi])

    def _row_records(self, parts: list) -> RowRecords:
        key = tuple(parts)
        records = self._records.get(key)
        if records is None:
            records = self._records[key] = self.writer.row_records(parts)
        return records

    def _state_prefix(self, run_id: str) -> bytes:
        """CDR prefix of a one-row ``state`` message of run ``run_id`` (what the plant
        publishes on ``state``)."""
        prefix = self._state.get(run_id)
        if prefix is None:
            prefix = self._state[run_id] = RawArray(STATE, 1, run_id).prefix
        return prefix

    # -- writing -----------------------------------------------------------------------
    def flush(self) -> int:
        """Write everything queued, in arrival order, in one ``write_records`` call; returns
        how many messages. The queue is empty afterwards, also if the write raised."""
        if not self._items:
            return 0
        items, n = self._items, self.pending
        try:
            sources = {key: group.build() for key, group in self._groups.items()}
            if self._singles:
                sources[None] = self._single_records()
            self.writer.write_records(_interleave(sources, items))
        finally:
            self._clear()
        return n

    def _single_records(self) -> Records:
        lengths = np.fromiter(map(len, self._singles), np.int64, len(self._singles))
        ends = np.cumsum(lengths)
        meta = np.array(self._single_meta, np.uint64)
        return Records(memoryview(b"".join(self._singles)), ends - lengths, ends,
                       meta[:, 0].astype(np.uint16), meta[:, 1].copy())

    def _clear(self) -> None:
        self._groups, self._items = {}, []
        self._singles, self._single_meta = [], []
        self.pending = 0


def _interleave(sources: dict, items: list) -> Records:
    """One :class:`Records` of the record ranges ``items`` of ``sources``, in that order.

    The sources' per-record arrays are concatenated once and gathered with one index array
    (``arange`` + the offset of each item, repeated over its records), so the numpy calls per
    drain do not grow with the number of items; per item there is only a byte-range slice.
    """
    base, total = {}, 0
    for key, src in sources.items():
        base[key] = total
        total += len(src.ends)
    parts = list(sources.values())
    size_all = np.concatenate([src.ends - src.starts for src in parts])
    at = np.concatenate(([0], np.cumsum(size_all))).tolist()  # byte offsets, all sources
    data, first, counts = [], [], []
    for key, lo, hi in items:
        b = base[key]
        data.append(sources[key].data[at[b + lo] - at[b]:at[b + hi] - at[b]])
        first.append(b + lo)
        counts.append(hi - lo)
    counts_a = np.array(counts, np.int64)
    shift = np.array(first, np.int64) - (np.cumsum(counts_a) - counts_a)
    index = np.arange(int(counts_a.sum())) + np.repeat(shift, counts_a)
    size = size_all[index]
    ends = np.cumsum(size)
    return Records(memoryview(b"".join(data)), ends - size, ends,
                   np.concatenate([src.channels for src in parts])[index],
                   np.concatenate([src.log_times for src in parts])[index])
