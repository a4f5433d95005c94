"""Tests of axis_tools.mcap_io: schemas, writing, reading, killed writers, bad files.

Real files, real mcap / mcap-ros2-support, CDR produced by rclpy's serialize_message (no DDS
traffic: serialization does not need rclpy.init).
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from axis_tools import mcap_io
from axis_tools.mcap_io import RecordingError

rclpy_serialization = pytest.importorskip("rclpy.serialization")
serialize_message = rclpy_serialization.serialize_message

from builtin_interfaces.msg import Time  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from rcl_interfaces.msg import (  # noqa: E402
    Log, Parameter, ParameterEvent, ParameterType, ParameterValue)
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PYPATH = os.pathsep.join(str(REPO / "src" / p)
                         for p in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_tools"))
TYPES = ("std_msgs/msg/Float64MultiArray", "rosgraph_msgs/msg/Clock",
         "rcl_interfaces/msg/ParameterEvent", "rcl_interfaces/msg/Log")


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------

def f64ma(fields, rows, data_offset=0, pad=()):
    """A Float64MultiArray in the contract layout (dim[0] samples x rows, dim[1] fields)."""
    m = Float64MultiArray()
    w, r = len(fields), len(rows)
    m.layout.dim = [MultiArrayDimension(label="samples", size=r, stride=r * w),
                    MultiArrayDimension(label=",".join(fields), size=w, stride=w)]
    m.layout.data_offset = data_offset
    m.data = [float(x) for x in pad] + [float(v) for row in rows for v in row]
    return m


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
    text = mcap_io.ros2msg_schema(type_name)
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


def share_msg(type_name):
    return mcap_io._find_definition_file(type_name, ".msg").read_text()


# ------------------------------------------------------------------------------------------
# schemas
# ------------------------------------------------------------------------------------------

def test_float64multiarray_schema_text_is_rosbag2s():
    sep = "=" * 80 + "\n"
    expected = (share_msg("std_msgs/msg/Float64MultiArray") + "\n" + sep
                + "MSG: std_msgs/MultiArrayLayout\n" + share_msg("std_msgs/msg/MultiArrayLayout")
                + "\n" + sep + "MSG: std_msgs/MultiArrayDimension\n"
                + share_msg("std_msgs/msg/MultiArrayDimension"))
    assert mcap_io.ros2msg_schema("std_msgs/msg/Float64MultiArray") == expected
    assert mcap_io.ros2msg_schema("std_msgs/Float64MultiArray") == expected
    assert "MultiArrayLayout  layout" in expected and "float64[]         data" in expected


@pytest.mark.parametrize("type_name,nested", [
    ("std_msgs/msg/Float64MultiArray", ["std_msgs/MultiArrayLayout",
                                        "std_msgs/MultiArrayDimension"]),
    ("rosgraph_msgs/msg/Clock", ["builtin_interfaces/Time"]),
    ("rcl_interfaces/msg/ParameterEvent", ["builtin_interfaces/Time", "rcl_interfaces/Parameter",
                                           "rcl_interfaces/ParameterValue"]),
    ("rcl_interfaces/msg/Log", ["builtin_interfaces/Time"]),
])
def test_schema_nested_types_in_rosbag2_order(type_name, nested):
    text = mcap_io.ros2msg_schema(type_name)
    lines = text.split("\n")
    msg_lines = [ln[5:] for ln in lines if ln.startswith("MSG: ")]
    assert msg_lines == nested
    for i, ln in enumerate(lines):
        if ln.startswith("MSG: "):
            assert lines[i - 1] == "=" * 80
    assert text.startswith(share_msg(type_name))
    assert mcap_io.type_hash(type_name).startswith("RIHS01_")


def test_schema_texts_build_decoders_that_match_rclpy():
    samples = {
        "std_msgs/msg/Float64MultiArray": f64ma(("k", "t", "y"), [[1, 0.5, -2.25], [2, 1, 3]]),
        "rosgraph_msgs/msg/Clock": clock(12, 345678),
        "rcl_interfaces/msg/ParameterEvent": param_event(3),
        "rcl_interfaces/msg/Log": log_msg(5),
    }
    for type_name in TYPES:
        dec = decoder(type_name)
        got = dec(serialize_message(samples[type_name]))
        want = samples[type_name]
        if type_name.endswith("Float64MultiArray"):
            assert [(d.label, d.size, d.stride) for d in got.layout.dim] == \
                [(d.label, d.size, d.stride) for d in want.layout.dim]
            assert list(got.data) == list(want.data)
        elif type_name.endswith("Clock"):
            assert (got.clock.sec, got.clock.nanosec) == (12, 345678)
        elif type_name.endswith("ParameterEvent"):
            assert_param_event(got, want)
        else:
            assert_log(got, want)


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


def test_missing_definition_names_the_type():
    with pytest.raises(mcap_io.MessageDefinitionError, match="nope_msgs/msg/Nothing"):
        mcap_io.ros2msg_schema("nope_msgs/msg/Nothing")
    with pytest.raises(mcap_io.MessageDefinitionError, match="not of the form"):
        mcap_io.ros2msg_schema("Float64MultiArray")


def test_qos_yaml_is_rosbag2_format():
    text = mcap_io.qos_profiles_yaml(depth=7)
    assert not text.endswith("\n")
    prof = yaml.safe_load(text)
    assert prof == [{"history": "keep_last", "depth": 7, "reliability": "reliable",
                     "durability": "volatile",
                     "deadline": {"sec": 9223372036, "nsec": 854775807},
                     "lifespan": {"sec": 9223372036, "nsec": 854775807},
                     "liveliness": "automatic",
                     "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                     "avoid_ros_namespace_conventions": False}]
    assert len(yaml.safe_load(mcap_io.qos_profiles_yaml(count=2))) == 2
    with pytest.raises(ValueError):
        mcap_io.qos_profiles_yaml(reliability="sometimes")


# ------------------------------------------------------------------------------------------
# CDR decoding of Float64MultiArray
# ------------------------------------------------------------------------------------------

def test_own_float64multiarray_decoder_matches_mcap_ros2():
    dec = decoder("std_msgs/msg/Float64MultiArray")
    rng = np.random.default_rng(0)
    cases = [f64ma(("k",), [[1.0]]), f64ma(("k", "t"), []),
             f64ma(("k", "t", "a_long_field_name"), rng.normal(size=(5, 3)).tolist()),
             f64ma(("k", "t", "u"), [[1, 2, 3]], data_offset=2, pad=(9, 9)),
             Float64MultiArray()]
    m = Float64MultiArray()  # labels of every length mod 4 (alignment paths)
    for n in range(1, 9):
        m.layout.dim = [MultiArrayDimension(label="x" * n, size=n, stride=n)]
        m.data = rng.normal(size=n).tolist()
        cases.append(Float64MultiArray(layout=m.layout, data=list(m.data)))
    for msg in cases:
        cdr = serialize_message(msg)
        ours = mcap_io.decode_float64_multiarray(cdr)
        ref = dec(cdr)
        assert ours.dims == tuple((d.label, d.size, d.stride) for d in ref.layout.dim)
        assert ours.data_offset == ref.layout.data_offset
        assert ours.data.tolist() == list(ref.data)
        assert ours.data.tolist() == list(msg.data)


# ------------------------------------------------------------------------------------------
# writing and reading back
# ------------------------------------------------------------------------------------------

STATE_F = ("k", "t", "y", "v", "P1", "P2")
DIAG_F = ("k", "t", "u", "z1")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A run with 1-row and 4-row Float64MultiArrays, Clock, ParameterEvent, Log."""
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    w = mcap_io.RunWriter(path, chunk_size=8 * 1024)  # small chunks: many of them
    w.add_topic("/axis/state", mcap_io.FLOAT64_MULTIARRAY, mcap_io.qos_profiles_yaml(10))
    w.add_topic("/axis/diag_packed", "std_msgs/msg/Float64MultiArray")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", mcap_io.qos_profiles_yaml(1))
    w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
    w.add_topic("/rosout", "rcl_interfaces/msg/Log")
    w.add_topic("/unused", mcap_io.FLOAT64_MULTIARRAY)
    meta = mcap_io.metadata_strings({"scenario": "step_10mm", "controller": "ppc",
                                     "preset": "nominal", "k1": 0.1 + 0.2, "enable": True,
                                     "steps": 4000, "gains": [1.0, 2.5]})
    w.add_metadata("run", meta)
    w.add_metadata("software", {"version": mcap_io.__version__, "library": mcap_io.LIBRARY})
    written = {"/axis/state": [], "/axis/diag_packed": [], "/clock": [],
               "/parameter_events": [], "/rosout": []}
    t0 = 1_700_000_000_000_000_000
    rng = np.random.default_rng(42)
    for k in range(2000):
        ts = t0 + k * 500_000
        row = [k, k * 5e-4, *rng.normal(size=4)]
        m = f64ma(STATE_F, [row])
        w.write("/axis/state", serialize_message(m), ts, ts - 1000)
        written["/axis/state"].append((ts, ts - 1000, m))
        if k % 4 == 3:  # diagnostics packed 4 samples per message
            rows = [[j, j * 5e-4, math.sin(j), -j] for j in range(k - 3, k + 1)]
            m = f64ma(DIAG_F, rows)
            w.write("/axis/diag_packed", serialize_message(m), ts)
            written["/axis/diag_packed"].append((ts, ts, m))
        if k % 10 == 0:
            c = clock(k // 2000, (k % 2000) * 500_000)
            w.write("/clock", serialize_message(c), ts)
            written["/clock"].append((ts, ts, c))
        if k % 500 == 0:
            e = param_event(k)
            w.write("/parameter_events", serialize_message(e), ts)
            written["/parameter_events"].append((ts, ts, e))
            lg = log_msg(k)
            w.write("/rosout", serialize_message(lg), ts)
            written["/rosout"].append((ts, ts, lg))
    assert w.chunks_flushed > 5
    w.close()
    assert w.finished and w.closed
    return path, written, meta


def test_read_ros2_messages_gives_exactly_what_was_written(recording):
    path, written, _ = recording
    got = {}
    for m in read_ros2_messages(str(path)):
        got.setdefault(m.channel.topic, []).append(m)
    assert set(got) == set(written)
    for topic, items in written.items():
        assert len(got[topic]) == len(items), topic
        for (ts, pub, want), g in zip(items, got[topic]):
            assert g.log_time_ns == ts and g.publish_time_ns == pub
            r = g.ros_msg
            if topic.startswith("/axis"):
                assert list(r.data) == list(want.data)
                assert [(d.label, d.size, d.stride) for d in r.layout.dim] == \
                    [(d.label, d.size, d.stride) for d in want.layout.dim]
            elif topic == "/clock":
                assert (r.clock.sec, r.clock.nanosec) == (want.clock.sec, want.clock.nanosec)
            elif topic == "/parameter_events":
                assert_param_event(r, want)
            else:
                assert_log(r, want)
    assert got["/clock"][0].schema.name == "rosgraph_msgs/msg/Clock"
    assert got["/clock"][0].schema.encoding == "ros2msg"
    assert got["/clock"][0].schema.data.decode() == mcap_io.ros2msg_schema(
        "rosgraph_msgs/msg/Clock")


def test_file_layout_profile_channels_summary(recording):
    path, written, _ = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert header.library.startswith(f"axis_tools.mcap_io/{mcap_io.__version__}")
    assert summary is not None and summary.statistics is not None
    topics = {c.topic: c for c in summary.channels.values()}
    for t, c in topics.items():
        assert c.message_encoding == "cdr"
        prof = yaml.safe_load(c.metadata["offered_qos_profiles"])
        assert prof[0]["reliability"] == "reliable" and prof[0]["durability"] == "volatile"
        assert c.metadata["topic_type_hash"].startswith("RIHS01_")
    assert yaml.safe_load(topics["/clock"].metadata["offered_qos_profiles"])[0]["depth"] == 1
    names = sorted({s.name for s in summary.schemas.values()})
    assert names == sorted(set(TYPES))  # one schema per type, shared by channels
    stats = summary.statistics
    assert stats.message_count == sum(len(v) for v in written.values())
    assert len(summary.chunk_indexes) == stats.chunk_count > 5


def test_read_arrays_values_fields_and_rows(recording):
    path, written, _ = recording
    arrays = mcap_io.read_arrays(path)
    assert set(arrays) == {"/axis/state", "/axis/diag_packed", "/unused"}
    assert not arrays.truncated and arrays.problem == ""
    assert arrays.messages == sum(len(v) for v in written.values())
    fields, data, times = arrays["/axis/state"]
    assert fields == STATE_F
    want = np.array([list(m.data) for _, _, m in written["/axis/state"]])
    assert data.dtype == np.float64 and data.shape == (2000, 6)
    assert np.array_equal(data, want)  # bit-exact
    assert times.tolist() == [ts for ts, _, _ in written["/axis/state"]]
    d = arrays["/axis/diag_packed"]
    assert d.fields == DIAG_F and d.data.shape == (2000, 4)
    assert d.data[:, 0].tolist() == list(range(2000))  # 4 rows per message, in order
    assert np.array_equal(d.data[:, 2], np.sin(np.arange(2000)))
    assert d.log_times[:4].tolist() == [written["/axis/diag_packed"][0][0]] * 4
    u = arrays["/unused"]
    assert u.fields == () and u.data.shape == (0, 0) and u.log_times.size == 0
    only = mcap_io.read_arrays(path, ["/axis/state"])
    assert list(only) == ["/axis/state"] and np.array_equal(only["/axis/state"].data, want)


def test_read_arrays_agrees_with_mcap_ros2_decoder(recording):
    path, _, _ = recording
    arrays = mcap_io.read_arrays(path, ["/axis/diag_packed"])
    rows = []
    for m in read_ros2_messages(str(path), topics=["/axis/diag_packed"]):
        w = m.ros_msg.layout.dim[1].size
        rows += np.asarray(m.ros_msg.data).reshape(-1, w).tolist()
    assert np.array_equal(arrays["/axis/diag_packed"].data, np.array(rows))


def test_counts_info_and_metadata_round_trip(recording):
    path, written, meta = recording
    counts = mcap_io.topic_counts(path)
    assert counts == {**{t: len(v) for t, v in written.items()}, "/unused": 0}
    md = mcap_io.read_metadata(path)
    assert md["run"] == meta
    assert float(md["run"]["k1"]) == 0.1 + 0.2 and md["run"]["enable"] == "true"
    assert md["software"]["version"] == mcap_io.__version__
    info = mcap_io.recording_info(path)
    assert info.profile == "ros2" and not info.truncated and info.metadata_names == ["run",
                                                                                   "software"]
    assert info.topics["/parameter_events"]["type"] == "rcl_interfaces/msg/ParameterEvent"
    assert info.topics["/axis/state"]["count"] == 2000


def test_export_csv_header_is_layout_labels(recording, tmp_path):
    path, written, _ = recording
    out = tmp_path / "state.csv"
    n = mcap_io.export_csv(path, "/axis/state", out)
    lines = out.read_text().splitlines()
    assert n == 2000 and len(lines) == 2001
    assert lines[0] == ",".join(STATE_F)
    first = [float(x) for x in lines[1].split(",")]
    assert first == list(written["/axis/state"][0][2].data)  # exact round trip


def test_read_arrays_rejects_bad_topics(recording):
    path, _, _ = recording
    with pytest.raises(RecordingError, match="'/nope' is not in the recording"):
        mcap_io.read_arrays(path, ["/nope"])
    with pytest.raises(RecordingError, match="rosgraph_msgs/msg/Clock, not"):
        mcap_io.read_arrays(path, ["/clock"])


def test_labels_changing_within_a_topic_is_an_error(tmp_path):
    p = tmp_path / "chg.mcap"
    with mcap_io.RunWriter(p) as w:
        w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
        w.write("/a", serialize_message(f64ma(("k", "t"), [[0, 0]])), 1)
        w.write("/a", serialize_message(f64ma(("k", "x"), [[1, 1]])), 2)
    with pytest.raises(RecordingError, match="fields change"):
        mcap_io.read_arrays(p)


def test_layout_variants(tmp_path):
    """Non-contract layouts: data_offset / wider stride, one dimension, none, bad stride."""
    p = tmp_path / "var.mcap"
    m_off = f64ma(("k", "t"), [[1, 2], [3, 4]], data_offset=1, pad=(99,))
    m_stride = Float64MultiArray()
    m_stride.layout.dim = [MultiArrayDimension(label="samples", size=2, stride=6),
                           MultiArrayDimension(label="a,b", size=2, stride=3)]
    m_stride.data = [1.0, 2.0, -1.0, 3.0, 4.0]
    m_1d = Float64MultiArray()
    m_1d.layout.dim = [MultiArrayDimension(label="x,y,z", size=3, stride=3)]
    m_1d.data = [7.0, 8.0, 9.0]
    m_0d = Float64MultiArray(data=[5.0, 6.0])
    m_bad = Float64MultiArray()
    m_bad.layout.dim = [MultiArrayDimension(label="samples", size=2, stride=4),
                        MultiArrayDimension(label="a,b", size=2, stride=1)]
    m_bad.data = [1.0, 2.0, 3.0, 4.0]
    with mcap_io.RunWriter(p) as w:
        for i, m in enumerate((m_off, m_stride, m_1d, m_0d, m_bad)):
            w.add_topic(f"/m{i}", mcap_io.FLOAT64_MULTIARRAY)
            w.write(f"/m{i}", serialize_message(m), 10 + i)
    got = mcap_io.read_arrays(p, ["/m0", "/m1", "/m2", "/m3"])
    assert got["/m0"].fields == ("k", "t") and got["/m0"].data.tolist() == [[1, 2], [3, 4]]
    assert got["/m1"].data.tolist() == [[1, 2], [3, 4]]
    assert got["/m2"].fields == ("x", "y", "z") and got["/m2"].data.tolist() == [[7, 8, 9]]
    assert got["/m3"].fields == ("data0", "data1") and got["/m3"].data.tolist() == [[5, 6]]
    with pytest.raises(RecordingError, match="stride 1 < width 2"):
        mcap_io.read_arrays(p, ["/m4"])


# ------------------------------------------------------------------------------------------
# writer behaviour
# ------------------------------------------------------------------------------------------

def test_writer_api_errors_and_idempotent_close(tmp_path):
    p = tmp_path / "w.mcap"
    w = mcap_io.RunWriter(p, compression="none")
    w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
    with pytest.raises(RecordingError, match="already registered"):
        w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
    with pytest.raises(RecordingError, match="was not added"):
        w.write("/b", b"\x00\x01\x00\x00", 1)
    with pytest.raises(TypeError):
        w.add_metadata("run", {"k1": 0.5})
    with pytest.raises(mcap_io.MessageDefinitionError):
        w.add_topic("/c", "nope_msgs/msg/X")
    with pytest.raises(ValueError):
        w.write("/a", b"\x00\x01\x00\x00", -1)
    assert w.write("/a", serialize_message(f64ma(("k",), [[1]])), 5)
    assert w.close() is True and w.close() is True
    assert w.write("/a", b"\x00\x01\x00\x00", 6) is False and w.dropped == 1
    with pytest.raises(RecordingError, match="closed"):
        w.add_metadata("late", {})
    assert mcap_io.topic_counts(p) == {"/a": 1}
    with pytest.raises(ValueError):
        mcap_io.RunWriter(tmp_path / "x.mcap", compression="bz2")
    with pytest.raises(RecordingError, match="cannot create"):
        mcap_io.RunWriter(tmp_path / "no_dir" / "x.mcap")


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_compressions_round_trip(tmp_path, compression):
    p = tmp_path / f"{compression}.mcap"
    with mcap_io.RunWriter(p, compression=compression, chunk_size=4096) as w:
        w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
        for k in range(300):
            w.write("/a", serialize_message(f64ma(("k", "t"), [[k, k / 2]])), k)
    arr = mcap_io.read_arrays(p)["/a"]
    assert arr.data[:, 0].tolist() == list(range(300))
    assert sum(1 for _ in read_ros2_messages(str(p))) == 300


def test_file_being_written_is_readable_up_to_last_chunk(tmp_path):
    p = tmp_path / "live.mcap"
    w = mcap_io.RunWriter(p, chunk_size=1 << 20, max_chunk_age=0.05)
    w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
    w.add_metadata("run", {"scenario": "live"})
    for k in range(100):
        w.write("/a", serialize_message(f64ma(("k",), [[k]])), k + 1)
    assert w.messages_flushed == 0  # chunk far from full, too young
    time.sleep(0.06)
    w.write("/a", serialize_message(f64ma(("k",), [[100]])), 101)  # age exceeded: flushed
    assert w.messages_flushed == 101 and w.chunks_flushed == 1
    w.write("/a", serialize_message(f64ma(("k",), [[101]])), 102)  # open chunk
    live = mcap_io.read_arrays(p)
    assert live.truncated and live.messages == 101
    assert live["/a"].data[:, 0].tolist() == list(range(101))
    assert mcap_io.read_metadata(p) == {"run": {"scenario": "live"}}
    w.close()
    done = mcap_io.read_arrays(p)
    assert not done.truncated and done["/a"].data.shape == (102, 1)


def test_close_from_handler_inside_write_is_deferred(tmp_path):
    """A signal handler that interrupts write() and calls close(): the write finishes the file."""
    p = tmp_path / "defer.mcap"
    w = mcap_io.RunWriter(p)
    w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
    for k in range(10):
        w.write("/a", serialize_message(f64ma(("k",), [[k]])), k + 1)
    real = w._writer.add_message
    results = []

    def interrupted(*a, **kw):  # what a handler running "inside" add_message does
        results.append(w.close())
        return real(*a, **kw)

    w._writer.add_message = interrupted
    assert w.write("/a", serialize_message(f64ma(("k",), [[10]])), 11) is True
    assert results == [False]  # deferred ...
    assert w.closed and w.finished  # ... and done when the write completed
    info = mcap_io.recording_info(p)
    assert not info.truncated and info.messages == 11


def test_handler_raising_inside_write_leaves_recoverable_file(tmp_path):
    p = tmp_path / "poison.mcap"
    w = mcap_io.RunWriter(p, chunk_size=2048)
    w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
    for k in range(200):
        w.write("/a", serialize_message(f64ma(("k",), [[k]])), k + 1)
    flushed = w.messages_flushed
    assert flushed > 0

    def broken(*a, **kw):
        w.close()
        raise KeyboardInterrupt

    w._writer.add_message = broken
    with pytest.raises(KeyboardInterrupt):
        w.write("/a", serialize_message(f64ma(("k",), [[200]])), 201)
    assert w.closed and not w.finished
    arrays = mcap_io.read_arrays(p)
    assert arrays.truncated and arrays.messages == flushed
    assert arrays["/a"].data[:, 0].tolist() == list(range(flushed))


# ------------------------------------------------------------------------------------------
# killed and signalled writers (subprocesses)
# ------------------------------------------------------------------------------------------

CHILD = textwrap.dedent("""
    import math, signal, sys, time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from axis_tools import mcap_io

    mode, path = sys.argv[1], sys.argv[2]
    fields = ("k", "t", "y", "v", "P1", "P2", "u", "z1", "z2", "z3")

    def msg(k):
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label="samples", size=1, stride=len(fields)),
                        MultiArrayDimension(label=",".join(fields), size=len(fields),
                                            stride=len(fields))]
        m.data = [float(k), k * 5e-4] + [math.sin(k + j) for j in range(len(fields) - 2)]
        return serialize_message(m)

    w = mcap_io.RunWriter(path)
    w.add_topic("/axis/a", mcap_io.FLOAT64_MULTIARRAY)
    w.add_topic("/axis/b", mcap_io.FLOAT64_MULTIARRAY)
    w.add_metadata("run", {"mode": mode})
    stop = []
    if mode == "term":
        def handler(signum, frame):
            stop.append(w.close())  # the recorder's pattern: close, then leave the loop
        signal.signal(signal.SIGTERM, handler)
    cache = [msg(k) for k in range(64)]
    print("READY", flush=True)
    k = 0
    chunks = 0
    while not stop:
        ts = 1_000_000_000 + k * 500_000
        w.write("/axis/a", cache[k % 64] if mode == "term" else msg(k), ts)
        w.write("/axis/b", cache[(k + 1) % 64], ts)
        k += 1
        if w.chunks_flushed != chunks:
            chunks = w.chunks_flushed
            print("FLUSHED", chunks, w.messages_flushed, flush=True)
    print("CLOSED", stop[0], w.closed, w.finished, w.messages_written, w.dropped, flush=True)
""")


def start_child(tmp_path, mode):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    path = tmp_path / f"{mode}.mcap"
    proc = subprocess.Popen([sys.executable, str(script), mode, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env())
    watchdog = threading.Timer(120, proc.kill)  # a stalled child cannot hang the test run
    watchdog.daemon = True
    watchdog.start()
    assert proc.stdout.readline().strip() == "READY", proc.stderr.read()
    return proc, path


def test_sigkill_mid_write_recovers_every_flushed_chunk(tmp_path):
    proc, path = start_child(tmp_path, "kill")
    last = (0, 0)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            if line.startswith("FLUSHED"):
                _, c, n = line.split()
                last = (int(c), int(n))
                if last[1] >= 20000 and last[0] >= 5:
                    break
        assert last[1] >= 20000, last
        assert proc.poll() is None  # still writing
        os.kill(proc.pid, signal.SIGKILL)
        rest = proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    for line in rest.splitlines():  # flushes reported after we stopped reading
        if line.startswith("FLUSHED"):
            _, c, n = line.split()
            last = (int(c), int(n))
    arrays = mcap_io.read_arrays(path)
    assert arrays.truncated
    assert "without a footer" in arrays.problem or "cut inside" in arrays.problem
    assert arrays.messages >= last[1]
    a, b = arrays["/axis/a"], arrays["/axis/b"]
    assert len(a.data) + len(b.data) == arrays.messages
    # every recovered row is the one written, in order, with nothing missing before the cut
    k = np.arange(len(a.data))
    assert np.array_equal(a.data[:, 0], k)
    assert np.array_equal(a.data[:, 2], np.sin(k))
    assert a.fields[:2] == ("k", "t")
    assert mcap_io.read_metadata(path) == {"run": {"mode": "kill"}}
    assert mcap_io.topic_counts(path) == {"/axis/a": len(a.data), "/axis/b": len(b.data)}
    info = mcap_io.recording_info(path)
    assert info.truncated and info.chunks >= last[0]


def test_close_from_sigterm_handler_finishes_the_file(tmp_path):
    proc, path = start_child(tmp_path, "term")
    try:
        while True:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            if line.startswith("FLUSHED") and int(line.split()[1]) >= 3:
                break
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    closed = [ln for ln in out.splitlines() if ln.startswith("CLOSED")]
    assert closed, out
    _, returned, is_closed, finished, written, dropped = closed[0].split()
    assert is_closed == "True" and finished == "True"
    # the file has its summary and footer: mcap's seeking reader uses them
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == int(written)
    info = mcap_io.recording_info(path)
    assert not info.truncated and info.messages == int(written)
    assert sum(1 for _ in read_ros2_messages(str(path))) == int(written)


# ------------------------------------------------------------------------------------------
# bad inputs
# ------------------------------------------------------------------------------------------

@pytest.fixture
def small_file(tmp_path):
    p = tmp_path / "small.mcap"
    with mcap_io.RunWriter(p, chunk_size=2048) as w:
        w.add_topic("/a", mcap_io.FLOAT64_MULTIARRAY)
        w.add_metadata("run", {"x": "1"})
        for k in range(500):
            w.write("/a", serialize_message(f64ma(("k", "t"), [[k, k * 0.5]])), k + 1)
    return p


@pytest.mark.parametrize("reader", [mcap_io.read_arrays, mcap_io.read_metadata,
                                    mcap_io.topic_counts, mcap_io.recording_info])
def test_bad_files_raise_recording_error(tmp_path, reader):
    missing = tmp_path / "missing.mcap"
    with pytest.raises(RecordingError, match=r"missing\.mcap' does not exist"):
        reader(missing)
    text = tmp_path / "notes.txt"
    text.write_text("scenario: step\nthis is not a recording\n")
    with pytest.raises(RecordingError, match=r"notes\.txt' is not an MCAP file"):
        reader(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match=r"empty\.mcap' is empty \(0 bytes\)"):
        reader(empty)
    short = tmp_path / "short.mcap"
    short.write_bytes(mcap_io.MCAP_MAGIC[:5])
    with pytest.raises(RecordingError, match="cut inside the MCAP magic"):
        reader(short)
    with pytest.raises(RecordingError, match="is a directory"):
        reader(tmp_path)


def test_cut_files_read_every_complete_chunk(small_file, tmp_path):
    data = small_file.read_bytes()
    full = mcap_io.read_arrays(small_file)
    assert not full.truncated and full.messages == 500
    prev = -1
    seen_partial = False
    for frac in (0.05, 0.2, 0.5, 0.8, 0.95):
        cut = tmp_path / f"cut_{frac}.mcap"
        cut.write_bytes(data[:int(len(data) * frac)])
        arr = mcap_io.read_arrays(cut)
        assert arr.truncated and arr.problem
        rows = arr["/a"].data[:, 0].tolist() if "/a" in arr else []
        assert rows == list(range(len(rows)))  # a prefix of what was written
        assert len(rows) >= prev
        prev = len(rows)
        seen_partial |= 0 < len(rows) < 500
    assert seen_partial
    for cut_bytes in (1, 5, 8, 20):  # in the closing magic / footer: all data still there
        cut = tmp_path / f"tail_{cut_bytes}.mcap"
        cut.write_bytes(data[:-cut_bytes])
        arr = mcap_io.read_arrays(cut)
        assert arr.truncated and arr["/a"].data.shape == (500, 2)
        assert mcap_io.topic_counts(cut) == mcap_io.topic_counts(small_file) == {"/a": 500}
        assert mcap_io.read_metadata(cut) == {"run": {"x": "1"}}


def test_corrupt_chunk_is_reported(small_file, tmp_path):
    import struct
    data = bytearray(small_file.read_bytes())
    pos = 8
    while True:  # find the first Chunk record (opcode 0x06)
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            break
        pos += 9 + ln
    data[pos + 9 + ln - 10] ^= 0xFF  # a byte in the chunk's compressed records
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"corrupt\.mcap' is corrupt: .*chunk at byte"):
        mcap_io.read_arrays(bad)
