"""Sample messages and recordings shared by test_mcap_writer.py and test_mcap_reader.py.

CDR is produced by rclpy's ``serialize_message`` (no DDS traffic: serialization does not need
``rclpy.init``), i.e. the bytes a node publishes, independent of :mod:`axis_common.codec`.
Importable from any test module (pytest puts this directory on ``sys.path``).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.msg import Log, Parameter, ParameterEvent, ParameterType, ParameterValue
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from axis_runtime import mcap_schema, mcap_writer

REPO = Path(__file__).resolve().parents[1]
PYPATH = os.pathsep.join(str(REPO / "src" / p) for p in (
    "axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
    "axis_offline"))
TYPES = ("std_msgs/msg/Float64MultiArray", "rosgraph_msgs/msg/Clock",
         "rcl_interfaces/msg/ParameterEvent", "rcl_interfaces/msg/Log")
STATE_F = ("k", "t", "y", "v", "P1", "P2")
DIAG_F = ("k", "t", "u", "z1")
F64MA = mcap_writer.FLOAT64_MULTIARRAY


def f64ma(fields, rows, data_offset=0, pad=()):
    """A Float64MultiArray in the contract layout (dim[0] samples x rows, dim[1] fields)."""
    m = Float64MultiArray()
    w, r = len(fields), len(rows)
    m.layout.dim = [MultiArrayDimension(label="samples", size=r, stride=r * w),
                    MultiArrayDimension(label=",".join(fields), size=w, stride=w)]
    m.layout.data_offset = data_offset
    m.data = [float(x) for x in pad] + [float(v) for row in rows for v in row]
    return m


def cdr(msg) -> bytes:
    return serialize_message(msg)


def clock(sec, nsec):
    c = Clock()
    c.clock.sec, c.clock.nanosec = sec, nsec
    return c


def param_event(k):
    ev = ParameterEvent()
    ev.stamp = Time(sec=k, nanosec=17)
    ev.node = "/ppc_controller"
    p = Parameter()
    p.name = "k1"
    p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.5 + k)
    q = Parameter()
    q.name = "gains"
    q.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                             double_array_value=[1.0, 2.0, float(k)])
    ev.changed_parameters = [p, q]
    d = Parameter()
    d.name = "old"
    d.value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="x")
    ev.deleted_parameters = [d]
    return ev


def log_msg(k):
    m = Log()
    m.stamp = Time(sec=3, nanosec=k)
    m.level = Log.WARN
    m.name = "ppc"
    m.msg = f"bound violated at k={k}"
    m.file = "controller_node.py"
    m.function = "step"
    m.line = 40 + k
    return m


def decoder(type_name):
    """mcap-ros2-support's decoder built from our schema text (an independent reader)."""
    text = mcap_schema.ros2msg_schema(type_name)
    sch = Schema(id=1, name=type_name, encoding="ros2msg", data=text.encode())
    dec = DecoderFactory().decoder_for("cdr", sch)
    assert dec is not None
    return dec


def child_env():
    env = dict(os.environ)
    env["PYTHONPATH"] = PYPATH + os.pathsep + env.get("PYTHONPATH", "")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = "73"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def write_sample_recording(path: Path):
    """A run with 1-row and 4-row Float64MultiArrays, Clock, ParameterEvent, Log, an unused
    topic and two metadata records, in small chunks. Returns ``(path, written, meta)`` with
    ``written = {topic: [(log_time, publish_time, message), ...]}``."""
    w = mcap_writer.RunWriter(path, chunk_size=8 * 1024)  # small chunks: many of them
    w.add_topic("/axis/state", F64MA, mcap_writer.qos_profiles_yaml(10))
    w.add_topic("/axis/diag_packed", "std_msgs/msg/Float64MultiArray")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", mcap_writer.qos_profiles_yaml(1))
    w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
    w.add_topic("/rosout", "rcl_interfaces/msg/Log")
    w.add_topic("/unused", F64MA)
    meta = mcap_writer.metadata_strings({"scenario": "step_10mm", "controller": "ppc",
                                         "preset": "nominal", "k1": 0.1 + 0.2, "enable": True,
                                         "steps": 4000, "gains": [1.0, 2.5]})
    w.add_metadata("run", meta)
    w.add_metadata("software", {"version": mcap_writer.__version__,
                                "library": mcap_writer.LIBRARY})
    written = {"/axis/state": [], "/axis/diag_packed": [], "/clock": [],
               "/parameter_events": [], "/rosout": []}
    t0 = 1_700_000_000_000_000_000
    rng = np.random.default_rng(42)
    for k in range(2000):
        ts = t0 + k * 500_000
        row = [k, k * 5e-4, *rng.normal(size=4)]
        m = f64ma(STATE_F, [row])
        w.write("/axis/state", cdr(m), ts, ts - 1000)
        written["/axis/state"].append((ts, ts - 1000, m))
        if k % 4 == 3:  # diagnostics packed 4 samples per message
            rows = [[j, j * 5e-4, math.sin(j), -j] for j in range(k - 3, k + 1)]
            m = f64ma(DIAG_F, rows)
            w.write("/axis/diag_packed", cdr(m), ts)
            written["/axis/diag_packed"].append((ts, ts, m))
        if k % 10 == 0:
            c = clock(k // 2000, (k % 2000) * 500_000)
            w.write("/clock", cdr(c), ts)
            written["/clock"].append((ts, ts, c))
        if k % 500 == 0:
            e = param_event(k)
            w.write("/parameter_events", cdr(e), ts)
            written["/parameter_events"].append((ts, ts, e))
            lg = log_msg(k)
            w.write("/rosout", cdr(lg), ts)
            written["/rosout"].append((ts, ts, lg))
    assert w.chunks_flushed > 5
    w.close()
    assert w.finished and w.closed
    return path, written, meta


def write_small_file(path: Path) -> Path:
    """500 one-row messages on ``/a`` in 2 KiB chunks, metadata ``run = {x: 1}``."""
    with mcap_writer.RunWriter(path, chunk_size=2048) as w:
        w.add_topic("/a", F64MA)
        w.add_metadata("run", {"x": "1"})
        for k in range(500):
            w.write("/a", cdr(f64ma(("k", "t"), [[k, k * 0.5]])), k + 1)
    return path


def assert_param_event(got, want):
    assert (got.stamp.sec, got.stamp.nanosec, got.node) == \
        (want.stamp.sec, want.stamp.nanosec, want.node)
    assert list(got.new_parameters) == []
    assert [p.name for p in got.changed_parameters] == ["k1", "gains"]
    assert got.changed_parameters[0].value.type == ParameterType.PARAMETER_DOUBLE
    assert (got.changed_parameters[0].value.double_value
            == want.changed_parameters[0].value.double_value)
    assert list(got.changed_parameters[1].value.double_array_value) == \
        list(want.changed_parameters[1].value.double_array_value)
    assert got.deleted_parameters[0].value.string_value == "x"


def assert_log(got, want):
    for f in ("level", "name", "msg", "file", "function", "line"):
        assert getattr(got, f) == getattr(want, f), f
    assert (got.stamp.sec, got.stamp.nanosec) == (want.stamp.sec, want.stamp.nanosec)
