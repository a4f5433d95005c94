"""The wire codec (axis_common.codec) against rclpy, and the nodes' transport over real DDS.

Codec tests first: rclpy's ``serialize_message`` / ``deserialize_message`` are the independent
reference for the bytes (CDR padding is unspecified, so bytes are compared through a decoder,
never padding included). Then an echo node in its own process (``test/nodes/echo_node.py``:
``NodeLoop`` + ``Inbox``, checks with ``decode_rows``): lockstep round trips, a bad message
refused with a reason while the node keeps running, parameter services answered while the loop
runs, clean exit on SIGINT.
"""
from __future__ import annotations

import math
import struct
import time
from array import array

import pytest

rclpy = pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String  # noqa: E402

from axis_common import codec  # noqa: E402
from axis_common.codec import (RawArray, SampleTimeReader, decode_array,  # noqa: E402
                               decode_clock_ns, decode_rows, encode_array, encode_clock,
                               make_array_message, parse_array)
from axis_common.contract import COMMAND, FIXED_ARRAYS, STATE  # noqa: E402
from axis_common.transport import NodeLoop, lockstep_qos  # noqa: E402
from axis_runtime.param_cli import wait_until_answering  # noqa: E402
from ros_helpers import allocate_domain_id  # noqa: E402

from nodes.contract_publisher import DIAGNOSTICS  # noqa: E402
from nodes.node_process import NodeProcess  # noqa: E402

pytestmark = pytest.mark.unit

STATE_ROW = [7.0, 7 * 5e-4, 0.0123, -0.25, 5.1e6, 4.9e6, 1.0]
CONTRACTS = (*FIXED_ARRAYS, DIAGNOSTICS)


def dims_of(msg) -> list:
    return [(d.label, d.size, d.stride) for d in msg.layout.dim]


# ----------------------------------------------------------------------------- messages
@pytest.mark.parametrize("contract", CONTRACTS, ids=lambda c: c.name)
@pytest.mark.parametrize("rows", [1, 4])
def test_layout_is_labelled_per_contract(contract, rows):
    msg = make_array_message(contract, rows)
    assert dims_of(msg) == [("samples", rows, rows * contract.width),
                            (contract.label, contract.width, contract.width)]
    assert msg.layout.dim[1].label.split(",") == list(contract.fields)
    assert msg.layout.data_offset == 0
    assert isinstance(msg.data, array) and msg.data.typecode == "d"
    assert len(msg.data) == rows * contract.width
    got, problem = decode_rows(serialize_message(msg), contract)
    assert problem is None and len(got) == rows
    # RawArray writes the same layout: rclpy reads it back as the same message
    raw = RawArray(contract, rows)
    wire = deserialize_message(raw.encode([0.0] * (rows * contract.width)), Float64MultiArray)
    assert dims_of(wire) == dims_of(msg) and wire.layout.data_offset == 0
    assert raw.size == len(serialize_message(msg))


@pytest.mark.parametrize("values", [STATE_ROW, tuple(STATE_ROW), array("d", STATE_ROW),
                                    [7, 0.0035, 0.0123, -0.25, 5100000, 4900000, 1]])
def test_round_trips_through_the_wire_format(values):
    want = [float(v) for v in values]
    msg = make_array_message(STATE, 1, values)
    buf = serialize_message(msg)
    rows, problem = decode_rows(buf, STATE)
    assert problem is None and [list(r) for r in rows] == [want]
    assert list(RawArray(STATE).decode(buf)) == want
    wire = deserialize_message(RawArray(STATE).encode(values), Float64MultiArray)
    assert list(wire.data) == want and [d.label for d in wire.layout.dim] == ["samples",
                                                                             STATE.label]
    assert wire.data[STATE.index("P1")] == 5.1e6


def test_wrong_lengths_and_row_counts_are_refused():
    with pytest.raises(ValueError, match="5 values for 1 rows of 7"):
        make_array_message(STATE, 1, STATE_ROW[:5])
    for bad in (0, -1):
        with pytest.raises(ValueError):
            make_array_message(COMMAND, bad)
        with pytest.raises(ValueError):
            RawArray(COMMAND, bad)
    with pytest.raises(struct.error):
        RawArray(STATE).encode(STATE_ROW[:5])


def test_multi_row_batches():
    rows = [[k, k * 5e-4, 0.1 * k] for k in range(3)]
    flat = [v for r in rows for v in r]
    buf = serialize_message(make_array_message(COMMAND, 3, flat))
    got, problem = decode_rows(buf, COMMAND)
    assert problem is None and [list(r) for r in got] == [[float(v) for v in r] for r in rows]
    assert RawArray(COMMAND, 3).decode(buf) == tuple(float(v) for v in flat)
    assert RawArray(COMMAND, 2).decode(buf) is None  # another row count: not this layout
    assert RawArray(COMMAND, 1).decode(buf) is None
    two = deserialize_message(RawArray(COMMAND, 2).encode(flat[:6]), Float64MultiArray)
    assert dims_of(two)[0] == ("samples", 2, 2 * COMMAND.width)


def _bad(mutate) -> bytes:
    msg = make_array_message(STATE, 1, STATE_ROW)
    mutate(msg)
    return serialize_message(msg)


@pytest.mark.parametrize("mutate,expected", [
    (lambda m: setattr(m.layout.dim[1], "label", "k,t,y,v,P2,P1,command_applied"), "labels"),
    (lambda m: setattr(m.layout.dim[1], "label", COMMAND.label), "labels"),
    (lambda m: setattr(m.layout.dim[0], "label", "rows"), "samples"),
    (lambda m: setattr(m.layout.dim[1], "size", 6), "width"),
    (lambda m: setattr(m, "data", array("d", STATE_ROW[:6])), "6 values"),
    (lambda m: setattr(m, "data", array("d", STATE_ROW * 2)), "14 values"),
    (lambda m: setattr(m.layout, "dim", m.layout.dim[:1]), "1 dimensions"),
    (lambda m: setattr(m.layout, "data_offset", 1), "data_offset"),
], ids=["swapped-fields", "other-contract", "dim0-label", "width", "short", "long",
        "one-dim", "offset"])
def test_bad_message_gives_a_reason_not_an_exception(mutate, expected):
    buf = _bad(mutate)
    rows, problem = decode_rows(buf, STATE)
    assert rows is None and expected in problem and STATE.name in problem, problem
    assert "\n" not in problem
    assert RawArray(STATE).decode(buf) is None


def test_row_counts_and_foreign_bytes():
    two = serialize_message(make_array_message(STATE, 2, STATE_ROW * 2))
    rows, problem = decode_rows(two, STATE)
    assert problem is None and len(rows) == 2
    for foreign in (serialize_message(String(data="x")), b"", b"\x00\x01\x00\x00",
                    b"\x00\x01\x00\x00\xff\xff\xff\xff", bytes(range(40))):
        rows, problem = decode_rows(foreign, STATE)
        assert rows is None and "not a Float64MultiArray" in problem, (foreign, problem)
        assert RawArray(STATE).decode(foreign) is None
    with pytest.raises(codec.CodecError):
        parse_array(b"\x00\x01\x00\x00\x01\x00\x00\x00")


def test_unlabelled_message_of_whole_rows_is_accepted():
    bare = Float64MultiArray(data=array("d", STATE_ROW))  # as typed on a command line
    rows, problem = decode_rows(serialize_message(bare), STATE)
    assert problem is None and [list(r) for r in rows] == [STATE_ROW]
    bare.data = array("d", STATE_ROW[:4])
    rows, problem = decode_rows(serialize_message(bare), STATE)
    assert rows is None and "whole number" in problem


def test_diagnostics_width_matches_contract():
    msg = make_array_message(DIAGNOSTICS, 8)
    assert len(msg.data) == 8 * DIAGNOSTICS.width
    assert msg.layout.dim[0] == MultiArrayDimension(label="samples", size=8,
                                                    stride=8 * DIAGNOSTICS.width)
    assert DIAGNOSTICS.fields[:2] == ("k", "t")
    assert DIAGNOSTICS.fields[-3:] == ("fault", "compute_time", "param_revision")


def test_any_layout_decodes_like_rclpy():
    cases = [encode_array((), []), encode_array((("x", 3, 3),), [1.0, 2.0, 3.0]),
             encode_array((("samples", 2, 6), ("a,b", 2, 3)), [1, 2, -1, 3, 4, 0]),
             encode_array((("samples", 1, 2), ("k,t", 2, 2)), [9.0, 1.0, 2.0], data_offset=1)]
    for n in range(1, 9):  # labels of every length mod 4 (alignment paths)
        cases.append(encode_array((("y" * n, n, n),), [float(i) for i in range(n)]))
    for buf in cases:
        ref = deserialize_message(buf, Float64MultiArray)
        layout, data = decode_array(buf)
        assert layout.dims == tuple(dims_of(ref))
        assert layout.data_offset == ref.layout.data_offset
        assert data.tolist() == list(ref.data)
        assert decode_array(serialize_message(ref))[1].tolist() == list(ref.data)


def _big_endian(dims, values, data_offset=0) -> bytes:
    """A CDR_BE Float64MultiArray, built by hand (rclpy writes little endian only)."""
    out = bytearray(b"\x00\x00\x00\x00") + struct.pack(">I", len(dims))
    for label, size, stride in dims:
        raw = label.encode() + b"\x00"
        out += struct.pack(">I", len(raw)) + raw
        out += b"\x00" * ((-(len(out) - 4)) % 4)
        out += struct.pack(">II", size, stride)
    out += struct.pack(">II", data_offset, len(values))
    out += b"\x00" * ((-(len(out) - 4)) % 8)
    return bytes(out + struct.pack(f">{len(values)}d", *values))


def test_big_endian_messages_decode():
    buf = _big_endian((("samples", 1, 7), (STATE.label, 7, 7)), STATE_ROW)
    layout, data = decode_array(buf)
    assert layout.byteorder == ">" and data.tolist() == STATE_ROW
    rows, problem = decode_rows(buf, STATE)
    assert problem is None and list(rows[0]) == STATE_ROW
    assert RawArray(STATE).decode(buf) is None  # not the fixed little-endian layout
    assert SampleTimeReader()(buf) == round(STATE_ROW[1] * 1e9)


def test_sample_time_reader_follows_changing_row_counts():
    read = SampleTimeReader()
    for k in (0, 1, 17, 3999, 80000):
        rows = 1 + k % 10
        values = [v for j in range(rows) for v in (k + j, (k + j) * 5e-4, 0.5, 0.0, 1.0, 2.0, 1.0)]
        buf = serialize_message(make_array_message(STATE, rows, values))
        assert read(buf) == int(round(k * 5e-4 * 1e9)), k
        assert read.head(buf) == (k, int(round(k * 5e-4 * 1e9)), rows)
    other = serialize_message(make_array_message(COMMAND, 1, [5, 5 * 5e-4, 0.1]))
    assert read(other) == 2_500_000  # another layout: located again
    assert read(encode_clock(5)) is None and read(b"") is None
    assert read(serialize_message(Float64MultiArray(data=[1.0, 2.0]))) is None  # no k,t label
    for t in (-1.0, math.nan, math.inf):
        assert read(RawArray(COMMAND).encode([1, t, 0.0])) is None


def test_clock_codec_matches_rclpy():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_234_567_890_123, (2**31 - 1) * 10**9):
        sec, nsec = divmod(ns, 10**9)
        ref = serialize_message(Clock(clock=Time(sec=sec, nanosec=nsec)))
        assert encode_clock(ns) == ref  # no padding in a Clock: byte for byte
        assert decode_clock_ns(ref) == ns
        back = deserialize_message(encode_clock(ns), Clock)
        assert (back.clock.sec, back.clock.nanosec) == (sec, nsec)
    assert decode_clock_ns(b"") is None and decode_clock_ns(b"\x00\x01\x00\x00\x01") is None
    assert decode_clock_ns(serialize_message(Clock(clock=Time(sec=-1, nanosec=0)))) is None


# ----------------------------------------------------------------------------- real DDS
@pytest.fixture(scope="module")
def domain_id():
    lease = allocate_domain_id()
    yield lease.domain_id
    lease.release()


@pytest.fixture(scope="module")
def echo(domain_id):
    proc = NodeProcess("echo_node.py", [], domain_id)
    proc.wait_ready()
    yield proc
    if proc.proc.poll() is None:
        proc.stop()


@pytest.fixture(scope="module")
def graph(domain_id, echo):
    """This process's side: a node on a NodeLoop (publisher + inboxes), a parameter client."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("transport_test", context=context)
    qos = lockstep_qos(10)
    pub = node.create_publisher(Float64MultiArray, "/echo/in", qos)
    loop = NodeLoop(node)
    out = loop.inbox(Float64MultiArray, "/echo/out", qos)
    errors = loop.inbox(String, "/echo/errors", 10)
    client_node = Node("transport_test_client", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 1 or out.publisher_count() < 1
           or errors.publisher_count() < 1) and time.monotonic() < deadline:
        loop.wait(0.05)
    assert pub.get_subscription_count() >= 1, "echo node not discovered"
    yield dict(node=node, pub=pub, loop=loop, out=out, errors=errors,
               client_node=client_node, executor=executor)
    loop.close()
    executor.shutdown()
    client_node.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _round_trip(g, values, timeout_s=5.0):
    g["pub"].publish(RawArray(STATE).encode(values))
    return g["loop"].take(g["out"], timeout_s)


def _error_text(g, timeout_s=10.0):
    raw = g["loop"].take(g["errors"], timeout_s)
    return None if raw is None else deserialize_message(raw, String).data


@pytest.mark.graph
def test_lockstep_echo_through_the_loop(graph):
    # the first sample may race the reliable match on the echo side: resend until echoed
    got = None
    for _ in range(100):
        got = _round_trip(graph, [0.0] + STATE_ROW[1:], 0.1)
        if got is not None:
            break
    assert got is not None, "no echo"
    # drop the echoes of the other copies of sample 0, also those still in flight (on a loaded
    # machine they arrive after the first: then they were taken for the echo of sample 1)
    while graph["loop"].take(graph["out"], 0.5) is not None:
        pass
    for k in range(1, 301):
        row = [float(k), k * 5e-4, 1e-3 * k, -0.5, 5e6 + k, 4e6 - k, 1.0]
        got = _round_trip(graph, row)
        assert got is not None, f"lost sample {k}"
        rows, problem = decode_rows(got, STATE)
        assert problem is None and [list(r) for r in rows] == [row]


@pytest.mark.graph
def test_bad_message_is_refused_and_the_node_keeps_running(graph, echo):
    bad = make_array_message(STATE, 1, STATE_ROW)
    bad.layout.dim[1].label = "k,t,y,v,P2,P1,command_applied"
    graph["pub"].publish(bad)
    reason = _error_text(graph)
    assert reason is not None and "labels" in reason and STATE.name in reason
    graph["pub"].publish(Float64MultiArray(data=array("d", STATE_ROW[:3])))
    reason = _error_text(graph)
    assert reason is not None and "whole number" in reason
    graph["pub"].publish(make_array_message(STATE, 2, STATE_ROW * 2))
    reason = _error_text(graph)
    assert reason is not None and "2 rows, expected 1" in reason
    assert echo.proc.poll() is None
    got = _round_trip(graph, [9999.0] + STATE_ROW[1:])
    assert got is not None and RawArray(STATE).decode(got)[0] == 9999.0
    assert echo.wait_for_stderr("ignored message")


@pytest.mark.graph
def test_waiting_on_one_inbox_does_not_spin_on_another(graph):
    loop, out, errors = graph["loop"], graph["out"], graph["errors"]
    graph["pub"].publish(Float64MultiArray(data=array("d", STATE_ROW[:4])))  # refused: no echo
    deadline = time.monotonic() + 10.0
    while not len(errors) and time.monotonic() < deadline:
        loop.wait(0.1)
    assert len(errors), "the error message did not arrive"
    cpu, t0 = time.process_time(), time.monotonic()
    assert loop.take(out, 0.5) is None  # nothing to echo
    wall = time.monotonic() - t0
    assert wall >= 0.45  # it waited its timeout (a load only makes the wait longer)
    # a spin takes ~100 % of a core (less only if the machine starves it); a wait ~1 %. The
    # figure itself: scripts/bench.sh transport (busy-wait check)
    share = (time.process_time() - cpu) / wall
    assert share < 0.5, f"busy-waited while another inbox held a message: CPU {share:.0%}"
    assert "whole number" in deserialize_message(errors.take(), String).data


@pytest.mark.graph
def test_parameter_services_answer_while_the_loop_runs(graph):
    """Every set answered (within 5 s each) and applied in order, between round trips of the
    loop; the service latency is a figure of scripts/bench.sh transport, not asserted."""
    client = AsyncParameterClient(graph["client_node"], "/echo")
    assert wait_until_answering(client, graph["executor"], 20.0)
    for i in range(10):
        # keep the echo loop busy in between
        assert _round_trip(graph, [float(20000 + i)] + STATE_ROW[1:]) is not None
        future = client.set_parameters([Parameter("gain", value=float(i))])
        graph["executor"].spin_until_future_complete(future, timeout_sec=5.0)
        assert future.done() and future.result().results[0].successful, i
        future = client.get_parameters(["gain"])
        graph["executor"].spin_until_future_complete(future, timeout_sec=5.0)
        assert future.done() and future.result().values[0].double_value == float(i)
    # and the loop still echoes after the last change
    assert _round_trip(graph, [30000.0] + STATE_ROW[1:]) is not None


@pytest.mark.graph
def test_sigint_stops_the_loop_cleanly(domain_id):
    proc = NodeProcess("echo_node.py", ["-r", "__node:=echo_sigint"], domain_id)
    proc.wait_ready()
    time.sleep(0.3)
    assert proc.stop(15.0) == 0, proc.stderr_text
    assert "Traceback" not in proc.stderr_text
