#!/usr/bin/env python3
"""Test node: receives topics and writes what arrived, in order, with arrival times.

``sample_listener.py --topics /axis/state /clock --out FILE.json [--expect N] [--idle S]``

For a ``Float64MultiArray`` it keeps the values of every message; for a clock topic
(``/clock``, ``.../sample_clock``: a name ending in ``clock``) the clock value in ns. Messages
are taken as bytes and decoded with :mod:`axis_common.codec`. Arrival times are
``time.perf_counter()`` when the message was taken, right after the executor delivered it
(``axis_common.transport.NodeLoop``, one event at a time: no batching). Prints ``READY``
once subscribed; stops after ``--expect`` messages in total, after ``--idle`` seconds without
a message once the first one arrived, or on SIGINT/SIGTERM, and writes
``{"messages": [[topic, arrival_s, value], ...]}``.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--topics", nargs="+", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--expect", type=int, default=0)
    ap.add_argument("--idle", type=float, default=2.0)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import decode_array, decode_clock_ns
    from axis_common.transport import NodeLoop, lockstep_qos

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    node = Node("sample_listener")
    got = []
    with NodeLoop(node) as loop:
        subs = []
        for topic in args.topics:
            kind = Clock if topic.endswith("clock") else Float64MultiArray
            subs.append((topic, kind, loop.inbox(kind, topic, lockstep_qos(1000))))
        print("READY", flush=True)
        t_end = time.monotonic() + args.timeout
        last = None
        while not stop and time.monotonic() < t_end:
            loop.wait(0.05)
            for topic, kind, sub in subs:
                while (raw := sub.take()) is not None:
                    if kind is Clock:
                        value = decode_clock_ns(raw)
                    else:
                        value = decode_array(raw)[1].tolist()
                    got.append([topic, time.perf_counter(), value])
                    last = time.monotonic()
            if args.expect and len(got) >= args.expect:
                break
            if last is not None and time.monotonic() - last > args.idle:
                break
    Path(args.out).write_text(json.dumps({"messages": got}))
    print(f"DONE {len(got)}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
