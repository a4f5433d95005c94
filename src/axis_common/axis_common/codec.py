"""The one codec of the wire format: labelled ``Float64MultiArray`` and ``rosgraph_msgs/Clock``.

Main entries: :class:`RawArray` (one fixed layout: the nodes' 2 kHz path), :func:`decode_rows`
and :func:`parse_array` (any ``Float64MultiArray``, e.g. a recording's), :class:`SampleTimeReader`
(the recorder's time stamps), :class:`RowSplitter`, :func:`encode_clock`. The CDR layout and what
each view costs: docs/NODES.md, "The wire format". No rclpy; numpy only in
:func:`decode_array`.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Optional, Sequence, Union

from .contract import ArrayContract

__all__ = ["SAMPLES_LABEL", "samples_label", "label_run", "message_run", "FLOAT64_MULTIARRAY", "CLOCK_TYPE", "CodecError", "RawArray",
           "ArrayLayout", "parse_array", "decode_array", "decode_rows", "encode_array",
           "SampleTimeReader", "RowSplitter", "encode_clock", "decode_clock_ns", "clock_sample",
           "make_array_message"]

SAMPLES_LABEL = "samples"
_RUN_MARK = "@"
FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
_CDR_LE = b"\x00\x01\x00\x00"
Buffer = Union[bytes, bytearray, memoryview]


class CodecError(ValueError):
    """Bytes that are not a well-formed message of the expected type; the message says why."""


# ----------------------------------------------------------------------------- labels
def samples_label(run_id: str = "") -> str:
    """``layout.dim[0].label`` of the messages of run ``run_id`` (``"samples@<id>"``)."""
    return f"{SAMPLES_LABEL}{_RUN_MARK}{run_id}" if run_id else SAMPLES_LABEL


def label_run(label: str) -> Optional[str]:
    """The run id in a ``dim[0]`` label (``""`` for plain ``samples``), ``None`` if the label
    is not a samples label at all."""
    if label == SAMPLES_LABEL:
        return ""
    head, mark, run_id = label.partition(_RUN_MARK)
    return run_id if head == SAMPLES_LABEL and mark and run_id else None


def message_run(buf: "Buffer") -> Optional[str]:
    """The run id a message carries (``""``: none, also for a message without dims);
    ``None`` if it is not a well-formed ``Float64MultiArray`` or dim[0] is not ``samples``."""
    try:
        dims = parse_array(buf).dims
    except CodecError:
        return None
    return label_run(dims[0][0]) if dims else ""


# ----------------------------------------------------------------------------- encoding
def _encode_layout(dims: Sequence[tuple[str, int, int]], data_offset: int, n: int
                   ) -> tuple[bytes, list[tuple[int, int]]]:
    """CDR (little endian) of everything before the doubles, and the byte ranges that are
    fixed content (not CDR padding, whose content is unspecified)."""
    body = bytearray(_CDR_LE)
    fixed: list[tuple[int, int]] = [(0, 2)]  # representation id; not the options
    start = 4

    def pad(align: int) -> None:
        nonlocal start
        rel = (len(body) - 4) % align
        if rel:
            fixed.append((start, len(body)))
            body.extend(b"\x00" * (align - rel))
            start = len(body)

    body += struct.pack("<I", len(dims))
    for label, size, stride in dims:
        raw = label.encode("utf-8") + b"\x00"
        pad(4)
        body += struct.pack("<I", len(raw)) + raw
        pad(4)
        body += struct.pack("<II", size, stride)
    pad(4)
    body += struct.pack("<II", data_offset, n)
    if n:
        pad(8)
    fixed.append((start, len(body)))
    return bytes(body), [(a, b) for a, b in fixed if b > a]


def encode_array(dims: Sequence[tuple[str, int, int]], data: Sequence[float],
                 data_offset: int = 0) -> bytes:
    """CDR (little endian) of any ``Float64MultiArray``: ``dims`` = (label, size, stride)."""
    prefix, _ = _encode_layout(dims, data_offset, len(data))
    return prefix + struct.pack(f"<{len(data)}d", *data)


class RawArray:
    """Serialized form of one contract array with a fixed number of rows (the nodes' fast path).

    A message that is not byte for byte this layout (another row count, another run's label, a
    big-endian writer, a malformed message) decodes to ``None``: use :func:`decode_rows` for
    those.
    """

    def __init__(self, contract: ArrayContract, rows: int = 1, run_id: str = "") -> None:
        if int(rows) < 1:
            raise ValueError(f"{contract.name}: rows must be >= 1, got {rows!r}")
        self.contract, self.rows, self.run_id = contract, int(rows), run_id
        n = self.rows * contract.width
        self.prefix, fixed = _encode_layout(
            ((samples_label(run_id), self.rows, n), (contract.label, contract.width,
                                                      contract.width)), 0, n)
        self.data_start = len(self.prefix)
        self.size = self.data_start + 8 * n
        self.size_values = n  # doubles per message: rows * width
        self._fixed = tuple((a, b, self.prefix[a:b]) for a, b in fixed)
        packer = struct.Struct(f"<{n}d")
        self._unpack_from = packer.unpack_from
        self._pack = packer.pack

    def encode(self, values: Sequence[float]) -> bytes:
        """CDR bytes of a message holding ``values`` (``rows * width`` floats, row-major)."""
        return self.prefix + self._pack(*values)

    def encode_doubles(self, data: bytes) -> bytes:
        """CDR bytes of a message whose values are ``data``, ``rows * width`` little-endian
        float64 as they are (e.g. ``ndarray.astype("<f8").tobytes()``): no per-value packing."""
        if len(data) != 8 * self.size_values:
            raise ValueError(f"{self.contract.name}: {len(data)} bytes of values, expected "
                             f"{8 * self.size_values}")
        return self.prefix + data

    def decode(self, buf: Buffer) -> Optional[tuple]:
        """The values of ``buf`` if it is exactly this layout, else ``None``."""
        if len(buf) != self.size:
            return None
        for a, b, ref in self._fixed:
            if buf[a:b] != ref:
                return None
        return self._unpack_from(buf, self.data_start)


# ----------------------------------------------------------------------------- decoding
class ArrayLayout(NamedTuple):
    """Where the parts of a ``Float64MultiArray`` lie in its CDR bytes."""

    dims: tuple[tuple[str, int, int], ...]  # (label, size, stride) per dimension
    data_offset: int
    data_start: int  # byte offset of data[0]
    n: int  # number of doubles
    byteorder: str  # "<" or ">"


_U32 = {"<": struct.Struct("<I").unpack_from, ">": struct.Struct(">I").unpack_from}
_F64 = {"<": struct.Struct("<d").unpack_from, ">": struct.Struct(">d").unpack_from}


def parse_array(buf: Buffer) -> ArrayLayout:
    """Parse the CDR of a ``Float64MultiArray`` up to its data; raise :class:`CodecError`.

    XCDR1 (CDR_LE/BE, what rmw_fastrtps writes) and plain XCDR2 (4-byte maximum alignment).
    """
    size = len(buf)
    if size < 8:
        raise CodecError(f"{size} bytes cannot hold a Float64MultiArray")
    kind = buf[1]
    if buf[0] != 0 or kind not in (0, 1, 6, 7):
        raise CodecError(f"unsupported CDR encapsulation 0x{buf[0]:02x}{kind:02x}")
    max_align = 8 if kind in (0, 1) else 4
    bo = "<" if kind & 1 else ">"
    u32 = _U32[bo]
    try:
        (ndim,) = u32(buf, 4)
        o = 8
        if ndim > 64:
            raise CodecError(f"{ndim} layout dimensions")
        dims = []
        for _ in range(ndim):
            (ln,) = u32(buf, o)
            o += 4
            if ln == 0 or o + ln > size or buf[o + ln - 1] != 0:
                raise CodecError("bad string in layout.dim label")
            label = bytes(buf[o:o + ln - 1]).decode("utf-8")
            o += ln
            o += (-(o - 4)) & 3
            dsize, dstride = struct.unpack_from(bo + "II", buf, o)
            o += 8
            dims.append((label, dsize, dstride))
        (data_offset,) = u32(buf, o)
        (n,) = u32(buf, o + 4)
        o += 8
    except struct.error:
        raise CodecError(f"message of {size} bytes ends inside its layout") from None
    except UnicodeDecodeError:
        raise CodecError("layout.dim label is not UTF-8") from None
    if n:
        o += (-(o - 4)) & (max_align - 1)
    if o + 8 * n > size:
        raise CodecError(f"data of {n} float64 runs past the end of the {size}-byte message")
    return ArrayLayout(tuple(dims), data_offset, o, n, bo)


def decode_array(buf: Buffer):
    """``(layout, data)``: the layout and the doubles as a float64 numpy array (native order)."""
    import numpy as np

    layout = parse_array(buf)
    data = np.frombuffer(buf, dtype=layout.byteorder + "f8", count=layout.n,
                         offset=layout.data_start).astype(np.float64)
    return layout, data


def _values(buf: Buffer, layout: ArrayLayout) -> tuple:
    return struct.unpack_from(f"{layout.byteorder}{layout.n}d", buf, layout.data_start)


def decode_rows(buf: Buffer, contract: ArrayContract) -> tuple[Optional[list], Optional[str]]:
    """``(rows, None)`` for a message of ``contract`` with any row count, else ``(None, why)``.

    Also accepted: a message without any ``layout.dim`` (as typed on a command line) whose
    length is a whole number of rows. ``why`` is one line naming the topic and the problem.
    """
    where = contract.name
    try:
        layout = parse_array(buf)
    except CodecError as exc:
        return None, f"{where}: not a Float64MultiArray ({exc})"
    width, n, dims = contract.width, layout.n, layout.dims
    if layout.data_offset != 0:
        return None, f"{where}: data_offset {layout.data_offset}, expected 0"
    if not dims:
        if n == 0 or n % width:
            return None, (f"{where}: unlabelled message with {n} values is not a whole number "
                          f"of {width}-field rows ({contract.label})")
    else:
        if len(dims) != 2:
            return None, (f"{where}: layout has {len(dims)} dimensions, expected 2 "
                          f"('{SAMPLES_LABEL}', '{contract.label}')")
        (l0, rows, _), (l1, w1, _) = dims
        if l1 != contract.label:
            return None, f"{where}: field labels '{l1}' do not match the contract '{contract.label}'"
        if label_run(l0) is None:
            return None, f"{where}: dim[0] label '{l0}', expected '{SAMPLES_LABEL}[@RUN]'"
        if w1 != width:
            return None, f"{where}: width {w1}, expected {width} ({contract.label})"
        if rows < 1 or n != rows * width:
            return None, f"{where}: {n} values for {rows} rows of {width} ({contract.label})"
    values = _values(buf, layout)
    return [values[i:i + width] for i in range(0, n, width)], None


class RowSplitter:
    """The rows of a contract array as one-row messages of the same layout and run label (what
    the recorder writes, so that every sample is a message of its own in a recording)."""

    def __init__(self) -> None:
        self._prefixes: dict[tuple, tuple[bytes, struct.Struct]] = {}

    def split(self, buf: Buffer) -> list[tuple[tuple, bytes]]:
        """``[(row values, one-row message bytes), ...]``; raises :class:`CodecError` for a
        message that is not a two-dimensional ``samples`` array."""
        layout = parse_array(buf)
        if len(layout.dims) != 2 or label_run(layout.dims[0][0]) is None:
            raise CodecError("not a samples x fields array")
        (l0, rows, _), (l1, width, _) = layout.dims
        if rows * width != layout.n or width < 1 or layout.data_offset:
            raise CodecError(f"{layout.n} values for {rows} rows of {width}")
        key = (l0, l1, width)
        cached = self._prefixes.get(key)
        if cached is None:
            prefix, _ = _encode_layout(((l0, 1, width), (l1, width, width)), 0, width)
            cached = self._prefixes[key] = (prefix, struct.Struct(f"<{width}d"))
        prefix, packer = cached
        values = _values(buf, layout)
        out = []
        for i in range(0, layout.n, width):
            row = values[i:i + width]
            out.append((row, prefix + packer.pack(*row)))
        return out


class SampleTimeReader:
    """``t`` (and ``k``, rows) of row 0 of a contract array, reusing the previous layout.

    In a contract array only ``dim[0].size``/``stride`` and the data length vary between
    messages of one stream, so the position of ``k`` and ``t`` does not: the bytes around them
    are compared and two doubles are read. Any other message is parsed in full.
    """

    __slots__ = ("_cached", "run")

    def __init__(self) -> None:
        self._cached: Optional[tuple] = None
        #: run id of the last message read (its dim[0] label; cached with the layout)
        self.run: Optional[str] = None

    def _locate(self, buf: Buffer) -> Optional[tuple]:
        self.run = None
        try:
            layout = parse_array(buf)
        except CodecError:
            return None
        dims = layout.dims
        if len(dims) != 2 or not dims[1][0].startswith("k,t") or layout.n < layout.data_offset + 2:
            return None
        u32 = _U32[layout.byteorder]
        head_end = 12 + u32(buf, 8)[0]  # encapsulation, ndim, dim[0] label length and label
        o = head_end + ((-(head_end - 4)) & 3) + 8  # padding, dim[0] size and stride
        tail_start = o
        o += 4 + u32(buf, o)[0]  # dim[1] label
        o += ((-(o - 4)) & 3) + 12  # padding, dim[1] size and stride, data_offset
        k_pos = layout.data_start + 8 * layout.data_offset
        self.run = label_run(dims[0][0])
        return (bytes(buf[:head_end]), tail_start, bytes(buf[tail_start:o]), k_pos + 8,
                _F64[layout.byteorder], k_pos, tail_start - 8, u32)

    def _layout(self, buf: Buffer) -> Optional[tuple]:
        c = self._cached
        if c is None or len(buf) < c[3] + 8 or bytes(buf[:len(c[0])]) != c[0] \
                or bytes(buf[c[1]:c[1] + len(c[2])]) != c[2]:
            c = self._cached = self._locate(buf)
        return c

    def __call__(self, buf: Buffer) -> Optional[int]:
        """``t`` in ns, or ``None`` (malformed, no ``k,t`` label, negative or not finite)."""
        c = self._layout(buf)
        if c is None:
            return None
        t = c[4](buf, c[3])[0]
        if not 0.0 <= t < 1.8e10:  # also refuses nan
            return None
        return int(round(t * 1e9))

    def head(self, buf: Buffer) -> Optional[tuple[int, int, int]]:
        """``(k of row 0, t of row 0 in ns, rows)``, or ``None`` like :meth:`__call__`."""
        c = self._layout(buf)
        if c is None:
            return None
        t = c[4](buf, c[3])[0]
        k = c[4](buf, c[5])[0]
        if not (0.0 <= t < 1.8e10 and 0.0 <= k < 9e15):
            return None
        return int(k), int(round(t * 1e9)), c[7](buf, c[6])[0]


# ----------------------------------------------------------------------------- Clock
_CLOCK = {"<": struct.Struct("<iI"), ">": struct.Struct(">iI")}


def encode_clock(ns: int) -> bytes:
    """CDR (little endian) of a ``rosgraph_msgs/Clock`` holding ``ns`` nanoseconds (>= 0)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return _CDR_LE + _CLOCK["<"].pack(sec, nsec)


def decode_clock_ns(buf: Buffer) -> Optional[int]:
    """Time of a ``rosgraph_msgs/Clock`` (CDR) in ns, or ``None`` if malformed or negative."""
    try:
        if buf[0] != 0 or buf[1] not in (0, 1, 6, 7):
            return None
        sec, nsec = _CLOCK["<" if buf[1] & 1 else ">"].unpack_from(buf, 4)
    except (IndexError, struct.error):
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


def clock_sample(ns: int, sample_time: float) -> int:
    """Sample index of a clock time (the inverse of ``t_k = k T`` rounded to the nanosecond)."""
    return int(round(ns * 1e-9 / sample_time))


# ----------------------------------------------------------------------------- messages
def make_array_message(contract: ArrayContract, rows: int = 1, values: Sequence[float] = (),
                       run_id: str = ""):
    """A ``std_msgs/Float64MultiArray`` object with the labelled layout of ``contract`` (for
    code that publishes message objects, e.g. tests and tools; the nodes publish bytes)."""
    from array import array

    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    width, rows = contract.width, int(rows)
    if rows < 1:
        raise ValueError(f"{contract.name}: rows must be >= 1, got {rows!r}")
    if values and len(values) != rows * width:
        raise ValueError(f"{contract.name}: {len(values)} values for {rows} rows of {width}")
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=samples_label(run_id), size=rows, stride=rows * width),
        MultiArrayDimension(label=contract.label, size=width, stride=width),
    ]
    msg.layout.data_offset = 0
    msg.data = array("d", [float(v) for v in values]) if values else \
        array("d", bytes(8 * rows * width))
    return msg

