"""Labelled Float64MultiArray packing/validation and the lean loop over real DDS.

Pure message tests first (rclpy's serializer gives the real wire bytes), then an echo node in its
own process (``test/nodes/echo_node.py``, a ``LeanWaiter`` loop): lockstep round trips, a bad
message refused with a reason while the node keeps running, parameter services answered while
the lean loop runs, clean exit on SIGINT.
"""
from __future__ import annotations

import time
from array import array

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String  # noqa: E402

from axis_common.contract import ALL_ARRAYS, COMMAND, DIAGNOSTICS, STATE  # noqa: E402
from axis_common.transport import (LeanWaiter, check_array, lockstep_qos,  # noqa: E402
                                       make_array_message, pack, rows_of, set_rows, unpack)
from ros_helpers import allocate_domain_id  # noqa: E402

from nodes.node_process import NodeProcess  # noqa: E402

STATE_ROW = [7.0, 7 * 5e-4, 0.0123, -0.25, 5.1e6, 4.9e6]


# ----------------------------------------------------------------------------- messages
@pytest.mark.parametrize("contract", ALL_ARRAYS, ids=lambda c: c.topic)
@pytest.mark.parametrize("rows", [1, 4])
def test_layout_is_labelled_per_contract(contract, rows):
    msg = make_array_message(contract, rows)
    d0, d1 = msg.layout.dim
    assert (d0.label, d0.size, d0.stride) == ("samples", rows, rows * contract.width)
    assert (d1.label, d1.size, d1.stride) == (contract.label, contract.width, contract.width)
    assert d1.label.split(",") == list(contract.fields)
    assert msg.layout.data_offset == 0
    assert isinstance(msg.data, array) and msg.data.typecode == "d"
    assert len(msg.data) == rows * contract.width
    assert check_array(msg, contract, rows=rows) is None


@pytest.mark.parametrize("values", [STATE_ROW, tuple(STATE_ROW), array("d", STATE_ROW),
                                    [7, 0.0035, 0.0123, -0.25, 5100000, 4900000]])
def test_pack_unpack_round_trip_through_the_wire_format(values):
    msg = pack(make_array_message(STATE), values)
    wire = deserialize_message(serialize_message(msg), Float64MultiArray)
    assert check_array(wire, STATE, rows=1) is None
    assert list(unpack(wire)) == [float(v) for v in values]
    assert [d.label for d in wire.layout.dim] == ["samples", STATE.label]
    assert unpack(wire)[STATE.index("P1")] == 5.1e6


def test_pack_refuses_a_wrong_length():
    msg = make_array_message(STATE)
    with pytest.raises(ValueError, match="6 values|5 values"):
        pack(msg, STATE_ROW[:5])


def test_multi_row_batches_and_set_rows():
    msg = make_array_message(COMMAND, 3)
    rows = [[k, k * 5e-4, 0.1 * k] for k in range(3)]
    pack(msg, [v for r in rows for v in r])
    assert [list(r) for r in rows_of(msg, COMMAND.width)] == [[float(v) for v in r] for r in rows]
    set_rows(msg, 2)
    pack(msg, [v for r in rows[:2] for v in r])
    assert check_array(msg, COMMAND, rows=2) is None
    assert msg.layout.dim[0].stride == 2 * COMMAND.width
    with pytest.raises(ValueError):
        make_array_message(COMMAND, 0)


def _bad(mutate):
    msg = pack(make_array_message(STATE), STATE_ROW)
    mutate(msg)
    return msg


@pytest.mark.parametrize("mutate,expected", [
    (lambda m: setattr(m.layout.dim[1], "label", "k,t,y,v,P2,P1"), "labels"),
    (lambda m: setattr(m.layout.dim[1], "label", COMMAND.label), "labels"),
    (lambda m: setattr(m.layout.dim[0], "label", "rows"), "samples"),
    (lambda m: setattr(m.layout.dim[1], "size", 5), "width"),
    (lambda m: setattr(m, "data", array("d", STATE_ROW[:5])), "5 values"),
    (lambda m: setattr(m, "data", array("d", STATE_ROW * 2)), "12 values"),
    (lambda m: setattr(m.layout, "dim", m.layout.dim[:1]), "1 dimensions"),
    (lambda m: setattr(m.layout, "dim", []), "0 dimensions"),
    (lambda m: setattr(m.layout, "data_offset", 1), "data_offset"),
], ids=["swapped-fields", "other-contract", "dim0-label", "width", "short", "long",
        "one-dim", "no-layout", "offset"])
def test_bad_message_gives_a_reason_not_an_exception(mutate, expected):
    problem = check_array(_bad(mutate), STATE, rows=1)
    assert problem is not None and expected in problem and STATE.topic in problem, problem


def test_rows_and_foreign_objects():
    two = pack(make_array_message(STATE, 2), STATE_ROW * 2)
    assert check_array(two, STATE) is None
    assert "2 rows, expected 1" in check_array(two, STATE, rows=1)
    assert "not a Float64MultiArray" in check_array(String(data="x"), STATE)
    assert "not a Float64MultiArray" in check_array(None, STATE)


def test_unlabelled_message_only_when_not_strict():
    bare = Float64MultiArray(data=array("d", STATE_ROW))
    assert "0 dimensions" in check_array(bare, STATE)
    assert check_array(bare, STATE, strict_layout=False) is None
    bare.data = array("d", STATE_ROW[:4])
    assert "whole number" in check_array(bare, STATE, strict_layout=False)


def test_diagnostics_width_matches_contract():
    msg = make_array_message(DIAGNOSTICS, 8)
    assert len(msg.data) == 8 * DIAGNOSTICS.width
    other = MultiArrayDimension(label="samples", size=8, stride=8 * DIAGNOSTICS.width)
    assert msg.layout.dim[0] == other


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
    """This process's side: a lean node (publisher + lean subscriptions), a param client."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("transport_test", context=context)
    qos = lockstep_qos(10)
    pub = node.create_publisher(Float64MultiArray, "/echo/in", qos)
    waiter = LeanWaiter(node, serve_services=False)
    out = waiter.subscribe(Float64MultiArray, "/echo/out", qos)
    errors = waiter.subscribe(String, "/echo/errors", 10)
    client_node = Node("transport_test_client", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 1 or out.publisher_count() < 1
           or errors.publisher_count() < 1) and time.monotonic() < deadline:
        waiter.wait(0.05)
    assert pub.get_subscription_count() >= 1, "echo node not discovered"
    yield dict(node=node, pub=pub, waiter=waiter, out=out, errors=errors,
               client_node=client_node, executor=executor)
    waiter.close()
    executor.shutdown()
    client_node.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _round_trip(g, values, timeout_s=5.0):
    g["pub"].publish(pack(make_array_message(STATE), values))
    return g["waiter"].take(g["out"], timeout_s)


def test_lockstep_echo_through_the_lean_loop(graph):
    # the first sample may race the reliable match on the echo side: resend until echoed
    got = None
    for _ in range(100):
        got = _round_trip(graph, [0.0] + STATE_ROW[1:], 0.1)
        if got is not None:
            break
    assert got is not None, "no echo"
    while graph["out"].take() is not None:  # drop duplicates of sample 0
        pass
    for k in range(1, 301):
        row = [float(k), k * 5e-4, 1e-3 * k, -0.5, 5e6 + k, 4e6 - k]
        got = _round_trip(graph, row)
        assert got is not None, f"lost sample {k}"
        assert check_array(got, STATE, rows=1) is None
        assert list(unpack(got)) == row


def test_bad_message_is_refused_and_the_node_keeps_running(graph, echo):
    bad = pack(make_array_message(STATE), STATE_ROW)
    bad.layout.dim[1].label = "k,t,y,v,P2,P1"
    graph["pub"].publish(bad)
    reason = graph["waiter"].take(graph["errors"], 10.0)
    assert reason is not None and "labels" in reason.data and STATE.topic in reason.data
    short = Float64MultiArray(data=array("d", STATE_ROW[:3]))
    graph["pub"].publish(short)
    reason = graph["waiter"].take(graph["errors"], 10.0)
    assert reason is not None and "dimensions" in reason.data
    assert echo.proc.poll() is None
    got = _round_trip(graph, [9999.0] + STATE_ROW[1:])
    assert got is not None and got.data[0] == 9999.0
    assert echo.wait_for_stderr("ignored message")


def test_waiting_on_one_subscription_ignores_the_backlog_of_another(graph):
    waiter, out, errors = graph["waiter"], graph["out"], graph["errors"]
    bad = Float64MultiArray(data=array("d", STATE_ROW))  # no layout: refused, no echo
    graph["pub"].publish(bad)
    deadline = time.monotonic() + 10.0
    while not waiter.wait(0.5) and time.monotonic() < deadline:
        pass  # level-triggered: True once /echo/errors holds the reason
    assert waiter.wait(0.0), "the error message did not arrive"
    waits, t0 = waiter._waits, time.monotonic()
    assert waiter.take(out, 0.3) is None  # nothing to echo
    assert time.monotonic() - t0 >= 0.25
    assert waiter._waits - waits < 20, "busy-waited on the other subscription's message"
    assert "dimensions" in errors.take().data


def test_parameter_services_answer_while_the_lean_loop_runs(graph):
    client = AsyncParameterClient(graph["client_node"], "/echo")
    assert client.wait_for_services(timeout_sec=20.0)
    latencies = []
    for i in range(10):
        # keep the echo loop busy in between
        assert _round_trip(graph, [float(20000 + i)] + STATE_ROW[1:]) is not None
        t = time.perf_counter()
        future = client.set_parameters([Parameter("gain", value=float(i))])
        graph["executor"].spin_until_future_complete(future, timeout_sec=5.0)
        assert future.done() and future.result().results[0].successful
        latencies.append(time.perf_counter() - t)
    future = client.get_parameters(["gain"])
    graph["executor"].spin_until_future_complete(future, timeout_sec=5.0)
    assert future.result().values[0].double_value == 9.0
    assert sorted(latencies)[len(latencies) // 2] < 0.5  # generous: shared, noisy machine


def test_sigint_stops_the_lean_loop_cleanly(domain_id):
    proc = NodeProcess("echo_node.py", ["-r", "__node:=echo_sigint"], domain_id)
    proc.wait_ready()
    time.sleep(0.3)
    assert proc.stop(15.0) == 0, proc.stderr_text
    assert "Traceback" not in proc.stderr_text
