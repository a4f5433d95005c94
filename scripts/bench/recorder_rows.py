#!/usr/bin/env python3
"""CPU per sample of the recorder's write path (split_rows), without DDS: old vs new.

The recorder gets per 2 kHz sample 1/50 of a ``plant_log`` block (50 rows), 1/10 of a
``reference`` and of a ``controller_diagnostics`` block (10 rows each, the AAPPC layout) and
1/10 of a ``sample_clock``, and writes every row as a message of its own, the ``plant_log``
rows also as ``state`` messages: 4.1 messages per sample. Three ways of writing the same
messages (the files are compared: equal bytes, or the script fails):

``library``  one message at a time: ``codec.RowSplitter`` rows, ``RawArray.encode`` states,
             mcap's Python ``Writer.add_message`` per message (the recorder before issue 10
             item 4);
``per-row``  the same calls through ``RunWriter.write`` (its own record building);
``queued``   what the recorder does now: ``recorder_rows.RowQueue``, the messages of one
             drain (``--drain`` received messages; at ~3000 samples/s a 10 ms drain takes
             ~10) queued, then written with one ``RunWriter.write_records`` (numpy).

Usage: scripts/bench.sh recorder_rows [--samples 40000] [--repeat 5] [--drain 10]
[--compression zstd]. No DDS, no rclpy.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np

_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
for _pkg in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline"):
    sys.path.insert(0, os.path.join(_REPO, "src", _pkg))

from mcap.writer import CompressionType, IndexType, Writer  # noqa: E402

from axis_common import contract  # noqa: E402
from axis_common.codec import (CLOCK_TYPE, FLOAT64_MULTIARRAY, RawArray,  # noqa: E402
                               RowSplitter, encode_clock)
from axis_runtime import mcap_writer  # noqa: E402
from axis_runtime.recorder_rows import RowQueue  # noqa: E402
from ppc_controller.registry import diagnostics_contract  # noqa: E402

RUN = "bench"
BLOCKS = ((contract.PLANT_LOG, 50), (contract.REFERENCE, 10), (diagnostics_contract("aappc"), 10))
STATE_TOPIC = contract.STATE.topic()
CLOCK = contract.qualify(contract.SAMPLE_CLOCK)
TOPICS = [c.topic() for c, _ in BLOCKS] + [STATE_TOPIC, CLOCK]


def stream(samples: int) -> list[tuple[str, bytes, int]]:
    """(topic, CDR, sample time of row 0 [ns]) in the order the recorder receives them."""
    rng = np.random.default_rng(1)
    out = []
    for k in range(samples):
        ns = int(round(k * 5e-4 * 1e9))
        for c, rows in BLOCKS:
            if k % rows == 0:
                v = rng.normal(size=(rows, c.width))
                v[:, 0] = np.arange(k, k + rows)
                v[:, 1] = v[:, 0] * 5e-4
                out.append((c.topic(), RawArray(c, rows, RUN).encode(v.ravel().tolist()), ns))
        if k % 10 == 0:
            out.append((CLOCK, encode_clock(ns), ns))
    return out


def open_writer(path: str, compression: str) -> mcap_writer.RunWriter:
    w = mcap_writer.RunWriter(path, compression=compression, max_chunk_age=None,
                              fsync_on_close=False)
    for topic in TOPICS:
        w.add_topic(topic, CLOCK_TYPE if topic == CLOCK else FLOAT64_MULTIARRAY, "qos", "hash")
    return w


def one_at_a_time(messages, write) -> None:
    """The recorder's old loop: RowSplitter rows and RawArray states, one write each."""
    splitter, state = RowSplitter(), RawArray(contract.STATE, 1, RUN)
    counts = dict.fromkeys(TOPICS, 0)
    log_topic, width = contract.PLANT_LOG.topic(), contract.STATE.width
    for topic, data, ns in messages:
        if topic == CLOCK:
            write(topic, data, ns, counts[topic])
            counts[topic] += 1
            continue
        for row, one in splitter.split(data):
            t = row[1]
            row_ns = int(round(t * 1e9)) if 0.0 <= t < 1.8e10 else ns
            write(topic, one, row_ns, counts[topic])
            counts[topic] += 1
            if topic == log_topic:
                write(STATE_TOPIC, state.encode(row[:width]), row_ns, counts[STATE_TOPIC])
                counts[STATE_TOPIC] += 1


def run_library(messages, path: str, compression: str) -> float:
    w = open_writer(path, compression)  # only for the same header, schemas and channels
    w.close()
    ids = {t: i + 1 for i, t in enumerate(TOPICS)}
    with open(path + ".lib", "wb") as f:
        lib = Writer(f, chunk_size=w.chunk_size, compression=CompressionType[compression.upper()],
                     index_types=IndexType.ALL)
        lib.start(profile="ros2", library=mcap_writer.LIBRARY)
        schemas: dict[str, int] = {}
        for topic in TOPICS:
            type_name, qos, digest = w.channel_info(topic)
            if type_name not in schemas:
                schemas[type_name] = lib.register_schema(
                    type_name, "ros2msg", mcap_writer.ros2msg_schema(type_name).encode())
            lib.register_channel(topic, "cdr", schemas[type_name],
                                 {"offered_qos_profiles": qos, "topic_type_hash": digest})
        t0 = time.process_time()
        one_at_a_time(messages, lambda tp, d, ns, n: lib.add_message(ids[tp], ns, d, ns, n))
        lib.finish()
        return time.process_time() - t0


def run_per_row(messages, path: str, compression: str) -> float:
    w = open_writer(path, compression)
    t0 = time.process_time()
    one_at_a_time(messages, lambda tp, d, ns, n: w.write(tp, d, ns, ns, n))
    w.close()
    return time.process_time() - t0


def run_queued(messages, path: str, compression: str, drain: int) -> float:
    w = open_writer(path, compression)
    queue = RowQueue(w)
    streams = {t: SimpleNamespace(topic=t, count=0) for t in TOPICS}
    view, log_topic = streams[STATE_TOPIC], contract.PLANT_LOG.topic()
    t0 = time.process_time()
    for i, (topic, data, ns) in enumerate(messages):
        s = streams[topic]
        if topic == CLOCK:
            queue.add_one(topic, data, ns, s.count)
            s.count += 1
        else:
            queue.add_block(queue.parse(data, ns), s, view if topic == log_topic else None, RUN)
        if i % drain == drain - 1:
            queue.flush()
    queue.flush()
    w.close()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=40000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--compression", default=mcap_writer.DEFAULT_COMPRESSION)
    ap.add_argument("--drain", type=int, default=10, help="received messages per drain")
    args = ap.parse_args()
    messages = stream(args.samples)
    ways = {"library": run_library, "per-row": run_per_row,
            "queued": lambda m, p, c: run_queued(m, p, c, args.drain)}
    cpu = {name: [] for name in ways}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):  # interleaved: the machine is shared
            for name, run in ways.items():
                cpu[name].append(run(messages, os.path.join(tmp, name + ".mcap"),
                                     args.compression))
        files = {name: open(os.path.join(tmp, name + ".mcap") + (".lib" if name == "library"
                                                                 else ""), "rb").read()
                 for name in ways}
    assert len(set(files.values())) == 1, "the three ways wrote different files"
    n_msgs = args.samples * 4 + args.samples // 10
    print(f"{args.samples} samples, {n_msgs} messages, {args.compression}; the three files are "
          f"byte-identical ({len(files['queued'])} B)")
    print(f"{'way':8} {'CPU us/sample':>14} {'us/message':>11}  (median [min-max] of "
          f"{args.repeat})")
    for name, values in cpu.items():
        per = [1e6 * v / args.samples for v in values]
        print(f"{name:8} {statistics.median(per):8.2f} [{min(per):.1f}-{max(per):.1f}] "
              f"{statistics.median(per) * args.samples / n_msgs:8.2f}")


if __name__ == "__main__":
    main()
