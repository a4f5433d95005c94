"""The recorder's bulk write path against the mcap library, message for message and byte for byte.

:class:`axis_runtime.mcap_chunks.ChunkedWriter` must write exactly the file mcap's own Python
``Writer`` writes (same settings) for the same calls, also when whole blocks of records go in
at once and a chunk fills in the middle of a block; :class:`axis_runtime.recorder_rows.RowQueue`
must write exactly what the recorder wrote before it: one mcap ``add_message`` per row of
:class:`axis_common.codec.RowSplitter` and per state of :class:`axis_common.codec.RawArray`,
stamped with the row's ``t``. The files are then read by mcap's reader, mcap-ros2-support and
our reader. And the plant node's plant_log rows with sensors on: the rebuilt state is what
it published (measured), the true state beside it. No DDS; a few seconds.
"""
from __future__ import annotations

import io
import random
import struct
from types import SimpleNamespace

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from axis_common.codec import CodecError, RawArray, RowSplitter, encode_array, encode_clock
from axis_common.contract import PLANT_LOG, REFERENCE, SAMPLE_CLOCK, STATE, qualify
from axis_runtime import mcap_reader, mcap_writer
from axis_runtime.mcap_chunks import ChunkedWriter
from axis_runtime.mcap_rows import RowPart, RowRecords
from axis_runtime.recorder_rows import RowQueue

pytest.importorskip("rclpy.serialization")
from mcap_ros2.reader import read_ros2_messages  # noqa: E402

pytestmark = pytest.mark.unit

COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4,
               "zstd": CompressionType.ZSTD}
LOG, REF, STATE_T, CLOCK = (PLANT_LOG.topic(), REFERENCE.topic(), STATE.topic(),
                            qualify(SAMPLE_CLOCK))
TOPICS = (LOG, REF, STATE_T, CLOCK)


def library_writer(stream, chunk_size: int, compression: str) -> Writer:
    """mcap's Writer with RunWriter's settings."""
    return Writer(stream, chunk_size=chunk_size, compression=COMPRESSION[compression],
                  index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                  use_chunking=True, use_statistics=True, use_summary_offsets=True,
                  enable_crcs=True)


# ------------------------------------------------------------------------------------------
# ChunkedWriter == mcap's Writer
# ------------------------------------------------------------------------------------------

def drive(writers, rng: random.Random, steps: int) -> int:
    """The same random sequence of calls on every writer; blocks go to ``add_records`` of a
    ChunkedWriter and as one ``add_message`` per record to mcap's Writer."""
    for w in writers:
        w.start(profile="ros2", library="test")
    sid = [w.register_schema("std_msgs/msg/Float64MultiArray", "ros2msg", b"x" * 300)
           for w in writers][0]
    channels = [[w.register_channel(f"/t{i}", "cdr", sid, {"q": "v"}) for w in writers][0]
                for i in range(3)]
    for w in writers:
        w.add_metadata("run", {"a": "b"})
    seq = dict.fromkeys(range(1, 10), 0)
    messages = 0
    for step in range(steps):
        if rng.random() < 0.4:  # one message
            c, t = rng.choice(channels), rng.randrange(1 << 40)
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 90)))
            for w in writers:
                w.add_message(c, t, data, t + 7, seq[c])
            seq[c] += 1
            messages += 1
        else:  # a block of rows on two channels, interleaved, sequences about to wrap
            n = rng.randrange(1, 70)
            parts = [RowPart(channels[0], b"\x00\x01\x00\x00head", 7),
                     RowPart(channels[1], b"\x00\x01\x00\x00h", 3)]
            values = np.array([[rng.uniform(-1e6, 1e6) for _ in range(7)] for _ in range(n)])
            times = np.array([rng.randrange(1 << 62) for _ in range(n)], np.uint64)
            first = [(1 << 32) - 5 + seq[channels[0]], seq[channels[1]]]
            for w in writers:
                if isinstance(w, ChunkedWriter):
                    w.add_records(*RowRecords(parts).build(values, times, first))
                    continue
                for i in range(n):
                    for p, s in zip(parts, first):
                        data = p.prefix + values[i, :p.width].astype("<f8").tobytes()
                        w.add_message(p.channel, int(times[i]), data, int(times[i]),
                                      (s + i) & 0xFFFFFFFF)
            seq[channels[0]] += n
            seq[channels[1]] += n
            messages += 2 * n
        if rng.random() < 0.03:
            for w in writers:
                w.flush()
        if step == steps // 2:
            for w in writers:
                w.add_metadata("mid", {"x": "y"})
            channels.append([w.register_channel("/late", "cdr", sid, {}) for w in writers][0])
    for w in writers:
        w.finish()
    return messages


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
@pytest.mark.parametrize("chunk_size", [1024, 16384])
def test_chunked_writer_writes_the_bytes_of_mcaps_writer(compression, chunk_size):
    ours, theirs = io.BytesIO(), io.BytesIO()
    messages = drive([ChunkedWriter(ours, chunk_size, compression),
                      library_writer(theirs, chunk_size, compression)],
                     random.Random(chunk_size), 150)
    assert ours.getvalue() == theirs.getvalue()
    ours.seek(0)
    reader = make_reader(ours)
    summary = reader.get_summary()
    assert summary.statistics.message_count == messages
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
    assert sum(1 for _ in reader.iter_messages()) == messages


# ------------------------------------------------------------------------------------------
# RowQueue == the recorder's old loop
# ------------------------------------------------------------------------------------------

def big_endian_block(contract, rows: np.ndarray, run_id: str) -> bytes:
    """A contract block as a big-endian (CDR_BE) writer would send it."""
    body = bytearray(b"\x00\x00\x00\x00")

    def pad(align: int) -> None:
        body.extend(b"\x00" * ((-(len(body) - 4)) % align))

    body += struct.pack(">I", 2)
    dims = ((f"samples@{run_id}", len(rows), rows.size), (contract.label, contract.width,
                                                         contract.width))
    for label, size, stride in dims:
        raw = label.encode() + b"\x00"
        pad(4)
        body += struct.pack(">I", len(raw)) + raw
        pad(4)
        body += struct.pack(">II", size, stride)
    pad(4)
    body += struct.pack(">II", 0, rows.size)
    pad(8)
    return bytes(body) + rows.astype(">f8").tobytes()


def received(rng: np.random.Generator) -> list[tuple[str, bytes, int, str]]:
    """(topic, CDR, stamp of the message, run id) as the recorder would get them: plant_log
    and reference blocks, clocks, and the odd cases."""
    out, k = [], 0
    for i in range(60):
        run = "r1" if i < 40 else "r2"  # the run id changes: another state prefix
        rows = rng.normal(size=(int(rng.integers(4 if i == 7 else 1, 60)), PLANT_LOG.width))
        rows[:, 0] = np.arange(k, k + len(rows))
        rows[:, 1] = rows[:, 0] * 5e-4 + 0.25e-9  # not on whole ns: rounding matters
        if i == 7:
            rows[2, 1], rows[3, 1] = np.nan, -1.0  # stamped with the message's time
        ns = int(round(rows[0, 0] * 5e-4 * 1e9))
        block = big_endian_block(PLANT_LOG, rows, run) if i == 11 else \
            RawArray(PLANT_LOG, len(rows), run).encode(rows.ravel().tolist())
        out.append((LOG, block, ns, run))
        ref = rng.normal(size=(10, REFERENCE.width))
        ref[:, 1] = np.arange(k, k + 10) * 5e-4
        out.append((REF, RawArray(REFERENCE, 10, run).encode(ref.ravel().tolist()), ns, run))
        out.append((CLOCK, encode_clock(ns), ns, run))
        if i == 20:  # not a samples array (no layout): written as it came
            out.append((REF, encode_array((), [1.0, 2.0, 3.0]), ns, run))
        k += len(rows)
    return out


def old_loop(messages, write) -> None:
    """What the recorder did per message before the queue (issue 10 item 4)."""
    splitter, counts = RowSplitter(), dict.fromkeys(TOPICS, 0)

    def one(topic, data, ns):
        write(topic, data, ns, counts[topic] & 0xFFFFFFFF)
        counts[topic] += 1

    for topic, data, ns, run in messages:
        if topic == CLOCK:
            one(topic, data, ns)
            continue
        try:
            rows = splitter.split(data)
        except CodecError:
            one(topic, data, ns)
            continue
        for row, msg in rows:
            t = row[1]
            row_ns = int(round(t * 1e9)) if 0.0 <= t < 1.8e10 else ns
            one(topic, msg, row_ns)
            if topic == LOG:
                one(STATE_T, RawArray(STATE, 1, run).encode(row[:STATE.width]), row_ns)


def new_loop(messages, queue: RowQueue, rng: random.Random) -> None:
    """The recorder's callbacks and drains, a drain ending after a random number of
    messages."""
    streams = {t: SimpleNamespace(topic=t, count=0) for t in TOPICS}
    streams[LOG].count = (1 << 32) - 30  # sequence numbers wrap inside a block
    streams[STATE_T].count = (1 << 32) - 30
    for topic, data, ns, run in messages:
        block = None if topic == CLOCK else queue.parse(data, ns)
        if block is None:
            queue.add_one(topic, data, ns, streams[topic].count)
            streams[topic].count += 1
        else:
            view = streams[STATE_T] if topic == LOG else None
            queue.add_block(block, streams[topic], view, run)
        if rng.random() < 0.3:
            queue.flush()
    queue.flush()


def open_run_writer(path, compression: str) -> mcap_writer.RunWriter:
    w = mcap_writer.RunWriter(path, compression=compression, chunk_size=8192,
                              max_chunk_age=None, fsync_on_close=False)
    for topic in TOPICS:
        w.add_topic(topic, "rosgraph_msgs/msg/Clock" if topic == CLOCK else
                    mcap_writer.FLOAT64_MULTIARRAY, mcap_writer.qos_profiles_yaml(10), "RIHS01_x")
    return w


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_queued_rows_are_the_old_recorders_file_byte_for_byte(tmp_path, compression):
    messages = received(np.random.default_rng(3))
    w = open_run_writer(tmp_path / "new.mcap", compression)
    new_loop(messages, RowQueue(w), random.Random(5))
    first_last = w.time_range()  # the log-time range of the bag's metadata
    w.close()
    # the reference: mcap's own Writer, one add_message per message, as the recorder did
    with open(tmp_path / "old.mcap", "wb") as f:
        lib = library_writer(f, 8192, compression)
        lib.start(profile="ros2", library=mcap_writer.LIBRARY)
        schemas, ids = {}, {}
        for topic in TOPICS:
            type_name, qos, digest = w.channel_info(topic)
            if type_name not in schemas:
                schemas[type_name] = lib.register_schema(
                    type_name, "ros2msg", mcap_writer.ros2msg_schema(type_name).encode())
            ids[topic] = lib.register_channel(topic, "cdr", schemas[type_name],
                                              {"offered_qos_profiles": qos,
                                               "topic_type_hash": digest})
        counts = {LOG: (1 << 32) - 30, STATE_T: (1 << 32) - 30}
        old_loop(messages, lambda topic, data, ns, seq: lib.add_message(
            ids[topic], ns, data, ns, (seq + counts.get(topic, 0)) & 0xFFFFFFFF))
        lib.finish()
    new, old = (tmp_path / "new.mcap").read_bytes(), (tmp_path / "old.mcap").read_bytes()
    assert new == old
    # and the independent readers see every message
    decoded = list(read_ros2_messages(str(tmp_path / "new.mcap")))
    assert first_last == (min(m.log_time_ns for m in decoded), max(m.log_time_ns for m in decoded))
    with open(tmp_path / "new.mcap", "rb") as f:
        assert len(decoded) == make_reader(f).get_summary().statistics.message_count
    arrays = mcap_reader.read_arrays(tmp_path / "new.mcap", [STATE_T, LOG])
    states = arrays[STATE_T].data
    assert np.array_equal(states, arrays[LOG].data[:, :STATE.width], equal_nan=True)
    assert len(states) == sum(1 for m in decoded if m.channel.topic == STATE_T)
    assert sorted(states[:, 0].tolist()) == list(range(len(states)))  # every sample


def test_with_sensors_the_recorded_state_is_what_the_plant_published(tmp_path):
    """Sensors on (1 um encoder, 20 kPa pressure noise): the plant node's plant_log rows (its
    own ``_state``/``_log``/``_flush_log``, on a stand-in for the node, no DDS), rebuilt by the
    recorder's queue into ``state``, are byte for byte the state messages the plant published,
    i.e. what the controller received: ``sensors.measure`` of the true state (a pure function
    of (seed, k, channel)); ``y_true ... P2_true`` are the plant's true state. A live change
    of the noise between publishing state k and logging row k leaves row k as published."""
    import math

    from hydraulic_plant import sensors
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE
    from hydraulic_plant.plant_node import PlantNode

    plant = HydraulicPlant({**PLANT_CORE.preset("default"), "sensor.position_resolution": 1e-6,
                            "sensor.pressure_noise_std": 2e4, "sensor.seed": 5})
    run, published, blocks = "r1", [], []
    node = SimpleNamespace(
        plant=plant, T=plant.sample_time, clock_divider=1 << 30, in_slack=False, slack=[],
        published=0, state_codec=RawArray(STATE, 1, run), _publish_state=published.append,
        _publish_clock_at=lambda k: None, log_rows=[], log_codec=RawArray(PLANT_LOG, 7, run),
        log_block=RawArray(PLANT_LOG, 3, run), log_pub=SimpleNamespace(publish=blocks.append),
        _run_slack=lambda: None, run_identity=SimpleNamespace(id=run),
        sent=(*plant.measured(), 1.0), command_applied=1.0,
        joint_state=SimpleNamespace(every=1 << 30, encode=lambda *values: b""),
        joint_pub=SimpleNamespace(publish=lambda cdr: None))
    n, changed_at, truth, applied = 40, 17, [], []
    vectors = [plant.sensor_vector.copy()]
    for k in range(n):  # as _run_lockstep: state k, (live change), command, row k, step
        PlantNode._state(node, k)
        if k == changed_at:
            plant.update_params({"sensor.pressure_noise_std": 5e4})
            vectors.append(plant.sensor_vector.copy())
        u = plant.guarded(0.3 * math.sin(k / 4.0))
        PlantNode._log(node, k, u)
        truth.append(plant.state)
        applied.append(u)
        plant.advance(u)
    PlantNode._state(node, n)
    truth.append(plant.state)
    PlantNode._flush_log(node, n)  # the last state, u = nan

    w = open_run_writer(tmp_path / "p.mcap", "none")
    queue = RowQueue(w)
    streams = {t: SimpleNamespace(topic=t, count=0) for t in (LOG, STATE_T)}
    for data in blocks:
        queue.add_block(queue.parse(data, 0), streams[LOG], streams[STATE_T], run)
    queue.flush()
    w.close()
    path = tmp_path / "p.mcap"
    assert [bytes(m.data) for m in mcap_reader.iter_messages(path, [STATE_T])] == \
        [bytes(cdr) for cdr in published]
    log = mcap_reader.read_arrays(path, [LOG])[LOG]
    assert log.fields == PLANT_LOG.fields and len(log.data) == n + 1
    col = {f: log.data[:, i] for i, f in enumerate(log.fields)}
    true = np.column_stack([col[f"{f}_true"] for f in ("y", "v", "P1", "P2")])
    measured = np.column_stack([col[f] for f in ("y", "v", "P1", "P2")])
    assert (col["command_applied"] == 1.0).all()  # lockstep, no limit: every step as due
    assert np.array_equal(true, np.array(truth))
    expected = [sensors.measure(vectors[k > changed_at], k, *row) for k, row in enumerate(truth)]
    assert np.array_equal(measured, np.array(expected))
    assert not np.array_equal(measured[:, 0], true[:, 0])  # the encoder rounds
    # row changed_at: published before the change, so not measure() after it
    assert not np.array_equal(sensors.measure(vectors[1], changed_at, *truth[changed_at]),
                              measured[changed_at])
    assert np.array_equal(col["u"][:n], applied) and math.isnan(col["u"][n])


def test_a_closed_writer_drops_the_queue_and_counts_it(tmp_path):
    w = open_run_writer(tmp_path / "c.mcap", "none")
    queue = RowQueue(w)
    stream = SimpleNamespace(topic=REF, count=0)
    rows = np.zeros((10, REFERENCE.width))
    block = queue.parse(RawArray(REFERENCE, 10, "r").encode(rows.ravel().tolist()), 5)
    assert queue.add_block(block, stream) == 0  # t = 0 s: stamped 0 ns
    w.close()
    assert queue.flush() == 10 and queue.pending == 0
    assert w.dropped == 10 and stream.count == 10
