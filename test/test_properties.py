"""Property-based tests (hypothesis) of parameter validation and of the wire codec.

* ``axis_common.paramspec``: for specs drawn from strategies and for every spec the packages
  declare, :meth:`ParamSpec.validate` of *any* value either returns a value of the declared type
  inside the declared range (``min_exclusive``, ``choices``, finiteness respected) or raises
  :class:`ParamError` naming the parameter; ints are accepted for doubles, bools never for
  numbers; :meth:`ParamGroup.merged` is all-or-nothing.
* ``axis_common.codec``: for any contract-like layout and any finite rows the raw encoder and
  the decoders round-trip bit for bit, and ``rclpy.serialization`` (the independent reference)
  reads the same labels and values from the bytes and writes bytes the decoders read back;
  likewise for arbitrary ``Float64MultiArray`` layouts and for ``rosgraph_msgs/Clock``;
  ``decode_rows`` accepts exactly the messages that fit a contract; the decoders never raise
  on arbitrary bytes.

Huge Python ints (beyond the float range, or beyond the interpreter's int-to-str limit) are
refused with a ParamError naming the parameter (two tests below); the main property keeps ints
within the float range (``|n| <= 2**1023``).

Every test is deterministic (``derandomize=True``, no example database) and sized so that the
file runs in a few seconds.
"""
from __future__ import annotations

import importlib
import math
import re
import struct

import pytest
from hypothesis import assume, example, given, settings, strategies as st

from axis_common import codec
from axis_common.codec import (CodecError, RawArray, SampleTimeReader, decode_array,
                               decode_clock_ns, decode_rows, encode_array, encode_clock,
                               make_array_message, parse_array)
from axis_common.contract import FIXED_ARRAYS, ArrayContract
from axis_common.paramspec import ParamError, ParamGroup, ParamSpec

from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

pytestmark = pytest.mark.unit


def fast(n: int):
    """Deterministic settings with ``n`` examples and no example database (hypothesis still
    keeps its self-gitignored ``.hypothesis/`` cache of constants)."""
    return settings(derandomize=True, deadline=None, max_examples=n, database=None)


# ============================================================================ ParamSpec

_REJECT = object()
_MAX_FLOAT_INT = 2 ** 1023  # ints a float can hold; larger ones: see the huge-int tests below


def expected_validation(spec: ParamSpec, value):
    """What :meth:`ParamSpec.validate` must return for ``value``, or ``_REJECT``.

    Written from the docstring: the declared Python type; an int (not a bool) is accepted for a
    double, an integral float for an integer; doubles must be finite; numbers must lie in
    ``[min, max]`` (``> min`` with ``min_exclusive``); strings must be among ``choices`` and
    match ``pattern`` in full.
    """
    kind = type(spec.default)
    if kind is bool:
        return value if isinstance(value, bool) else _REJECT
    if kind is str:
        if not isinstance(value, str):
            return _REJECT
        if spec.pattern is not None and re.fullmatch(spec.pattern, value) is None:
            return _REJECT
        return value if spec.choices is None or value in spec.choices else _REJECT
    if isinstance(value, bool):
        return _REJECT
    if kind is float:
        if not isinstance(value, (int, float)):
            return _REJECT
        x = float(value)
        if not math.isfinite(x):
            return _REJECT
    else:
        if isinstance(value, int):
            x = value
        elif isinstance(value, float) and value.is_integer():
            x = int(value)
        else:
            return _REJECT
    if spec.min is not None and (x < spec.min or (spec.min_exclusive and x == spec.min)):
        return _REJECT
    if spec.max is not None and x > spec.max:
        return _REJECT
    return x


def check_validate(spec: ParamSpec, value) -> None:
    """The property of :meth:`ParamSpec.validate` for one (spec, value) pair."""
    want = expected_validation(spec, value)
    try:
        got = spec.validate(value)
    except ParamError as exc:
        assert f"'{spec.name}'" in str(exc), (spec, value, str(exc))
        assert want is _REJECT, f"{spec.name}: {value!r} refused ({exc}); expected {want!r}"
        return
    assert want is not _REJECT, f"{spec.name}: {value!r} accepted as {got!r}; expected a refusal"
    kind = type(spec.default)
    assert type(got) is kind or (kind is str and isinstance(got, str)), (spec.name, value, got)
    if kind in (int, float):
        if kind is float:
            assert math.isfinite(got)
            assert struct.pack("<d", got) == struct.pack("<d", float(value))  # unchanged value
        else:
            assert got == value
        if spec.min is not None:
            assert got > spec.min if spec.min_exclusive else got >= spec.min
        if spec.max is not None:
            assert got <= spec.max
    else:
        assert got == value
        if kind is str and spec.choices is not None:
            assert got in spec.choices
    assert got == want


_NAME = st.one_of(st.text("abcdefghijklmnopqrstuvwxyz0123456789_.", min_size=1, max_size=16),
                  st.text(min_size=1, max_size=12))
_FINITE = st.floats(allow_nan=False, allow_infinity=False)
_BIG_INT = st.integers(min_value=-_MAX_FLOAT_INT, max_value=_MAX_FLOAT_INT)


@st.composite
def float_specs(draw):
    lo = draw(st.none() | _FINITE | st.integers(-10 ** 6, 10 ** 6).map(float))
    hi = draw(st.none() | _FINITE | st.integers(-10 ** 6, 10 ** 6).map(float))
    if lo is not None and hi is not None and lo > hi:
        lo, hi = hi, lo
    excl = (lo is not None and draw(st.booleans()) and (hi is None or hi > lo)
            and math.isfinite(math.nextafter(lo, math.inf)))
    default = draw(st.floats(min_value=lo, max_value=hi, exclude_min=excl, allow_nan=False,
                             allow_infinity=False))
    return ParamSpec(draw(_NAME), default, draw(st.sampled_from(["m", "1", "", "Pa"])), "d",
                     min=lo, max=hi, min_exclusive=excl)


@st.composite
def int_specs(draw):
    bound = st.none() | st.integers(-2 ** 64, 2 ** 64) | st.floats(-1e6, 1e6)
    lo, hi = draw(bound), draw(bound)
    if lo is not None and hi is not None and lo > hi:
        lo, hi = hi, lo
    ilo = None if lo is None else math.ceil(lo)
    ihi = None if hi is None else math.floor(hi)
    excl = False
    if lo is not None and draw(st.booleans()):
        first = math.floor(lo) + 1  # smallest int > lo
        if ihi is None or first <= ihi:
            excl, ilo = True, first
    if ilo is not None and ihi is not None and ilo > ihi:  # no integer in a float range
        lo, hi, ilo, ihi, excl = None, None, None, None, False
    default = draw(st.integers(min_value=ilo, max_value=ihi))
    return ParamSpec(draw(_NAME), default, "1", "d", min=lo, max=hi, min_exclusive=excl)


@st.composite
def str_specs(draw):
    choices = draw(st.none() | st.lists(st.text(max_size=6), min_size=1, max_size=4,
                                        unique=True).map(tuple))
    default = draw(st.sampled_from(choices) if choices else st.text(max_size=8))
    return ParamSpec(draw(_NAME), default, "", "d", choices=choices)


def bool_specs():
    return st.builds(lambda n, d: ParamSpec(n, d, "", "d"), _NAME, st.booleans())


any_spec = st.one_of(float_specs(), int_specs(), str_specs(), bool_specs())


class _Odd:
    """A value of a type no parameter has."""

    def __repr__(self) -> str:
        return "<odd>"


def values_for(spec: ParamSpec):
    """Any value of any type, a third of them the interesting ones for ``spec`` (its bounds and
    their float and int neighbours, its choices, near-miss strings) and a third inside its
    range, so that both outcomes are frequent."""
    near: list = []
    inside = None
    kind = type(spec.default)
    for b in (spec.min, spec.max):
        if b is not None:
            b = float(b)
            near += [b, math.nextafter(b, math.inf), math.nextafter(b, -math.inf), -b, b + 1,
                     b - 1]
            if math.isfinite(b) and abs(b) < _MAX_FLOAT_INT:
                near += [int(b), int(b) + 1, int(b) - 1, math.floor(b), math.ceil(b)]
    if kind in (int, float):
        near += [spec.default, float(spec.default), -spec.default, math.nan, math.inf, -math.inf]
    if kind is float:
        inside = st.floats(min_value=spec.min, max_value=spec.max, allow_nan=False,
                           allow_infinity=False)
        inside = inside | inside.filter(lambda x: x.is_integer() and abs(x) < 1e300).map(int)
    elif kind is int:
        lo = None if spec.min is None else math.ceil(spec.min)
        hi = None if spec.max is None else math.floor(spec.max)
        inside = st.integers(lo, hi) | st.integers(lo, hi).map(float)
    elif kind is str:
        near += ["", " "]
        if spec.choices:
            near += list(spec.choices) + [c + " " for c in spec.choices]
            inside = st.sampled_from(spec.choices)
        elif spec.pattern:
            inside = st.from_regex(spec.pattern, fullmatch=True)
        else:
            inside = st.text(max_size=8)
    else:
        near += [0, 1, 0.0, "true", "false"]
        inside = st.booleans()
    parts = (st.sampled_from(near), inside, _ANY_VALUE)
    return st.integers(0, 2).flatmap(lambda i: parts[i])


_ANY_VALUE = st.one_of(
    st.none(), st.booleans(), _BIG_INT, st.integers(-1000, 1000), st.floats(),
    st.text(max_size=8), _FINITE.map(repr), st.integers().map(str), st.binary(max_size=4),
    st.lists(st.integers(), max_size=2), st.complex_numbers(max_magnitude=1e3),
    st.decimals(allow_nan=False, allow_infinity=False), st.fractions(), st.just(_Odd()),
    st.sampled_from([math.nan, math.inf, -math.inf, -0.0]))


@fast(600)
@given(data=st.data(), spec=any_spec)
def test_validate_property_on_generated_specs(spec, data):
    """Any generated spec (double, integer, string, bool; optional and float or int bounds,
    exclusive minimum, choices) and any value: a declared-type value in range, or ParamError
    naming the parameter."""
    check_validate(spec, data.draw(values_for(spec)))


#: every module that declares a node's parameters (an import error fails the test)
PARAMETER_MODULES = ("hydraulic_plant.parameters", "reference_gen.parameters",
                     "ppc_controller.parameters", "axis_runtime.recorder_parameters",
                     "axis_runtime.live_bridge_parameters")


def _real_groups() -> dict[str, ParamGroup]:
    """Every ParamGroup the packages declare."""
    groups: dict[str, ParamGroup] = {}
    for module in PARAMETER_MODULES:
        mod = importlib.import_module(module)
        for attr, value in vars(mod).items():
            if isinstance(value, ParamGroup):
                groups[f"{module}.{attr}"] = value
    return groups


REAL_GROUPS = _real_groups()
REAL_SPECS = {spec.name + "@" + g.node_name: spec for g in REAL_GROUPS.values()
              for spec in g.specs}


def test_real_groups_found():
    assert "hydraulic_plant.parameters.PLANT_NODE" in REAL_GROUPS
    assert "reference_gen.parameters.REFERENCE_NODE" in REAL_GROUPS
    nodes = {g.node_name for g in REAL_GROUPS.values()}
    assert {"recorder", "live_bridge"} <= nodes, nodes  # the runtime nodes' too
    assert len(REAL_SPECS) > 50


@pytest.mark.parametrize("key", sorted(REAL_SPECS))
def test_real_spec_boundaries(key):
    """Every declared spec, deterministically: default and paper value validate to
    themselves; bounds, their float neighbours and integer neighbours, bools, non-finite values
    and strings follow the property."""
    spec = REAL_SPECS[key]
    assert spec.validate(spec.default) == spec.default
    assert spec.validate(spec.value_for("paper")) == spec.value_for("paper")
    for value in values_for_exhaustive(spec):
        check_validate(spec, value)


def values_for_exhaustive(spec: ParamSpec) -> list:
    out = [True, False, None, math.nan, math.inf, -math.inf, "", "1", "7e-12", [], _Odd()]
    for b in (spec.min, spec.max):
        if b is not None:
            b = float(b)
            out += [b, math.nextafter(b, math.inf), math.nextafter(b, -math.inf)]
            if abs(b) < _MAX_FLOAT_INT:
                out += [int(b), int(b) + 1, int(b) - 1]
    if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
        out += [spec.default, float(spec.default), int(spec.default), str(spec.default)]
    if spec.choices:
        out += list(spec.choices) + [c.upper() + "x" for c in spec.choices]
    return out


@fast(500)
@given(data=st.data(), key=st.sampled_from(sorted(REAL_SPECS)))
def test_validate_property_on_real_specs(key, data):
    """Every spec the packages declare, any value."""
    spec = REAL_SPECS[key]
    check_validate(spec, data.draw(values_for(spec)))


@fast(100)
@given(spec=st.one_of(float_specs(), int_specs()), flag=st.booleans())
def test_bools_are_never_numbers(spec, flag):
    with pytest.raises(ParamError, match=f"'{re.escape(spec.name)}'"):
        spec.validate(flag)


@fast(150)
@given(data=st.data(), spec=float_specs())
def test_ints_are_accepted_for_doubles(spec, data):
    """Any int inside a double's range is accepted and returned as the equal float."""
    lo = -_MAX_FLOAT_INT if spec.min is None else math.ceil(spec.min)
    hi = _MAX_FLOAT_INT if spec.max is None else math.floor(spec.max)
    if spec.min_exclusive and lo == spec.min:
        lo += 1
    if lo > hi:
        return
    n = data.draw(st.integers(min_value=lo, max_value=hi))
    x = float(n)  # an int just above an exclusive minimum >= 2**53 can round onto it
    assume(spec.min is None or (x > spec.min if spec.min_exclusive else x >= spec.min))
    got = spec.validate(n)
    assert type(got) is float and got == x


@pytest.mark.parametrize("value", [10 ** 400, -(10 ** 400), 2 ** 1024])
def test_huge_int_for_a_double_is_refused_with_param_error(value):
    spec = ParamSpec("load_mass", 30.0, "kg", "d", min=0.0, min_exclusive=True, max=1e5)
    with pytest.raises(ParamError, match="'load_mass'"):
        spec.validate(value)


def test_huge_int_for_an_integer_is_refused_with_param_error():
    spec = ParamSpec("integrator_substeps", 2, "1", "d", min=1, max=1000)
    try:
        spec.validate(10 ** 5000)
    except ParamError as exc:
        assert "'integrator_substeps'" in str(exc)
    else:  # pragma: no cover
        pytest.fail("accepted")


# ---------------------------------------------------------------------------- ParamGroup

def _group_values(group: ParamGroup):
    names = group.names()
    return st.one_of(
        st.sampled_from(names).flatmap(lambda n: st.tuples(st.just(n), values_for(group[n]))),
        st.sampled_from(names).map(lambda n: (n, group[n].default)),
        st.tuples(st.text(min_size=1, max_size=8).filter(lambda n: n not in group), _FINITE))


@fast(200)
@given(data=st.data(), key=st.sampled_from(sorted(REAL_GROUPS)))
def test_merged_is_all_or_nothing(key, data):
    """``merged(base, changes)``: either every change is valid and the whole new set satisfies
    the rules (then the result is ``base`` updated with the coerced changes), or ParamError;
    ``base`` and ``changes`` are never modified."""
    group = REAL_GROUPS[key]
    base = group.preset(data.draw(st.sampled_from(["default", "paper"])))
    changes = dict(data.draw(st.lists(_group_values(group), max_size=4)))
    base_before, changes_before = dict(base), dict(changes)

    coerced, reason = {}, None
    for name, value in changes.items():
        if name not in group:
            reason = "unknown"
            break
        want = expected_validation(group[name], value)
        if want is _REJECT:
            reason = "invalid"
            break
        coerced[name] = want
    if reason is None:
        try:
            expected = group.validate({**base, **coerced})  # the rules over the whole set
        except ParamError:
            reason = "rule"
    try:
        got = group.merged(base, changes)
    except ParamError:
        assert reason is not None, (changes, "refused although valid")
    else:
        assert reason is None, (changes, reason)
        assert got == expected and got == {**base, **coerced}
        assert all(type(got[n]) is type(group[n].default) for n in group.names())
    assert base == base_before and list(base) == list(base_before)
    assert changes == changes_before


# ============================================================================ codec

def bits(values) -> bytes:
    values = list(values)
    return struct.pack(f"<{len(values)}d", *values)


_FIELD = st.text(st.characters(exclude_characters=",\x00", exclude_categories=("Cs",)),
                 min_size=1, max_size=6)
_LABEL = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)),
                 max_size=12)
_U32 = st.integers(0, 2 ** 32 - 1)


@st.composite
def contracts(draw):
    extra = draw(st.lists(_FIELD.filter(lambda f: f not in ("k", "t")), max_size=8, unique=True))
    fields = ("k", "t", *extra)
    return ArrayContract(draw(st.text(min_size=1, max_size=8)), fields, ("",) * len(fields), "")


@st.composite
def contract_rows(draw):
    contract = draw(contracts() | st.sampled_from(FIXED_ARRAYS))
    rows = draw(st.integers(1, 6))
    values = draw(st.lists(_FINITE, min_size=rows * contract.width,
                           max_size=rows * contract.width))
    return contract, rows, values


@fast(150)
@given(case=contract_rows())
@example(case=(FIXED_ARRAYS[0], 1, [0.0, -0.0, 5e-324, -1.7976931348623157e308, 1.0, 2.0, 1.0]))
def test_raw_array_round_trip(case):
    """``RawArray.encode`` -> ``decode`` / ``decode_rows`` bit for bit; rclpy reads the same
    layout and values from the bytes."""
    contract, rows, values = case
    raw = RawArray(contract, rows)
    buf = raw.encode(values)
    assert len(buf) == raw.size
    assert bits(raw.decode(buf)) == bits(values)
    assert bits(raw.decode(bytearray(buf))) == bits(values)
    assert bits(raw.decode(memoryview(buf))) == bits(values)

    got_rows, why = decode_rows(buf, contract)
    assert why is None
    assert len(got_rows) == rows
    assert [bits(r) for r in got_rows] == [bits(values[i * contract.width:(i + 1) *
                                                        contract.width]) for i in range(rows)]

    msg = deserialize_message(buf, Float64MultiArray)  # the independent reference
    d0, d1 = msg.layout.dim
    assert (d0.label, d0.size, d0.stride) == (codec.SAMPLES_LABEL, rows, rows * contract.width)
    assert (d1.label, d1.size, d1.stride) == (contract.label, contract.width, contract.width)
    assert d1.label.split(",") == list(contract.fields)
    assert msg.layout.data_offset == 0
    assert bits(msg.data) == bits(values)

    # the other way: rclpy's bytes (its padding bytes are not zeroed) decode to the same values
    theirs = serialize_message(make_array_message(contract, rows, values))
    assert len(theirs) == len(buf)
    assert bits(raw.decode(theirs)) == bits(values)
    assert bits(decode_rows(theirs, contract)[0][0]) == bits(values[:contract.width])
    # another row count is not this layout
    assert RawArray(contract, rows + 1).decode(buf) is None


@fast(100)
@given(case=contract_rows(), ts=st.floats(0.0, 1.7e10))
def test_sample_time_reader(case, ts):
    """``SampleTimeReader`` finds ``t`` of row 0 (ns), also on the next message of the stream."""
    contract, rows, values = case
    values = list(values)
    values[1] = ts
    reader = SampleTimeReader()
    buf = RawArray(contract, rows).encode(values)
    assert reader(buf) == int(round(ts * 1e9))
    assert reader(serialize_message(make_array_message(contract, rows, values))) == \
        int(round(ts * 1e9))


@st.composite
def layouts(draw):
    dims = draw(st.lists(st.tuples(_LABEL, _U32, _U32), max_size=4))
    data = draw(st.lists(_FINITE, max_size=24))
    return dims, data, draw(_U32)


@fast(150)
@given(case=layouts())
@example(case=([], [], 0))
@example(case=([("é", 1, 2)], [], 7))
@example(case=([("\U0001f600" * 3, 2 ** 32 - 1, 0)], [1.5], 2 ** 32 - 1))
def test_encode_array_round_trip(case):
    """``encode_array`` with any dims (any unicode label without NUL, any u32 size/stride), any
    data_offset and any finite data: ``parse_array`` / ``decode_array`` give them back, rclpy
    reads the same, and rclpy's own serialization parses to the same."""
    dims, data, offset = case
    buf = encode_array(dims, data, offset)
    for candidate in (buf, bytearray(buf), memoryview(buf)):
        layout = parse_array(candidate)
        assert layout.dims == tuple(dims)
        assert (layout.data_offset, layout.n, layout.byteorder) == (offset, len(data), "<")
    layout, arr = decode_array(buf)
    assert arr.dtype.str == "<f8" and bits(arr.tolist()) == bits(data)

    msg = deserialize_message(buf, Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == list(dims)
    assert msg.layout.data_offset == offset
    assert bits(msg.data) == bits(data)

    ref = Float64MultiArray()
    ref.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=t) for lb, s, t in dims]
    ref.layout.data_offset = offset
    ref.data = [float(x) for x in data]
    theirs = serialize_message(ref)
    layout2, arr2 = decode_array(theirs)
    assert layout2.dims == tuple(dims) and layout2.data_offset == offset
    assert bits(arr2.tolist()) == bits(data)


_MAX_NS = (2 ** 31 - 1) * 10 ** 9 + 999_999_999


@fast(300)
@given(ns=st.integers(0, _MAX_NS))
@example(ns=0)
@example(ns=_MAX_NS)
@example(ns=999_999_999)
def test_clock_round_trip(ns):
    """``encode_clock`` -> ``decode_clock_ns`` for every representable ns >= 0; rclpy reads the
    same ``sec``/``nanosec`` and its bytes decode to the same ns."""
    buf = encode_clock(ns)
    assert decode_clock_ns(buf) == ns
    assert decode_clock_ns(bytearray(buf)) == ns
    msg = deserialize_message(buf, Clock)
    assert msg.clock.sec * 10 ** 9 + msg.clock.nanosec == ns
    assert 0 <= msg.clock.nanosec < 10 ** 9
    assert decode_clock_ns(serialize_message(msg)) == ns


@fast(200)
@given(sec=st.integers(-2 ** 31, 2 ** 31 - 1), nanosec=st.integers(0, 2 ** 32 - 1))
def test_clock_decoding_of_any_rclpy_clock(sec, nanosec):
    """Any ``Clock`` rclpy writes: its time in ns, or None if negative or not normalised."""
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    want = sec * 10 ** 9 + nanosec if sec >= 0 and nanosec < 10 ** 9 else None
    assert decode_clock_ns(serialize_message(msg)) == want


@st.composite
def near_contract_messages(draw):
    """A ``Float64MultiArray`` that fits ``contract`` or misses it in one or more ways: dim
    count, either label, width, data_offset, row count 0, data length."""
    contract = draw(st.sampled_from(FIXED_ARRAYS) | contracts())
    w = contract.width
    rows = draw(st.integers(0, 4))
    ndim = draw(st.sampled_from([2, 2, 2, 0, 0, 1, 3]))
    l0 = draw(st.sampled_from([codec.SAMPLES_LABEL] * 3 + ["sample", ""]))
    l1 = draw(st.sampled_from([contract.label] * 3 + [contract.label + ",x", "k,t", ""]))
    w1 = draw(st.sampled_from([w, w, w, w + 1, w - 1]))
    offset = draw(st.sampled_from([0, 0, 0, 1]))
    n = draw(st.sampled_from([rows * w] * 3 + [rows * w + 1, max(rows * w - 1, 0), w]))
    stride = draw(_U32)  # strides are not part of the check
    dims = [(l0, rows, stride), (l1, w1, stride), ("extra", 1, 1)][:ndim]
    if ndim == 0:
        offset = 0  # unspecified for unlabelled messages (see the report)
    data = draw(st.lists(_FINITE, min_size=n, max_size=n))
    fits = (ndim == 2 and l0 == codec.SAMPLES_LABEL and l1 == contract.label and w1 == w
            and offset == 0 and rows >= 1 and n == rows * w) or (ndim == 0 and n > 0 and n % w == 0)
    return contract, encode_array(dims, data, offset), data, fits


@fast(300)
@given(case=near_contract_messages())
def test_decode_rows_accepts_exactly_the_contract_layout(case):
    """``decode_rows`` returns the rows of a message that fits the contract (labelled with
    ``samples`` and the field labels, ``rows >= 1``, width and data length matching,
    ``data_offset`` 0; or unlabelled with a whole number of rows) and a reason otherwise."""
    contract, buf, data, fits = case
    rows, why = decode_rows(buf, contract)
    if fits:
        assert why is None, why
        w = contract.width
        assert [bits(r) for r in rows] == [bits(data[i:i + w]) for i in range(0, len(data), w)]
    else:
        assert rows is None and why.startswith(contract.name + ":"), (rows, why)


def _mutations(valid: bytes):
    """Arbitrary edits of a valid message: overwrite, truncate, extend, flip."""
    n = len(valid)
    edit = st.tuples(st.integers(0, max(n - 1, 0)), st.binary(min_size=1, max_size=4))
    return st.one_of(
        st.lists(edit, min_size=1, max_size=4).map(
            lambda edits: _apply(valid, edits)),
        st.integers(0, n).map(lambda k: valid[:k]),
        st.binary(max_size=16).map(lambda tail: valid + tail))


def _apply(valid: bytes, edits) -> bytes:
    b = bytearray(valid)
    for pos, chunk in edits:
        b[pos:pos + len(chunk)] = chunk
    return bytes(b)


_ARBITRARY = st.one_of(
    st.binary(max_size=96),
    st.binary(max_size=64).map(lambda b: b"\x00\x01\x00\x00" + b),
    st.binary(max_size=64).map(lambda b: b"\x00\x00\x00\x00" + b),
    st.tuples(st.integers(0, 70), st.binary(max_size=64)).map(
        lambda t: b"\x00\x01\x00\x00" + struct.pack("<I", t[0]) + t[1]),
    contract_rows().flatmap(lambda c: _mutations(RawArray(c[0], c[1]).encode(c[2]))),
    layouts().flatmap(lambda c: _mutations(encode_array(*c))),
)


@fast(200)
@given(buf=_ARBITRARY, contract=st.sampled_from(FIXED_ARRAYS) | contracts())
def test_decoders_never_raise_on_arbitrary_bytes(buf, contract):
    """``decode_rows`` returns rows or a reason, never raises; ``parse_array`` raises only
    CodecError; ``RawArray.decode``, ``decode_clock_ns`` and ``SampleTimeReader`` return a value
    or None."""
    rows, why = decode_rows(buf, contract)
    if rows is None:
        assert isinstance(why, str) and why.startswith(contract.name + ":")
    else:
        assert why is None and rows and all(len(r) == contract.width for r in rows)
    assert decode_rows(memoryview(buf), contract) == (rows, why)
    try:
        layout = parse_array(buf)
    except CodecError:
        assert rows is None
    else:
        assert layout.data_start + 8 * layout.n <= len(buf)
    got = RawArray(contract, 1).decode(buf)
    assert got is None or len(got) == contract.width
    clock = decode_clock_ns(buf)
    assert clock is None or (isinstance(clock, int) and clock >= 0)
    t = SampleTimeReader()(buf)
    assert t is None or (isinstance(t, int) and t >= 0)
