"""Tests of axis_runtime.mcap_reader: the message iterator, tables, counts, cut and bad files.

Recordings are written with RunWriter from CDR produced by rclpy's serialize_message (helpers
in mcap_samples.py); mcap-ros2-support's decoder is the independent reference for the values.
"""
from __future__ import annotations

import os
import struct
import threading
import time

import numpy as np
import pytest

pytest.importorskip("rclpy.serialization")
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from axis_common import codec  # noqa: E402
from axis_runtime import mcap_reader, mcap_writer  # noqa: E402
from axis_runtime.mcap_reader import RecordingError  # noqa: E402
from mcap_samples import (DIAG_F, F64MA, STATE_F, cdr, decoder, f64ma,  # noqa: E402
                          write_sample_recording, write_small_file)

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_sample_recording(tmp_path_factory.mktemp("rec") / "run.mcap")


@pytest.fixture
def small_file(tmp_path):
    return write_small_file(tmp_path / "small.mcap")


# ------------------------------------------------------------------------------------------
# CDR decoding of Float64MultiArray (axis_common.codec, what read_arrays uses)
# ------------------------------------------------------------------------------------------

def test_codec_decoder_matches_mcap_ros2_on_any_layout():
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
        buf = cdr(msg)
        layout, data = codec.decode_array(buf)
        ref = dec(buf)
        assert layout.dims == tuple((d.label, d.size, d.stride) for d in ref.layout.dim)
        assert layout.data_offset == ref.layout.data_offset
        assert data.tolist() == list(ref.data)
        assert data.tolist() == list(msg.data)


# ------------------------------------------------------------------------------------------
# the message iterator and the summary
# ------------------------------------------------------------------------------------------

def test_iter_messages_yields_every_message_as_written(recording):
    path, written, _ = recording
    stream = mcap_reader.iter_messages(path)
    got: dict = {}
    for m in stream:
        got.setdefault(m.topic, []).append(m)
    assert stream.done
    assert set(got) == set(written)
    for topic, items in written.items():
        assert [(m.log_time, m.publish_time) for m in got[topic]] == \
            [(ts, pub) for ts, pub, _ in items], topic
        # (CDR padding bytes are unspecified: compare sizes and the decoded values)
        assert [len(m.data) for m in got[topic]] == [len(cdr(w)) for _, _, w in items], topic
        if topic.startswith("/axis"):
            assert [codec.decode_array(m.data)[1].tolist() for m in got[topic]] == \
                [list(w.data) for _, _, w in items]
        elif topic == "/clock":
            assert [codec.decode_clock_ns(m.data) for m in got[topic]] == \
                [w.clock.sec * 10**9 + w.clock.nanosec for _, _, w in items]
        assert {m.encoding for m in got[topic]} == {"cdr"}
    assert {m.type_name for m in got["/clock"]} == {"rosgraph_msgs/msg/Clock"}
    assert {m.type_name for m in got["/axis/state"]} == {F64MA}
    assert [m.sequence for m in got["/axis/state"]] == [0] * 2000
    # after the iteration, info is the whole file's summary
    info = stream.info
    full = mcap_reader.recording_info(path)
    assert info == full
    assert not info.truncated and info.messages == sum(len(v) for v in written.values())


def test_iter_messages_filters_topics_and_counts_all(recording):
    path, written, _ = recording
    stream = mcap_reader.iter_messages(path, ["/clock", "/nope"])
    clocks = list(stream)
    assert [m.topic for m in clocks] == ["/clock"] * len(written["/clock"])
    info = stream.info
    assert "/nope" not in info.topics  # a missing topic is simply not met
    assert info.topics["/axis/state"]["count"] == 2000  # every topic is still counted
    only = list(mcap_reader.iter_messages(path, "/rosout"))  # one name as a str
    assert len(only) == len(written["/rosout"])


def test_iter_messages_stops_early_and_fails_at_call_time(recording, tmp_path):
    path, _, _ = recording
    with mcap_reader.iter_messages(path) as stream:
        first = next(stream)
    assert first.topic == "/axis/state" and not stream.done
    with pytest.raises(StopIteration):
        next(stream)
    with pytest.raises(RecordingError, match="does not exist"):
        mcap_reader.iter_messages(tmp_path / "missing.mcap")  # before any next()


def test_recording_info_without_counting_reads_no_chunk(recording):
    path, _, meta = recording
    info = mcap_reader.recording_info(path, count_messages=False)
    assert info.metadata["run"] == meta and info.metadata_names == ["run", "software"]
    assert info.topics["/axis/state"]["type"] == F64MA  # from the summary section
    assert info.topics["/axis/state"]["count"] == 0 and info.messages == 0
    assert info.chunks == mcap_reader.recording_info(path).chunks > 5


def test_read_arrays_values_fields_and_rows(recording):
    path, written, _ = recording
    arrays = mcap_reader.read_arrays(path)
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
    only = mcap_reader.read_arrays(path, ["/axis/state"])
    assert list(only) == ["/axis/state"] and np.array_equal(only["/axis/state"].data, want)


def test_read_arrays_agrees_with_mcap_ros2_decoder(recording):
    path, _, _ = recording
    arrays = mcap_reader.read_arrays(path, ["/axis/diag_packed"])
    rows = []
    for m in read_ros2_messages(str(path), topics=["/axis/diag_packed"]):
        w = m.ros_msg.layout.dim[1].size
        rows += np.asarray(m.ros_msg.data).reshape(-1, w).tolist()
    assert np.array_equal(arrays["/axis/diag_packed"].data, np.array(rows))


def test_counts_info_and_metadata_round_trip(recording):
    path, written, meta = recording
    counts = mcap_reader.topic_counts(path)
    assert counts == {**{t: len(v) for t, v in written.items()}, "/unused": 0}
    md = mcap_reader.read_metadata(path)
    assert md["run"] == meta
    assert float(md["run"]["k1"]) == 0.1 + 0.2 and md["run"]["enable"] == "true"
    assert md["software"]["version"] == mcap_writer.__version__
    info = mcap_reader.recording_info(path)
    assert info.profile == "ros2" and not info.truncated and info.metadata_names == ["run",
                                                                                   "software"]
    assert info.topics["/parameter_events"]["type"] == "rcl_interfaces/msg/ParameterEvent"
    assert info.topics["/axis/state"]["count"] == 2000


def test_export_csv_header_is_layout_labels(recording, tmp_path):
    path, written, _ = recording
    out = tmp_path / "state.csv"
    n = mcap_reader.export_csv(path, "/axis/state", out)
    lines = out.read_text().splitlines()
    assert n == 2000 and len(lines) == 2001
    assert lines[0] == ",".join(STATE_F)
    first = [float(x) for x in lines[1].split(",")]
    assert first == list(written["/axis/state"][0][2].data)  # exact round trip


def test_read_arrays_rejects_bad_topics(recording):
    path, _, _ = recording
    with pytest.raises(RecordingError, match="'/nope' is not in the recording"):
        mcap_reader.read_arrays(path, ["/nope"])
    with pytest.raises(RecordingError, match="rosgraph_msgs/msg/Clock, not"):
        mcap_reader.read_arrays(path, ["/clock"])


def test_labels_changing_within_a_topic_is_an_error(tmp_path):
    p = tmp_path / "chg.mcap"
    with mcap_writer.RunWriter(p) as w:
        w.add_topic("/a", F64MA)
        w.write("/a", cdr(f64ma(("k", "t"), [[0, 0]])), 1)
        w.write("/a", cdr(f64ma(("k", "x"), [[1, 1]])), 2)
    with pytest.raises(RecordingError, match="fields change"):
        mcap_reader.read_arrays(p)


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
    with mcap_writer.RunWriter(p) as w:
        for i, m in enumerate((m_off, m_stride, m_1d, m_0d, m_bad)):
            w.add_topic(f"/m{i}", F64MA)
            w.write(f"/m{i}", cdr(m), 10 + i)
    got = mcap_reader.read_arrays(p, ["/m0", "/m1", "/m2", "/m3"])
    assert got["/m0"].fields == ("k", "t") and got["/m0"].data.tolist() == [[1, 2], [3, 4]]
    assert got["/m1"].data.tolist() == [[1, 2], [3, 4]]
    assert got["/m2"].fields == ("x", "y", "z") and got["/m2"].data.tolist() == [[7, 8, 9]]
    assert got["/m3"].fields == ("data0", "data1") and got["/m3"].data.tolist() == [[5, 6]]
    with pytest.raises(RecordingError, match="stride 1 < width 2"):
        mcap_reader.read_arrays(p, ["/m4"])



# ------------------------------------------------------------------------------------------
# bad inputs
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("reader", [mcap_reader.read_arrays, mcap_reader.read_metadata,
                                    mcap_reader.topic_counts, mcap_reader.recording_info])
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
    short.write_bytes(mcap_reader.MCAP_MAGIC[:5])
    with pytest.raises(RecordingError, match="cut inside the MCAP magic"):
        reader(short)
    with pytest.raises(RecordingError, match="is a directory"):
        reader(tmp_path)


def test_cut_files_read_every_complete_chunk(small_file, tmp_path):
    data = small_file.read_bytes()
    full = mcap_reader.read_arrays(small_file)
    assert not full.truncated and full.messages == 500
    prev = -1
    seen_partial = False
    for frac in (0.05, 0.2, 0.5, 0.8, 0.95):
        cut = tmp_path / f"cut_{frac}.mcap"
        cut.write_bytes(data[:int(len(data) * frac)])
        arr = mcap_reader.read_arrays(cut)
        assert arr.truncated and arr.problem
        rows = arr["/a"].data[:, 0].tolist() if "/a" in arr else []
        assert rows == list(range(len(rows)))  # a prefix of what was written
        assert len(rows) >= prev
        prev = len(rows)
        seen_partial |= 0 < len(rows) < 500
        stream = mcap_reader.iter_messages(cut)
        assert sum(1 for _ in stream) == len(rows) == arr.messages
        info = stream.info
        assert info.truncated and info.problem == arr.problem
        assert info == mcap_reader.recording_info(cut)
    assert seen_partial
    for cut_bytes in (1, 5, 8, 20):  # in the closing magic / footer: all data still there
        cut = tmp_path / f"tail_{cut_bytes}.mcap"
        cut.write_bytes(data[:-cut_bytes])
        arr = mcap_reader.read_arrays(cut)
        assert arr.truncated and arr["/a"].data.shape == (500, 2)
        assert mcap_reader.topic_counts(cut) == mcap_reader.topic_counts(small_file) == {"/a": 500}
        assert mcap_reader.read_metadata(cut) == {"run": {"x": "1"}}


def _chunks(data):
    """(position, length) of every Chunk record (opcode 0x06) of an MCAP file."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            out.append((pos, ln))
        if op == 0x02:  # footer
            break
        pos += 9 + ln
    return out


@pytest.mark.parametrize("where", ["compressed data", "chunk header"])
def test_a_corrupt_chunk_costs_that_chunk_only(small_file, tmp_path, where):
    data = bytearray(small_file.read_bytes())
    chunks = _chunks(data)
    assert len(chunks) > 3
    pos, ln = chunks[1]
    if where == "compressed data":
        for i in range(pos + ln - 40, pos + ln - 10):
            data[i] ^= 0xFF  # bytes in the chunk's compressed records
    else:  # the compression name's length: the chunk record no longer parses
        struct.pack_into("<I", data, pos + 9 + 8 + 8 + 8 + 4, 0xFFFFFF)
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    arr = mcap_reader.read_arrays(bad)
    rows = arr["/a"].data[:, 0].astype(int).tolist()
    lost = sorted(set(range(500)) - set(rows))
    assert arr.corrupt_chunks == 1 and arr.damaged and not arr.truncated
    assert arr.lost_messages == len(lost) > 0 and arr.messages == len(rows) == 500 - len(lost)
    assert lost == list(range(lost[0], lost[0] + len(lost)))  # exactly one chunk's messages
    assert f"at byte {pos}" in arr.corruption and f"{len(lost)} messages lost" in arr.corruption
    stream = mcap_reader.iter_messages(bad)
    assert sum(1 for _ in stream) == len(rows)
    assert stream.info.corrupt_chunks == 1 and stream.info.lost_messages == len(lost)


def test_non_regular_files_are_refused_before_reading(tmp_path):
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)  # opening it would block until a writer comes

    def writer():  # lets a reader that opened the FIFO go on (to fail) instead of hanging
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
                return
            except OSError:  # ENXIO: no reader
                time.sleep(0.2)
    threading.Thread(target=writer, daemon=True).start()
    with pytest.raises(RecordingError, match=r"run\.mcap' is not a regular file \(a FIFO\)"):
        mcap_reader.read_arrays(fifo)
    with pytest.raises(RecordingError, match=r"'/dev/zero' is not a regular file"):
        mcap_reader.iter_messages("/dev/zero")
