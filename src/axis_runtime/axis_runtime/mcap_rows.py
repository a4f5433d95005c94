"""The MCAP Message records of a block's rows, built with numpy in one buffer.

Main entry: :class:`RowRecords` (per row and channel: the record header, the one-row CDR prefix
and the row's doubles; the same bytes as :class:`axis_common.codec.RowSplitter` gives, tested).
Why: docs/NODES.md, "MCAP files". No rclpy.
"""
from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

import numpy as np

__all__ = ["RowPart", "RowRecords", "Records", "valid_times_ns", "sample_times_ns"]

_U32 = 0xFFFFFFFF
_MESSAGE = 0x05
_HEAD = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log_time 8 + publish_time 8


class RowPart(NamedTuple):
    """One channel a block's rows are written to: message = ``prefix`` + the row's first
    ``width`` doubles."""

    channel: int
    prefix: bytes
    width: int


class Records(NamedTuple):
    """Message records back to back (``data``) and, per record, where it lies, its channel and
    log time: the arguments of ``ChunkedWriter.add_records``."""

    data: memoryview
    starts: np.ndarray
    ends: np.ndarray
    channels: np.ndarray
    log_times: np.ndarray


class _Template(NamedTuple):
    array: np.ndarray  # ``capacity`` rows, constant fields filled
    data: memoryview  # its bytes
    seq: tuple  # field views, per part
    times: tuple
    val: tuple
    starts: np.ndarray
    ends: np.ndarray
    channels: np.ndarray
    counter: np.ndarray  # 0 .. capacity-1 (uint64)


class RowRecords:
    """Builds the records of blocks of rows for ``parts`` (row i: one message per part, in the
    order of ``parts``; sequence = the part's first sequence + i, modulo 2**32).

    One structured array per power-of-two row capacity is kept and refilled, so a block costs
    the same dozen numpy calls whatever its size.
    """

    def __init__(self, parts: Sequence[RowPart]) -> None:
        self.parts = tuple(RowPart(int(c), bytes(p), int(w)) for c, p, w in parts)
        if not self.parts or any(w < 1 or not 0 < c <= 0xFFFF for c, _, w in self.parts):
            raise ValueError("RowRecords needs parts with a channel id and width >= 1")
        fields = []
        for j, (_, prefix, width) in enumerate(self.parts):
            fields += [(f"op{j}", "u1"), (f"len{j}", "<u8"), (f"ch{j}", "<u2"),
                       (f"seq{j}", "<u4"), (f"times{j}", "<u8", (2,)),  # log, publish
                       (f"pre{j}", "u1", (len(prefix),)), (f"val{j}", "<f8", (width,))]
        self.dtype = np.dtype(fields)  # packed: no padding between fields
        self.sizes = [_HEAD + len(p) + 8 * w for _, p, w in self.parts]
        self.width = max(w for _, _, w in self.parts)  # columns a block must have
        self._templates: dict[int, _Template] = {}

    def _template(self, capacity: int) -> _Template:
        arr = np.zeros(capacity, self.dtype)
        parts = range(len(self.parts))
        for j, (channel, prefix, _) in enumerate(self.parts):
            arr[f"op{j}"] = _MESSAGE
            arr[f"len{j}"] = self.sizes[j] - 9
            arr[f"ch{j}"] = channel
            arr[f"pre{j}"] = np.frombuffer(prefix, np.uint8)
        offsets = np.cumsum([0] + self.sizes[:-1])
        starts = (np.arange(capacity)[:, None] * self.dtype.itemsize + offsets[None, :]).ravel()
        ends = starts + np.tile(self.sizes, capacity)
        channels = np.tile([p.channel for p in self.parts], capacity).astype(np.uint16)
        t = _Template(arr, memoryview(arr.view(np.uint8)),
                      *(tuple(arr[f"{name}{j}"] for j in parts)
                        for name in ("seq", "times", "val")),
                      starts.astype(np.int64), ends.astype(np.int64), channels,
                      np.arange(capacity, dtype=np.uint64))
        self._templates[capacity] = t
        return t

    def build(self, values: np.ndarray, log_times: np.ndarray,
              sequences: Sequence[int]) -> Records:
        """The records of ``values`` (rows x at least :attr:`width` doubles), ``log_times``
        (uint64 ns per row; also the publish times), ``sequences`` (the first sequence number
        per part). The buffer is reused by the next call: append it first."""
        n = len(values)
        capacity = max(16, 1 << (n - 1).bit_length())
        t = self._templates.get(capacity) or self._template(capacity)
        for j, part in enumerate(self.parts):
            # uint64 sum, truncated to the u4 field: modulo 2**32
            np.add(t.counter[:n], np.uint64(int(sequences[j]) & _U32), out=t.seq[j][:n],
                   casting="unsafe")
            t.times[j][:n] = log_times[:, None]
            t.val[j][:n] = values[:, :part.width]
        m = n * len(self.parts)
        logs = log_times if len(self.parts) == 1 else np.repeat(log_times, len(self.parts))
        return Records(t.data[:n * self.dtype.itemsize], t.starts[:m], t.ends[:m],
                       t.channels[:m], np.ascontiguousarray(logs, dtype=np.uint64))


def valid_times_ns(t: np.ndarray) -> Optional[np.ndarray]:
    """``round(t * 1e9)`` per element (uint64 ns, round half to even like Python's ``round``)
    if every ``t`` is in [0, 1.8e10) s, else ``None``."""
    if t.size and t.min() >= 0.0 and t.max() < 1.8e10:  # a nan fails both
        return np.rint(t * 1e9).astype(np.uint64)
    return None


def sample_times_ns(t: np.ndarray, fallback_ns) -> np.ndarray:
    """Like :func:`valid_times_ns`, with ``fallback_ns`` (int, or one per element) where ``t``
    is not a valid time (negative, too large, nan): the recorder's per-row time stamp."""
    ns = valid_times_ns(t)
    if ns is not None:
        return ns
    valid = (t >= 0.0) & (t < 1.8e10)
    ns = np.rint(np.where(valid, t, 0.0) * 1e9).astype(np.uint64)
    fallback = np.broadcast_to(np.asarray(fallback_ns, dtype=np.uint64), ns.shape)
    ns[~valid] = fallback[~valid]
    return ns
