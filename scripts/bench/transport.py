#!/usr/bin/env python3
"""Lockstep ping-pong benchmark: the nodes' public transport versus the old lean loop.

Two processes (``ping`` and ``pong``) exchange a 6-double ``Float64MultiArray`` (the
``/axis/state`` layout) over reliable QoS, depth 10, in lockstep: ping publishes sample k, pong
echoes it, ping waits for the echo before sending k+1. Variants, run side by side and
interleaved (the machine is shared and noisy: compare ratios within one run):

Every variant moves serialized bytes (``publish(bytes)``, raw subscriptions), as the nodes do.

``events``
    both sides: :class:`axis_common.transport.NodeLoop` (rclpy's public
    ``rclpy.experimental.EventsExecutor``, one event per ``spin_once``, the node's services
    served by it) -- the transport of the nodes.
``executor``
    both sides: subscription callbacks + ``SingleThreadedExecutor.spin_once``.
``lean``
    both sides: the old hand-made wait-set loop on rclpy's private layer (``LeanWaiter``, the
    nodes' transport up to revision 53d0361, taken from that revision with ``git archive`` into
    a temporary directory: its code is not in today's tree) with the node's services
    (parameter services) in the same wait set.
``lean_bare``
    the lean loop without services (what serving the parameter services costs).
``lean_spin_once``
    lean loop without services plus ``executor.spin_once(timeout_sec=0)`` every 4 samples.
``lean_thread``
    lean loop without services plus a background thread running ``executor.spin()``.

Reported per variant: round trips per second, wall time per round trip (mean, p50, p99, max)
and the CPU time both processes spent per round trip (``time.process_time``, all threads,
Fast DDS's included): on two shared cores the CPU figure is what the other nodes feel.

While each variant runs, this parent process sets a parameter of the pong node through
``AsyncParameterClient.set_parameters`` (what ``ros2 param set`` does) every 50 ms and reports
the service latency (p50, p99, max per run; the summary: per variant over all its runs; the
old test's goal: p50 < 0.5 s). Every process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

Busy-wait check (``--idle-wait S``, default 1 s; 0 leaves it out): one more process with a
:class:`~axis_common.transport.NodeLoop` and two inboxes waits ``S`` seconds in ``take`` on the
empty one, once while the other holds a message and once with nothing pending, and reports
the CPU time of the process (all threads) as a share of the wait: a wait ~1 %, a busy spin
~100 % of a core (the old test's goal: < 50 %, what test_transport.py still asserts).

Usage::

    scripts/bench.sh transport [--samples 4000] [--repeat 2] [--domain 62]
                                      [--variants executor,lean,...] [--no-probe]
                                      [--idle-wait 1.0]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve()
SRC = HERE.parents[2] / "src"
for _pkg in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline"):
    _p = str(SRC / _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)

VARIANTS = ("events", "lean", "executor", "lean_bare", "lean_spin_once", "lean_thread")
sys.path.insert(0, str(HERE.parent))
from baseline_tree import BASELINE_REV, extract  # noqa: E402


def _extract_baseline(rev: str, tmp: Path) -> str:
    """The ``hydraulic_plant`` package of revision ``rev`` (its transport module held the lean
    loop) into ``tmp``; returns the directory to put on ``sys.path``."""
    extract(rev, tmp, "src/hydraulic_plant/hydraulic_plant", prog="bench_transport")
    return str(tmp / "src" / "hydraulic_plant")


WIDTH = 6
WARMUP = 200
PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"


# ------------------------------------------------------------------------------ children
def _child(role: str, variant: str, samples: int, tag: str) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray
    from axis_common.contract import STATE
    from axis_common.transport import NodeLoop, lockstep_qos
    lean = None
    if variant.startswith("lean"):  # the old tree (see --baseline-rev), for comparison only
        sys.path.insert(0, os.environ["BENCH_BASELINE_SRC"])
        from hydraulic_plant import transport as lean  # noqa: F401 - the baseline's package

    rclpy.init()
    node = Node(f"bench_{role}_{tag}")
    node.declare_parameter("gain", 1.0)
    qos = lockstep_qos(10)
    out_topic, in_topic = (PING_TOPIC, PONG_TOPIC) if role == "ping" else (PONG_TOPIC, PING_TOPIC)
    pub = node.create_publisher(Float64MultiArray, out_topic, qos)
    codec = RawArray(STATE, 1)
    values = [0.0, 0.0, 0.01, 0.2, 5e6, 4e6, 1.0]

    def pack(_msg, vals):
        return codec.encode(vals)

    msg = None

    executor = None
    if variant != "events":
        executor = SingleThreadedExecutor()
        executor.add_node(node)
    waiter = None
    thread = None
    loop = None
    if variant == "events":
        loop = NodeLoop(node)
        events_inbox = loop.inbox(Float64MultiArray, in_topic, qos)
        publish = pub.publish

        def receive(timeout_s):
            return loop.take(events_inbox, timeout_s)

        def publisher_count():
            return pub.get_subscription_count()
    elif variant == "executor":
        inbox: list = []
        node.create_subscription(Float64MultiArray, in_topic, lambda m: inbox.append(m), qos,
                                 raw=True)

        def publish(m):
            pub.publish(m)

        def receive(timeout_s):
            deadline = time.monotonic() + timeout_s
            while not inbox:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or not rclpy.ok():
                    return None
                executor.spin_once(timeout_sec=remaining)
            return inbox.pop(0)

        def publisher_count():
            return pub.get_subscription_count()
    else:
        serve = variant == "lean"
        waiter = lean.LeanWaiter(node, serve_services=serve)
        sub = lean.LeanSubscriber(node, Float64MultiArray, in_topic, qos, raw=True,
                                  register=serve)
        waiter.add(sub)
        publish = pub.handle.publish_raw  # what the old nodes did
        count = [0]
        if variant == "lean_spin_once":
            def receive(timeout_s):
                count[0] += 1
                if count[0] % 4 == 0:
                    executor.spin_once(timeout_sec=0.0)
                return waiter.take(sub, timeout_s)
        else:
            def receive(timeout_s):
                return waiter.take(sub, timeout_s)
        if variant == "lean_thread":
            thread = threading.Thread(target=executor.spin, daemon=True)
            thread.start()

        def publisher_count():
            return pub.get_subscription_count()

    # discovery: both directions matched
    t0 = time.monotonic()
    while publisher_count() < 1 and time.monotonic() - t0 < 20.0:
        if waiter is not None:
            waiter.wait(0.01)
        elif loop is not None:
            loop.wait(0.01)
        else:
            executor.spin_once(timeout_sec=0.01)
    status = 0
    if role == "pong":
        served = 0
        timed = 0
        cpu_start = None
        while rclpy.ok():
            got = receive(1.0)
            if got is None:
                if served:
                    break  # ping finished
                continue
            data = codec.decode(got)
            if data[0] < 0:  # stop marker
                break
            if data[0] == WARMUP + 1:
                cpu_start = time.process_time()
            publish(pack(msg, data))
            served += 1
            if cpu_start is not None:
                timed += 1
        if cpu_start is not None and timed:
            cpu = time.process_time() - cpu_start
            print(json.dumps({"pong_cpu_us": 1e6 * cpu / timed}), flush=True)
    else:
        # first contact: resend k = 0 until echoed (the pong may still be matching)
        got = None
        t0 = time.monotonic()
        while got is None and time.monotonic() - t0 < 20.0:
            values[0] = 0.0
            publish(pack(msg, values))
            got = receive(0.05)
        if got is None:
            print(json.dumps({"error": "no echo from pong"}), flush=True)
            status = 1
        else:
            warmup = WARMUP
            times = []
            for k in range(1, warmup + samples + 1):
                values[0] = float(k)
                values[1] = k * 5e-4
                t = time.perf_counter()
                publish(pack(msg, values))
                got = receive(2.0)
                while got is not None and codec.decode(got)[0] != k:  # stale resend of k = 0
                    got = receive(2.0)
                if got is None:
                    print(json.dumps({"error": f"lost echo at k={k}"}), flush=True)
                    status = 1
                    break
                times.append(time.perf_counter() - t)
                if k == warmup:
                    print("READY", flush=True)
                    t_start = time.perf_counter()
                    cpu_start = time.process_time()
            else:
                elapsed = time.perf_counter() - t_start
                cpu = time.process_time() - cpu_start
                rt = sorted(times[warmup:])
                print(json.dumps({
                    "variant": variant, "samples": samples,
                    "round_trips_per_s": samples / elapsed,
                    "mean_us": 1e6 * elapsed / samples,
                    "p50_us": 1e6 * rt[len(rt) // 2],
                    "p99_us": 1e6 * rt[int(0.99 * len(rt))],
                    "max_us": 1e6 * rt[-1],
                    "ping_cpu_us": 1e6 * cpu / samples,
                }), flush=True)
            values[0] = -1.0
            for _ in range(3):
                publish(pack(msg, values))
    if waiter is not None:
        waiter.close()
    if loop is not None:
        loop.close()
    if executor is not None:
        executor.shutdown(timeout_sec=0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    if thread is not None:
        thread.join(timeout=1.0)
    return status


def _idle_child(seconds: float) -> int:
    """The busy-wait check: ``NodeLoop.take`` on an empty inbox, with and without a message
    waiting in another inbox of the same loop; prints the CPU shares as JSON."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray
    from axis_common.contract import STATE
    from axis_common.transport import NodeLoop, lockstep_qos

    rclpy.init()
    node = Node(f"bench_idle_{os.getpid()}")
    qos = lockstep_qos(10)
    pub = node.create_publisher(Float64MultiArray, "/bench/idle_full", qos)
    result: dict = {}
    with NodeLoop(node) as loop:
        empty = loop.inbox(Float64MultiArray, "/bench/idle_empty", qos)
        full = loop.inbox(Float64MultiArray, "/bench/idle_full", qos)
        deadline = time.monotonic() + 20.0
        while (pub.get_subscription_count() < 1 or full.publisher_count() < 1) \
                and time.monotonic() < deadline:
            loop.wait(0.05)
        pub.publish(RawArray(STATE, 1).encode([0.0, 0.0, 0.01, 0.2, 5e6, 4e6, 1.0]))
        while not len(full) and time.monotonic() < deadline:
            loop.wait(0.05)
        if not len(full):
            result["error"] = "the message to hold did not arrive"
        else:
            for case in ("other_inbox_full", "nothing_pending"):
                if case == "nothing_pending":
                    full.take()
                cpu, t0 = time.process_time(), time.monotonic()
                got = loop.take(empty, seconds)
                wall = time.monotonic() - t0
                result[case] = {"cpu_share": (time.process_time() - cpu) / wall,
                                "wall_s": wall, "returned": got is not None}
    node.destroy_node()
    rclpy.try_shutdown()
    print(json.dumps(result), flush=True)
    return 0


def idle_wait(seconds: float, env: dict) -> dict:
    proc = subprocess.run([sys.executable, str(HERE), "--role", "idle", "--idle-wait",
                           repr(seconds)], env=env, capture_output=True, text=True,
                          timeout=60 + 3 * seconds)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else {"error": f"exit {proc.returncode}: "
                                                         f"{proc.stderr.strip()[-300:]}"}


# ------------------------------------------------------------------------------ parent
class _Prober:
    """Sets ``gain`` on the pong node every ``period_s`` and records the service latency."""

    def __init__(self, tag: str) -> None:
        import rclpy
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient

        self.rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        from rclpy.executors import SingleThreadedExecutor

        self.node = Node(f"bench_probe_{tag}")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.client = AsyncParameterClient(self.node, f"/bench_pong_{tag}")
        self.latencies: list[float] = []
        self.failures = 0

    def run(self, stop: threading.Event, period_s: float = 0.05) -> None:
        from rclpy.parameter import Parameter

        while not stop.is_set() and not self.client.wait_for_services(timeout_sec=0.1):
            pass
        value = 1.0
        while not stop.is_set():
            value += 1.0
            t = time.perf_counter()
            future = self.client.set_parameters([Parameter("gain", value=value)])
            self.executor.spin_until_future_complete(future, timeout_sec=1.0)
            if future.done() and future.result().results[0].successful:
                self.latencies.append(time.perf_counter() - t)
            elif not stop.is_set():  # not just the pong exiting under a pending call
                self.failures += 1
            stop.wait(period_s)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def _run_pair(variant: str, samples: int, tag: str, env: dict, probe: bool) -> dict:
    cmd = [sys.executable, str(HERE), "--role"]
    common = ["--variant", variant, "--samples", str(samples), "--tag", tag]
    pong = subprocess.Popen(cmd + ["pong"] + common, env=env, stdout=subprocess.PIPE, text=True)
    ping = subprocess.Popen(cmd + ["ping"] + common, env=env, stdout=subprocess.PIPE, text=True)
    prober = _Prober(tag) if probe and variant != "lean_bare" else None
    stop = threading.Event()
    result: dict = {"variant": variant, "error": "no result"}
    probe_thread = None
    try:
        for line in ping.stdout:
            line = line.strip()
            if line == "READY" and prober is not None:
                probe_thread = threading.Thread(target=prober.run, args=(stop,), daemon=True)
                probe_thread.start()
            elif line.startswith("{"):
                stop.set()  # the pong is about to exit: stop probing it
                result = json.loads(line)
        ping.wait(timeout=60)
    finally:
        stop.set()
        if probe_thread is not None:
            probe_thread.join(timeout=5)
        try:
            pong_out, _ = pong.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong_out, _ = pong.communicate()
    for line in pong_out.splitlines():
        if line.startswith("{") and "mean_us" in result:
            result.update(json.loads(line))
            result["cpu_us"] = result["ping_cpu_us"] + result["pong_cpu_us"]
    if prober is not None:
        lat = sorted(prober.latencies)
        if lat:
            result["param_set_ms_p50"] = 1e3 * statistics.median(lat)
            result["param_set_ms_p99"] = 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))]
            result["param_set_ms_max"] = 1e3 * lat[-1]
        result["param_set_ms"] = [1e3 * x for x in lat]
        result["param_set_count"] = len(lat)
        result["param_set_failures"] = prober.failures
        prober.close()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--domain", type=int, default=62)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--no-probe", action="store_true", help="do not set parameters meanwhile")
    parser.add_argument("--baseline-rev", default=BASELINE_REV, metavar="REV",
                        help=f"git revision of the lean* variants' loop (default {BASELINE_REV})")
    parser.add_argument("--idle-wait", type=float, default=1.0, metavar="S",
                        help="seconds of each busy-wait check wait (0: no check)")
    parser.add_argument("--role", choices=("ping", "pong", "idle"), help=argparse.SUPPRESS)
    parser.add_argument("--variant", choices=VARIANTS, help=argparse.SUPPRESS)
    parser.add_argument("--tag", default="0", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "idle":
        return _idle_child(args.idle_wait)
    if args.role:
        return _child(args.role, args.variant, args.samples, args.tag)

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    env = dict(os.environ)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    tmp = tempfile.TemporaryDirectory(prefix="bench_transport_")
    if any(v.startswith("lean") for v in variants):
        env["BENCH_BASELINE_SRC"] = _extract_baseline(args.baseline_rev, Path(tmp.name))
    env["PYTHONPATH"] = os.pathsep.join(
        [str(SRC / p) for p in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline")]
        + [env.get("PYTHONPATH", "")])
    for v in variants:
        if v not in VARIANTS:
            parser.error(f"unknown variant '{v}' (choose from {', '.join(VARIANTS)})")
    results: dict[str, list[dict]] = {v: [] for v in variants}
    run = 0
    for rep in range(args.repeat):
        for v in variants:
            run += 1
            r = _run_pair(v, args.samples, f"{os.getpid()}_{run}", env, not args.no_probe)
            results[v].append(r)
            print(f"  run {rep + 1} {v:15s} " + (
                f"{r['round_trips_per_s']:8.0f} rt/s {r['mean_us']:7.1f} us/rt "
                f"(p50 {r['p50_us']:.0f}, p99 {r['p99_us']:.0f}, max {r['max_us']:.0f} us) "
                f"CPU {r.get('cpu_us', float('nan')):5.0f} us/rt"
                + (f"  param set p50 {r['param_set_ms_p50']:.2f} ms p99 "
                   f"{r['param_set_ms_p99']:.2f} ms max "
                   f"{r['param_set_ms_max']:.2f} ms ({r['param_set_count']} ok, "
                   f"{r['param_set_failures']} failed)" if "param_set_ms_p50" in r else "")
                if "error" not in r else f"ERROR {r['error']}"), flush=True)
    print(f"\nsummary ({args.samples} lockstep round trips of {WIDTH} doubles, best of "
          f"{args.repeat}; ratio = executor / variant):")
    base = [r["mean_us"] for r in results.get("executor", []) if "mean_us" in r]
    base_cpu = [r["cpu_us"] for r in results.get("executor", []) if "cpu_us" in r]
    for v in variants:
        ok = [r for r in results[v] if "mean_us" in r]
        if not ok:
            print(f"  {v:15s} failed")
            continue
        best = min(ok, key=lambda r: r["mean_us"])
        ratio = f"  x{min(base) / best['mean_us']:.2f}" if base else ""
        cpu = min(r.get("cpu_us", float("inf")) for r in ok)
        cpu_ratio = f" x{min(base_cpu) / cpu:.2f}" if base_cpu else ""
        print(f"  {v:15s} {best['round_trips_per_s']:8.0f} rt/s {best['mean_us']:7.1f} us/rt"
              f"{ratio}   CPU (both processes) {cpu:5.0f} us/rt{cpu_ratio}")
    lat = {v: sorted(x for r in results[v] for x in r.get("param_set_ms", [])) for v in variants}
    if any(lat.values()):
        print("\nparameter service latency while the loop runs (set_parameters every 50 ms, "
              "all runs of a variant; the old test's goal: p50 < 500 ms):")
        for v in variants:
            ms = lat[v]
            failed = sum(r.get("param_set_failures", 0) for r in results[v])
            print(f"  {v:15s} " + (f"p50 {statistics.median(ms):7.2f} ms  p99 "
                                   f"{ms[min(len(ms) - 1, int(0.99 * len(ms)))]:7.2f} ms  max "
                                   f"{ms[-1]:7.2f} ms  ({len(ms)} ok, {failed} failed)"
                                   if ms else "-"))
    if args.idle_wait > 0:
        idle = idle_wait(args.idle_wait, env)
        print(f"\nbusy-wait check: NodeLoop.take on an empty inbox for {args.idle_wait:g} s, "
              f"CPU of the process as a share of the wait (a spin ~100 %; the old test's "
              f"goal: < 50 %):")
        if "error" in idle:
            print(f"  ERROR {idle['error']}")
        for case, label in (("other_inbox_full", "another inbox holds a message"),
                            ("nothing_pending", "nothing pending")):
            if case in idle:
                c = idle[case]
                print(f"  {label:30s} CPU {100 * c['cpu_share']:5.1f} % of {c['wall_s']:.3f} s"
                      + ("  (take returned a message!)" if c["returned"] else ""))
    try:
        import rclpy
        rclpy.try_shutdown()
    except Exception:
        pass
    return 0 if all(any("mean_us" in r for r in results[v]) for v in variants) else 1


if __name__ == "__main__":
    sys.exit(main())
