"""Tests of axis_runtime.mcap_writer (and mcap_schema): schemas, QoS, writing, killed writers.

Real files, real mcap / mcap-ros2-support as the independent readers, CDR produced by rclpy's
serialize_message (helpers in mcap_samples.py). Reading back uses axis_runtime.mcap_reader only
where the file is cut (mcap's own readers need the footer).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy.serialization")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402

from axis_runtime import mcap_reader, mcap_schema, mcap_writer  # noqa: E402
from axis_runtime.mcap_writer import RecordingError  # noqa: E402
from mcap_samples import (  # noqa: E402
    F64MA, TYPES, assert_log, assert_param_event, cdr, child_env, clock, decoder, f64ma, log_msg,
    param_event, write_sample_recording)

pytestmark = pytest.mark.unit


def share_msg(type_name):
    return mcap_schema.definition_file(type_name, ".msg").read_text()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_sample_recording(tmp_path_factory.mktemp("rec") / "run.mcap")


# ------------------------------------------------------------------------------------------
# schemas
# ------------------------------------------------------------------------------------------

def test_float64multiarray_schema_text_is_rosbag2s():
    sep = "=" * 80 + "\n"
    expected = (share_msg("std_msgs/msg/Float64MultiArray") + "\n" + sep
                + "MSG: std_msgs/MultiArrayLayout\n" + share_msg("std_msgs/msg/MultiArrayLayout")
                + "\n" + sep + "MSG: std_msgs/MultiArrayDimension\n"
                + share_msg("std_msgs/msg/MultiArrayDimension"))
    assert mcap_writer.ros2msg_schema("std_msgs/msg/Float64MultiArray") == expected
    assert mcap_writer.ros2msg_schema("std_msgs/Float64MultiArray") == expected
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
    text = mcap_writer.ros2msg_schema(type_name)
    lines = text.split("\n")
    msg_lines = [ln[5:] for ln in lines if ln.startswith("MSG: ")]
    assert msg_lines == nested
    for i, ln in enumerate(lines):
        if ln.startswith("MSG: "):
            assert lines[i - 1] == "=" * 80
    assert text.startswith(share_msg(type_name))
    assert mcap_writer.type_hash(type_name).startswith("RIHS01_")


def test_schema_texts_build_decoders_that_match_rclpy():
    samples = {
        "std_msgs/msg/Float64MultiArray": f64ma(("k", "t", "y"), [[1, 0.5, -2.25], [2, 1, 3]]),
        "rosgraph_msgs/msg/Clock": clock(12, 345678),
        "rcl_interfaces/msg/ParameterEvent": param_event(3),
        "rcl_interfaces/msg/Log": log_msg(5),
    }
    for type_name in TYPES:
        dec = decoder(type_name)
        got = dec(cdr(samples[type_name]))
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


def test_a_type_not_installed_gets_its_definition_and_the_hash_rosidl_gives():
    """tf2_msgs/TFMessage (no wheel here) is written with its Jazzy .msg text and the nested
    types' installed texts, and a type hash computed as rosidl does: the same computation
    on an installed type with a nested sequence (DiagnosticArray) gives its installed hash."""
    assert mcap_schema.definition_file("geometry_msgs/msg/TransformStamped").is_file()
    text = mcap_schema.ros2msg_schema("tf2_msgs/msg/TFMessage")
    assert text.startswith("geometry_msgs/TransformStamped[] transforms\n")
    assert "MSG: geometry_msgs/TransformStamped\n" in text and "MSG: std_msgs/Header\n" in text
    assert mcap_schema.described_type_hash(
        "diagnostic_msgs/msg/DiagnosticArray",
        (("header", 1, "std_msgs/msg/Header"),
         ("status", 145, "diagnostic_msgs/msg/DiagnosticStatus"))) == \
        mcap_schema.type_hash("diagnostic_msgs/msg/DiagnosticArray")
    tf_hash = mcap_schema.type_hash("tf2_msgs/msg/TFMessage")
    assert tf_hash.startswith("RIHS01_") and len(tf_hash) == 7 + 64
    assert tf_hash != mcap_schema.type_hash("geometry_msgs/msg/TransformStamped")


def test_missing_definition_names_the_type():
    with pytest.raises(mcap_writer.MessageDefinitionError, match="nope_msgs/msg/Nothing"):
        mcap_writer.ros2msg_schema("nope_msgs/msg/Nothing")
    with pytest.raises(mcap_writer.MessageDefinitionError, match="not of the form"):
        mcap_writer.ros2msg_schema("Float64MultiArray")


def test_qos_yaml_is_rosbag2_format():
    text = mcap_writer.qos_profiles_yaml(depth=7)
    assert not text.endswith("\n")
    prof = yaml.safe_load(text)
    assert prof == [{"history": "keep_last", "depth": 7, "reliability": "reliable",
                     "durability": "volatile",
                     "deadline": {"sec": 9223372036, "nsec": 854775807},
                     "lifespan": {"sec": 9223372036, "nsec": 854775807},
                     "liveliness": "automatic",
                     "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                     "avoid_ros_namespace_conventions": False}]
    assert len(yaml.safe_load(mcap_writer.qos_profiles_yaml(count=2))) == 2
    with pytest.raises(ValueError):
        mcap_writer.qos_profiles_yaml(reliability="sometimes")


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
    assert got["/clock"][0].schema.data.decode() == mcap_writer.ros2msg_schema(
        "rosgraph_msgs/msg/Clock")


def test_file_layout_profile_channels_summary(recording):
    path, written, _ = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert header.library.startswith(f"axis_runtime.mcap_writer/{mcap_writer.__version__}")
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


# ------------------------------------------------------------------------------------------
# writer behaviour
# ------------------------------------------------------------------------------------------

def test_writer_api_errors_and_idempotent_close(tmp_path):
    p = tmp_path / "w.mcap"
    w = mcap_writer.RunWriter(p, compression="none")
    w.add_topic("/a", F64MA)
    with pytest.raises(RecordingError, match="already registered"):
        w.add_topic("/a", F64MA)
    with pytest.raises(RecordingError, match="was not added"):
        w.write("/b", b"\x00\x01\x00\x00", 1)
    with pytest.raises(TypeError):
        w.add_metadata("run", {"k1": 0.5})
    with pytest.raises(mcap_writer.MessageDefinitionError):
        w.add_topic("/c", "nope_msgs/msg/X")
    with pytest.raises(ValueError):
        w.write("/a", b"\x00\x01\x00\x00", -1)
    assert w.write("/a", cdr(f64ma(("k",), [[1]])), 5)
    assert w.close() is True and w.close() is True
    assert w.write("/a", b"\x00\x01\x00\x00", 6) is False and w.dropped == 1
    with pytest.raises(RecordingError, match="closed"):
        w.add_metadata("late", {})
    assert mcap_reader.topic_counts(p) == {"/a": 1}
    with pytest.raises(ValueError):
        mcap_writer.RunWriter(tmp_path / "x.mcap", compression="bz2")
    with pytest.raises(RecordingError, match="cannot create"):
        mcap_writer.RunWriter(tmp_path / "no_dir" / "x.mcap")


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_compressions_round_trip(tmp_path, compression):
    p = tmp_path / f"{compression}.mcap"
    with mcap_writer.RunWriter(p, compression=compression, chunk_size=4096) as w:
        w.add_topic("/a", F64MA)
        for k in range(300):
            w.write("/a", cdr(f64ma(("k", "t"), [[k, k / 2]])), k)
    arr = mcap_reader.read_arrays(p)["/a"]
    assert arr.data[:, 0].tolist() == list(range(300))
    assert sum(1 for _ in read_ros2_messages(str(p))) == 300


def test_memory_does_not_grow_with_the_chunks_written(tmp_path):
    """The summary's chunk indexes wait on disk, not in memory: 3000 more chunks (12 min of
    recording at 4 chunks a second) grow the traced memory by less than 64 KiB (1.5 MB when
    they were kept as records), and the summary still indexes every chunk."""
    import tracemalloc

    p = tmp_path / "long.mcap"
    w = mcap_writer.RunWriter(p, compression="none", chunk_size=64, max_chunk_age=None)
    w.add_topic("/a", F64MA)
    w.add_topic("/b", F64MA)
    payload = cdr(f64ma(("k", "t"), [[1.0, 2.0]]))

    def chunks(start: int, count: int) -> None:
        for k in range(start, start + count):
            w.write("/a" if k % 2 else "/b", payload, k + 1)

    chunks(0, 500)  # every cache warm
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    chunks(500, 3000)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    w.close()
    assert w.chunks_flushed >= 3000
    assert grown < 64 * 1024, grown
    with open(p, "rb") as f:
        summary = make_reader(f).get_summary()
    assert len(summary.chunk_indexes) == w.chunks_flushed
    assert summary.statistics.message_count == 3500
    assert [c.chunk_start_offset for c in summary.chunk_indexes] == sorted(
        c.chunk_start_offset for c in summary.chunk_indexes)


def test_file_being_written_is_readable_up_to_last_chunk(tmp_path):
    p = tmp_path / "live.mcap"
    w = mcap_writer.RunWriter(p, chunk_size=1 << 20, max_chunk_age=0.05)
    w.add_topic("/a", F64MA)
    w.add_metadata("run", {"scenario": "live"})
    for k in range(100):
        w.write("/a", cdr(f64ma(("k",), [[k]])), k + 1)
    assert w.messages_flushed == 0  # chunk far from full, too young
    time.sleep(0.06)
    w.write("/a", cdr(f64ma(("k",), [[100]])), 101)  # age exceeded: flushed
    assert w.messages_flushed == 101 and w.chunks_flushed == 1
    w.write("/a", cdr(f64ma(("k",), [[101]])), 102)  # open chunk
    live = mcap_reader.read_arrays(p)
    assert live.truncated and live.messages == 101
    assert live["/a"].data[:, 0].tolist() == list(range(101))
    assert mcap_reader.read_metadata(p) == {"run": {"scenario": "live"}}
    w.close()
    done = mcap_reader.read_arrays(p)
    assert not done.truncated and done["/a"].data.shape == (102, 1)


def test_close_from_handler_inside_write_is_deferred(tmp_path):
    """A signal handler that interrupts write() and calls close(): the write finishes the file."""
    p = tmp_path / "defer.mcap"
    w = mcap_writer.RunWriter(p)
    w.add_topic("/a", F64MA)
    for k in range(10):
        w.write("/a", cdr(f64ma(("k",), [[k]])), k + 1)
    real = w._writer.add_message
    results = []

    def interrupted(*a, **kw):  # what a handler running "inside" add_message does
        results.append(w.close())
        return real(*a, **kw)

    w._writer.add_message = interrupted
    assert w.write("/a", cdr(f64ma(("k",), [[10]])), 11) is True
    assert results == [False]  # deferred ...
    assert w.closed and w.finished  # ... and done when the write completed
    info = mcap_reader.recording_info(p)
    assert not info.truncated and info.messages == 11


def test_handler_raising_inside_write_leaves_recoverable_file(tmp_path):
    p = tmp_path / "poison.mcap"
    w = mcap_writer.RunWriter(p, chunk_size=2048)
    w.add_topic("/a", F64MA)
    for k in range(200):
        w.write("/a", cdr(f64ma(("k",), [[k]])), k + 1)
    flushed = w.messages_flushed
    assert flushed > 0

    def broken(*a, **kw):
        w.close()
        raise KeyboardInterrupt

    w._writer.add_message = broken
    with pytest.raises(KeyboardInterrupt):
        w.write("/a", cdr(f64ma(("k",), [[200]])), 201)
    assert w.closed and not w.finished
    arrays = mcap_reader.read_arrays(p)
    assert arrays.truncated and arrays.messages == flushed
    assert arrays["/a"].data[:, 0].tolist() == list(range(flushed))


# ------------------------------------------------------------------------------------------
# killed and signalled writers (subprocesses)
# ------------------------------------------------------------------------------------------

CHILD = textwrap.dedent("""
    import math, signal, sys, time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from axis_runtime import mcap_writer

    mode, path = sys.argv[1], sys.argv[2]
    fields = ("k", "t", "y", "v", "P1", "P2", "u", "z1", "z2", "z3")

    def msg(k):
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label="samples", size=1, stride=len(fields)),
                        MultiArrayDimension(label=",".join(fields), size=len(fields),
                                            stride=len(fields))]
        m.data = [float(k), k * 5e-4] + [math.sin(k + j) for j in range(len(fields) - 2)]
        return serialize_message(m)

    w = mcap_writer.RunWriter(path)
    w.add_topic("/axis/a", mcap_writer.FLOAT64_MULTIARRAY)
    w.add_topic("/axis/b", mcap_writer.FLOAT64_MULTIARRAY)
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


@pytest.mark.graph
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
    arrays = mcap_reader.read_arrays(path)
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
    assert mcap_reader.read_metadata(path) == {"run": {"mode": "kill"}}
    assert mcap_reader.topic_counts(path) == {"/axis/a": len(a.data), "/axis/b": len(b.data)}
    info = mcap_reader.recording_info(path)
    assert info.truncated and info.chunks >= last[0]


@pytest.mark.graph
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
    info = mcap_reader.recording_info(path)
    assert not info.truncated and info.messages == int(written)
    assert sum(1 for _ in read_ros2_messages(str(path))) == int(written)
