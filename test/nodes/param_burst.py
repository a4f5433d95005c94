#!/usr/bin/env python3
"""Test node: a burst of parameter sets, real ``SetParameters`` service calls at a fixed rate.

What ``ros2 param set`` sends (``rclpy.parameter_client.AsyncParameterClient``), from one client
node: ``--count`` calls at ``--rate`` Hz, the values of ``--values`` taken in turn (YAML rules, as
``ros2 param set`` reads them), each call sent on its own schedule whether or not the last one
was answered. Waits for the node to answer first (an empty ``get_parameters``, then a set of
the first value until it is answered), prints
``BURSTING`` when the first call goes out and ``DONE <json>`` at the end: calls sent, answered,
successful, the first refusal's reason and the answer latencies (median, max) in ms.

``--go-file PATH``: after the node first answers, wait until PATH exists before the burst
(the client joins the graph before a run starts, then bursts into the run).

Usage: ``param_burst.py NODE NAME --values 313,314 [--rate 100] [--count 1000]
[--start-after S] [--go-file PATH] [--timeout 10]``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import yaml


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("node")
    ap.add_argument("name")
    ap.add_argument("--values", required=True, help="comma-separated, used in turn")
    ap.add_argument("--rate", type=float, default=100.0, help="calls per second")
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--start-after", type=float, default=0.0,
                    help="seconds after the node first answers")
    ap.add_argument("--go-file", default="", help="wait for this file before the burst")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the node")
    args = ap.parse_args(argv)
    from pathlib import Path

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from axis_runtime.param_cli import answer, wait_until_answering

    values = [yaml.safe_load(v) for v in args.values.split(",")]
    rclpy.init()
    node = rclpy.create_node("param_burst", start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # a deep history: under load this process may take the answers late, in bunches
    qos = QoSProfile(depth=args.count + 10, reliability=ReliabilityPolicy.RELIABLE)
    client = AsyncParameterClient(node, args.node, qos_profile=qos)
    try:
        if not wait_until_answering(client, executor, args.timeout):
            print(f"param_burst: {args.node} does not answer", file=sys.stderr)
            return 2
        # the set service's answers can be lost until it has matched this client: set the
        # first value until one is answered (param.sh's way; not counted)
        answer(lambda: client.set_parameters([Parameter(args.name, value=values[0])]),
               executor, args.timeout, args.node)
        print("ANSWERING", flush=True)
        go_deadline = time.monotonic() + args.timeout
        while args.go_file and not Path(args.go_file).exists():
            if time.monotonic() > go_deadline:
                raise TimeoutError(f"no {args.go_file} within {args.timeout:g} s")
            executor.spin_once(timeout_sec=0.01)
        end_wait = time.monotonic() + args.start_after
        while time.monotonic() < end_wait:
            executor.spin_once(timeout_sec=end_wait - time.monotonic())
        print("BURSTING", flush=True)
        pending, answered_at = [], {}
        t0, period = time.monotonic(), 1.0 / args.rate
        for i in range(args.count):
            due = t0 + i * period
            while (wait := due - time.monotonic()) > 0:
                executor.spin_once(timeout_sec=wait)
            future = client.set_parameters([Parameter(args.name, value=values[i % len(values)])])
            # the answer's time, as the callback sees it (run by this executor, maybe later)
            future.add_done_callback(lambda _f, i=i: answered_at.setdefault(i, time.monotonic()))
            pending.append((time.monotonic(), future))
        deadline = time.monotonic() + args.timeout
        while not all(f.done() for _, f in pending) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        results = [f.result().results[0] for _, f in pending if f.done()]
        latencies = [answered_at[i] - sent for i, (sent, _) in enumerate(pending)
                     if i in answered_at]
        refused = [r.reason for r in results if not r.successful]
        summary = {"sent": len(pending), "answered": len(results),
                   "successful": len(results) - len(refused),
                   "first_refusal": refused[0] if refused else "",
                   "latency_median_ms": 1e3 * statistics.median(latencies) if latencies else None,
                   "latency_max_ms": 1e3 * max(latencies) if latencies else None,
                   "burst_s": time.monotonic() - t0,
                   "unanswered": [i for i, (_, f) in enumerate(pending) if not f.done()][:10]}
        print("DONE " + json.dumps(summary), flush=True)
        return 0 if summary["answered"] == summary["sent"] else 1
    except TimeoutError as exc:
        print(f"param_burst: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
