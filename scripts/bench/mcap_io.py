#!/usr/bin/env python3
"""Benchmark of the run recorder's MCAP writing (axis_runtime.mcap_writer.RunWriter).

Messages are the graph's real ones, encoded once with axis_common.codec (CDR exactly as the
nodes publish it): per 2 kHz sample /axis/state, /axis/reference, /axis/valve_command,
/axis/controller_diagnostics (the AAPPC layout of ppc_controller.registry) and
/axis/sample_clock (5 messages), widths and labels from axis_common.contract.

Measures, for each chunk compression (none / lz4 / zstd):
  * unpaced write throughput [messages/s] and CPU time per message (write() calls only);
  * the median duration of a write() call that closes, compresses and writes a chunk;
  * file size, chunks, messages per chunk and the data time per chunk at 2 kHz
    (= the at-risk window of a SIGKILL: the open chunk);
  * optionally (--paced S) a real-time 2 kHz run of S seconds: wall time between chunk writes.
  * read-back speed of mcap_reader.read_arrays and of the bare iterator (iter_messages).

Usage: scripts/bench.sh mcap_io [--samples 20000] [--paced 2] [--repeat 3]
No DDS and no rclpy are used, so no ROS_DOMAIN_ID is needed.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
for _pkg in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline"):
    _p = os.path.join(_REPO, "src", _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)

from axis_common import contract  # noqa: E402
from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY, RawArray, encode_clock  # noqa: E402
from axis_runtime import mcap_reader, mcap_writer  # noqa: E402
from ppc_controller.registry import diagnostics_contract  # noqa: E402

RATE = 2000.0
STREAMS = (contract.STATE, contract.REFERENCE, contract.COMMAND, diagnostics_contract("aappc"))
CLOCK = contract.qualify(contract.SAMPLE_CLOCK)


def make_messages(n_variants: int = 64) -> dict[str, list[bytes]]:
    rng = np.random.default_rng(1)
    out: dict[str, list[bytes]] = {}
    for c in STREAMS:
        raw = RawArray(c)
        lst = []
        for k in range(n_variants):
            row = rng.normal(size=c.width)
            row[0], row[1] = k, k / RATE
            lst.append(raw.encode(row.tolist()))
        out[c.topic()] = lst
    out[CLOCK] = [encode_clock(int(k * 5e5)) for k in range(n_variants)]
    return out


def new_writer(path: str, compression: str, chunk_size: int, max_age):
    w = mcap_writer.RunWriter(path, compression=compression, chunk_size=chunk_size,
                              max_chunk_age=max_age, fsync_on_close=False)
    for c in STREAMS:
        w.add_topic(c.topic(), FLOAT64_MULTIARRAY)
    w.add_topic(CLOCK, CLOCK_TYPE)
    return w


def unpaced(msgs, compression: str, samples: int, chunk_size: int, tmp: str) -> dict:
    path = os.path.join(tmp, f"bench_{compression}.mcap")
    w = new_writer(path, compression, chunk_size, None)
    topics = list(msgs)
    nv = len(msgs[topics[0]])
    flush_calls = []  # durations of the write() calls that closed a chunk
    chunks = w.chunks_flushed
    t_wall = time.perf_counter()
    t_cpu = time.process_time()
    for k in range(samples):
        ts = 1_000_000_000 + int(k * 1e9 / RATE)
        for tp in topics:
            t0 = time.perf_counter()
            w.write(tp, msgs[tp][k % nv], ts, ts)
            if w.chunks_flushed != chunks:
                flush_calls.append(time.perf_counter() - t0)
                chunks = w.chunks_flushed
    wall = time.perf_counter() - t_wall
    cpu = time.process_time() - t_cpu
    t0 = time.perf_counter()
    w.close()
    close_s = time.perf_counter() - t0
    n = samples * len(topics)
    size = os.path.getsize(path)
    info = mcap_reader.recording_info(path)
    t0 = time.perf_counter()
    arrays = mcap_reader.read_arrays(path)
    read_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    iterated = sum(1 for _ in mcap_reader.iter_messages(path))
    iter_s = time.perf_counter() - t0
    assert iterated == n
    assert sum(len(a.data) for a in arrays.values()) == samples * len(STREAMS)
    per_chunk = n / max(1, info.chunks)
    payload = sum(len(msgs[tp][0]) for tp in topics)
    return dict(compression=compression, msgs=n, wall=wall, cpu=cpu, rate=n / wall,
                us_per_msg=1e6 * cpu / n, chunk_ms=1e3 * statistics.median(flush_calls),
                close_ms=1e3 * close_s,
                size=size, ratio=(n * 31 + samples * payload) / size, chunks=info.chunks,
                msgs_per_chunk=per_chunk, window_s=per_chunk / (len(topics) * RATE),
                read_s=read_s, read_rate=n / read_s, iter_rate=n / iter_s)


def paced(msgs, compression: str, seconds: float, chunk_size: int, tmp: str) -> dict:
    """Real-time 2 kHz: wall time between chunk writes (what a SIGKILL can lose)."""
    path = os.path.join(tmp, f"paced_{compression}.mcap")
    w = new_writer(path, compression, chunk_size, mcap_writer.DEFAULT_MAX_CHUNK_AGE)
    topics = list(msgs)
    nv = len(msgs[topics[0]])
    period = 1.0 / RATE
    flush_times = []
    last_chunks = w.chunks_flushed
    t_start = time.perf_counter()
    n_samples = int(seconds * RATE)
    lag_max = 0.0
    for k in range(n_samples):
        target = t_start + k * period
        while True:
            now = time.perf_counter()
            if now >= target:
                break
            if target - now > 3e-4:
                time.sleep(target - now - 2e-4)
        lag_max = max(lag_max, now - target)
        ts = time.time_ns()
        for tp in topics:
            w.write(tp, msgs[tp][k % nv], ts, ts)
        if w.chunks_flushed != last_chunks:
            last_chunks = w.chunks_flushed
            flush_times.append(time.perf_counter())
    w.close()
    gaps = np.diff([t_start] + flush_times)
    return dict(compression=compression, chunks=len(flush_times),
                gap_mean=float(np.mean(gaps[1:])) if len(gaps) > 1 else float("nan"),
                gap_max=float(np.max(gaps)) if len(gaps) else float("nan"),
                lag_max_ms=1e3 * lag_max)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=20000, help="2 kHz samples per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per option (median shown)")
    ap.add_argument("--chunk-size", type=int, default=mcap_writer.DEFAULT_CHUNK_SIZE)
    ap.add_argument("--paced", type=float, default=0.0, help="seconds of a paced 2 kHz run")
    ap.add_argument("--options", default="none,lz4,zstd")
    args = ap.parse_args()
    msgs = make_messages()
    sizes = {tp: len(v[0]) for tp, v in msgs.items()}
    print(f"CDR sizes per sample [B]: {sizes} (total {sum(sizes.values())} + 5 x 31 record "
          f"overhead); chunk_size {args.chunk_size} B; {os.cpu_count()} CPUs")
    options = args.options.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        results = {o: [] for o in options}
        for _ in range(args.repeat):  # interleaved: the machine is shared and noisy
            for o in options:
                results[o].append(unpaced(msgs, o, args.samples, args.chunk_size, tmp))
        print(f"\n{'comp':5} {'msg/s':>9} {'us/msg':>7} {'chunk ms':>9} {'close ms':>9} "
              f"{'MB':>6} {'ratio':>6} {'chunks':>6} {'msg/chk':>7} {'window s':>8} "
              f"{'read msg/s':>10} {'iter msg/s':>10}")
        for o in options:
            rs = results[o]
            med = {k: statistics.median(r[k] for r in rs) for k in rs[0] if k != "compression"}
            print(f"{o:5} {med['rate']:9.0f} {med['us_per_msg']:7.2f} {med['chunk_ms']:9.2f} "
                  f"{med['close_ms']:9.2f} {med['size'] / 1e6:6.2f} {med['ratio']:6.2f} "
                  f"{med['chunks']:6.0f} {med['msgs_per_chunk']:7.0f} {med['window_s']:8.3f} "
                  f"{med['read_rate']:10.0f} {med['iter_rate']:10.0f}")
        print("(medians of the runs; 2 kHz x 5 topics needs 10000 msg/s; ratio = bytes given "
              "/ file size; window = data time in one chunk at 2 kHz)")
        if args.paced > 0:
            print(f"\npaced 2 kHz, {args.paced} s each:")
            for o in options:
                r = paced(msgs, o, args.paced, args.chunk_size, tmp)
                print(f"{o:5} chunks {r['chunks']:4d}  mean gap {r['gap_mean']:.3f} s  "
                      f"max gap {r['gap_max']:.3f} s  (pacing lag max {r['lag_max_ms']:.1f} ms)")


if __name__ == "__main__":
    main()
