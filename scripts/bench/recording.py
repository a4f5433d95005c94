#!/usr/bin/env python3
"""What recording costs: recorder throughput and CPU, lockstep loop with and without it.

Three measurements, each in fresh processes on this machine (every process with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the machine is shared and noisy, so runs are
interleaved and compared as ratios within one invocation):

``paced``
    ``test/nodes/contract_publisher.py`` publishes the graph's stream at 2 kHz (per sample:
    state, valve command; every 10 samples a 10-row reference batch, a 10-row diagnostics
    batch and the sample clock; plant status every 500; all in /axis) for ``--seconds``; the
    recorder node (in /axis) records it.
    Reported: messages/s recorded, the recorder's CPU share of one core (utime + stime from
    /proc over the publishing interval), messages lost (publication sequence gaps), file size
    per simulated second.
``burst``
    The same stream unpaced (as fast as the publisher can): the rate the recorder sustains,
    and whether anything was lost.
``lockstep``
    A plant-like and a controller-like process on the nodes' transport exchange state k and
    command k in lockstep as fast as they can (plus the graph's batched reference,
    diagnostics and sample clock, all in /axis), with and without the recorder subscribed to
    every topic.
    Reported: samples/s of the loop and the ratio (the requirement: recording costs < 10 %).

``launch`` (``--launch``)
    The real node graph: ``scripts/launch.sh --duration S`` (lockstep) with ``--no-record``,
    with ``--no-record`` plus a subscriber that drops every topic (``null``: what one more
    DDS reader costs), and with the recorder, interleaved; samples/s from launch.sh's summary
    line, messages lost and file size per simulated second from the recording.

Usage::

    scripts/bench.sh recording [--seconds 5] [--samples 10000] [--repeat 2]
                                      [--depth 1000] [--domain 90] [--only paced,burst,lockstep]
                                      [--modes none,null,recorder] [--launch]
                                      [--launch-duration 10] [--recorder-param NAME:=VALUE]

Measured on the project's 2-core VM (shared, noisy; see the report of the recording issue):
2 kHz stream 4600 msg/s recorded with nothing lost, recorder 14-24 % of one core (30-50 us
per message); ~0.55 MB per simulated second on real runs (zstd); lockstep graph
(launch.sh, flat out) 21-31 % fewer samples/s with the recorder -- and as much with a
subscriber that only drops the messages: the cost is one more DDS reader process.
Since the recorder reads the blocks and writes them in bulk (recorder_rows.RowQueue,
read_period 0.05 s; issue 10 item 4): the recorder process uses ~42 us of CPU per lockstep
sample during a launch.sh run, against ~107 us with one mcap add_message per message, in the
same interleaved rounds; a recorder whose callbacks only count (what DDS and the executor
cost, at read_period 0.01 s) uses ~28 us. The write path alone: scripts/bench.sh recorder_rows.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()
ROOT = HERE.parents[2]
SRC = ROOT / "src"
for _pkg in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline"):
    _p = str(SRC / _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)
PUBLISHER = ROOT / "test" / "nodes" / "contract_publisher.py"
T = 5e-4
TICK = os.sysconf("SC_CLK_TCK")
#: Namespace of the benchmark's graph (the recorder records the namespace it runs in).
NAMESPACE = "/axis"


# ------------------------------------------------------------------------------ helpers
def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(SRC / p) for p in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline")]
        + [str(ROOT / "test"), env.get("PYTHONPATH", "")])
    return env


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


RECORDER_ARGS: list = []


def _start_recorder(out: str, env: dict) -> subprocess.Popen:
    rec = subprocess.Popen([sys.executable, "-m", "axis_runtime.recorder_node", "--ros-args",
                            "-r", f"__ns:={NAMESPACE}", "-p", f"output_path:={out}",
                            "-p", "drain_time:=0.3", *RECORDER_ARGS],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in rec.stderr:  # "recording N topics to ..." once subscribed
        if "recording " in line:
            return rec
    raise RuntimeError("recorder did not start")


def _stop(rec: subprocess.Popen, grace_s: float = 5.0) -> None:
    """Wait for the recorder to stop on the plant's finished status; SIGINT it if that status
    was lost (an unpaced burst can lose it, see the output)."""
    try:
        rec.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)


def _counts(path: str) -> dict:
    from axis_runtime.mcap_reader import read_metadata

    return read_metadata(path).get("counts", {})


# ------------------------------------------------------------------------------ paced / burst
def stream(rate: float, samples: int, depth: int, env: dict) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bench.mcap")
        rec = _start_recorder(out, env)
        pub = subprocess.Popen([sys.executable, str(PUBLISHER), "--samples", str(samples),
                                "--rate", str(rate), "--depth", str(depth),
                                "--namespace", NAMESPACE], env=env,
                               stdout=subprocess.PIPE, text=True)
        cpu0 = t0 = None
        result = {}
        for line in pub.stdout:
            if line.startswith("PUBLISHING"):
                cpu0, t0 = _cpu_s(rec.pid), time.perf_counter()
            elif line.startswith("DONE "):
                cpu1, t1 = _cpu_s(rec.pid), time.perf_counter()
                result = json.loads(line[5:])
        pub.wait()
        _stop(rec)
        counts = _counts(out)
        published = sum(result["counts"].values())
        recorded = sum(int(counts.get(t, 0)) for t in result["counts"])
        wall = t1 - t0
        return {"rate": rate or "unpaced", "samples": samples, "wall_s": wall,
                "published": published, "recorded": recorded,
                "lost": int(counts.get("lost_total", 0)),
                "msgs_per_s": recorded / wall, "recorder_cpu_share": (cpu1 - cpu0) / wall,
                "recorder_cpu_us_per_msg": 1e6 * (cpu1 - cpu0) / max(recorded, 1),
                "file_bytes": os.path.getsize(out),
                "bytes_per_sim_s": os.path.getsize(out) / (samples * T)}


# ------------------------------------------------------------------------------ lockstep pair
def _child(role: str, samples: int, depth: int) -> int:
    """A process of the lockstep pair (or the ``null`` subscriber), in :data:`NAMESPACE`, on
    the nodes' transport (``NodeLoop``, bytes encoded by ``axis_common.codec``)."""
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray, encode_clock
    from axis_common.contract import COMMAND, PLANT_STATUS, REFERENCE, SAMPLE_CLOCK, STATE
    from axis_common.transport import NodeLoop, lockstep_qos
    from ppc_controller.registry import diagnostics_contract

    diagnostics = diagnostics_contract("aappc")
    rclpy.init()
    node = Node(f"bench_{role}", namespace=NAMESPACE)
    qos = lockstep_qos(depth)
    loop = NodeLoop(node)
    if role == "null":  # an extra subscriber that only takes and drops (what DDS costs)
        from axis_runtime.recording import default_topics, message_class

        subs = [loop.inbox(message_class(t), topic, lockstep_qos(1000))
                for topic, t in default_topics(NAMESPACE).items()]
        from rclpy.executors import ExternalShutdownException

        print("READY", flush=True)
        idle = 0.0
        try:
            while loop.ok() and idle < 5.0:
                loop.spin_for(0.01)
                n = 0
                for sub in subs:
                    while sub.take() is not None:
                        n += 1
                idle = 0.0 if n else idle + 0.01
        except (ExternalShutdownException, KeyboardInterrupt):  # SIGTERM / SIGINT: done
            pass
    elif role == "controller":
        sub = loop.inbox(Float64MultiArray, STATE.name, qos)
        publish_cmd = node.create_publisher(Float64MultiArray, COMMAND.name, qos).publish
        publish_diag = node.create_publisher(Float64MultiArray, diagnostics.name, qos).publish
        state, cmd, diag = RawArray(STATE), RawArray(COMMAND), RawArray(diagnostics, 10)
        rows = [0.0] * (10 * diagnostics.width)
        while loop.ok():
            buf = loop.take(sub, 5.0)
            values = None if buf is None else state.decode(buf)
            if values is None or values[0] < 0:
                break
            k = values[0]
            publish_cmd(cmd.encode([k, values[1], 0.1]))
            j = int(k) % 10
            rows[j * diagnostics.width] = k
            if j == 9:
                publish_diag(diag.encode(rows))
    else:
        sub = loop.inbox(Float64MultiArray, COMMAND.name, qos)
        st_pub = node.create_publisher(Float64MultiArray, STATE.name, qos)
        publish_state = st_pub.publish
        publish_ref = node.create_publisher(Float64MultiArray, REFERENCE.name, qos).publish
        publish_clock = node.create_publisher(Clock, SAMPLE_CLOCK, qos).publish
        status_pub = node.create_publisher(Float64MultiArray, PLANT_STATUS.name, qos)
        state, ref, cmd = RawArray(STATE), RawArray(REFERENCE, 10), RawArray(COMMAND)
        ref_rows = [0.0] * (10 * REFERENCE.width)
        while st_pub.get_subscription_count() < 1 or sub.publisher_count() < 1:
            loop.wait(0.02)
        time.sleep(0.3)
        warmup = 200
        t_start = cpu = 0.0
        for k in range(warmup + samples):
            if k == warmup:
                print("READY", flush=True)
                t_start, cpu = time.perf_counter(), time.process_time()
            t = k * T
            if k % 10 == 0:
                publish_ref(ref.encode(ref_rows))
                publish_clock(encode_clock(int(round(t * 1e9))))
            publish_state(state.encode([k, t, 0.0, 0.0, 5e6, 4e6, 1.0]))
            while True:
                got = loop.take(sub, 5.0)
                if got is None:
                    print(json.dumps({"error": f"no command for k={k}"}), flush=True)
                    return 1
                values = cmd.decode(got)
                if values is not None and values[0] == k:
                    break
        elapsed = time.perf_counter() - t_start
        print(json.dumps({"samples_per_s": samples / elapsed,
                          "plant_cpu_us": 1e6 * (time.process_time() - cpu) / samples}),
              flush=True)
        values = [0.0] * PLANT_STATUS.width
        values[0], values[PLANT_STATUS.index("finished")] = k, 1.0
        status_pub.publish(RawArray(PLANT_STATUS).encode(values))
        publish_state(state.encode([-1.0, 0, 0, 0, 0, 0, 1.0]))
        time.sleep(0.3)
    loop.close()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def lockstep(samples: int, depth: int, env: dict, mode: str) -> dict:
    """One lockstep run; ``mode``: ``none``, ``null`` (a subscriber that drops everything) or
    ``recorder``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "lockstep.mcap")
        rec = _start_recorder(out, env) if mode == "recorder" else None
        null = None
        if mode == "null":
            null = subprocess.Popen([sys.executable, str(HERE), "--samples", "0", "--role",
                                     "null"], env=env, stdout=subprocess.PIPE, text=True)
            null.stdout.readline()  # READY
        cmd = [sys.executable, str(HERE), "--samples", str(samples), "--depth", str(depth),
               "--role"]
        ctl = subprocess.Popen(cmd + ["controller"], env=env)
        plant = subprocess.Popen(cmd + ["plant"], env=env, stdout=subprocess.PIPE, text=True)
        result: dict = {}
        cpu0 = t0 = None
        for line in plant.stdout:
            if line.startswith("READY") and rec is not None:
                cpu0, t0 = _cpu_s(rec.pid), time.perf_counter()
            elif line.startswith("{"):
                result = json.loads(line)
                if rec is not None:
                    result["recorder_cpu_share"] = (_cpu_s(rec.pid) - cpu0) / (
                        time.perf_counter() - t0)
        plant.wait()
        ctl.wait(timeout=30)
        if rec is not None:
            _stop(rec)
            counts = _counts(out)
            result["recorded"] = int(counts.get("total", 0))
            result["lost"] = int(counts.get("lost_total", 0))
            result["bytes_per_sim_s"] = os.path.getsize(out) / ((samples + 200) * T)
        if null is not None:
            null.terminate()
            null.wait(timeout=30)
        result["mode"] = mode
        return result


# ------------------------------------------------------------------------------ launch.sh
def launch_available() -> bool:
    launch = ROOT / "scripts" / "launch.sh"
    if not launch.exists():
        return False
    try:
        text = subprocess.run([str(launch), "--help"], capture_output=True, text=True,
                              timeout=120).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return "--no-record" in text


def _start_null(env: dict) -> subprocess.Popen:
    null = subprocess.Popen([sys.executable, str(HERE), "--samples", "0", "--role", "null"],
                            env=env, stdout=subprocess.PIPE, text=True)
    null.stdout.readline()  # READY
    time.sleep(1.0)  # discovered before the nodes start
    return null


def launch_run(mode: str, duration: float, env: dict) -> dict:
    """One ``scripts/launch.sh`` run (the real node graph, lockstep); samples/s from its
    ``done: N samples in S s wall`` line. ``mode``: ``none`` (``--no-record``), ``null``
    (``--no-record`` plus a subscriber that drops everything), ``recorder``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        argv = [str(ROOT / "scripts" / "launch.sh"), "--duration", str(duration), "--out", out,
                "--domain-id", env["ROS_DOMAIN_ID"]]
        if mode != "recorder":
            argv.append("--no-record")
        null = _start_null(env) if mode == "null" else None
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=3600)
        finally:
            if null is not None:
                null.terminate()
                null.wait(timeout=30)
        m = re.search(r"done: .*?(\d+) samples in ([\d.]+) s wall", proc.stdout)
        result = {"mode": mode, "rc": proc.returncode,
                  "samples_per_s": int(m.group(1)) / float(m.group(2)) if m else 0.0}
        mcap = os.path.join(out, "run", "run_0.mcap")
        if mode == "recorder" and os.path.exists(mcap):
            counts = _counts(mcap)
            result["lost"] = int(counts.get("lost_total", -1) or 0)
            result["recorded"] = int(counts.get("total", 0) or 0)
            result["bytes_per_sim_s"] = os.path.getsize(mcap) / duration
        return result


def compare(label: str, modes: list, repeat: int, run) -> dict:
    """Interleaved runs of every mode (order reversed every other repetition), paired costs."""
    runs: dict = {m: [] for m in modes}
    for rep in range(repeat):
        for mode in (modes if rep % 2 == 0 else modes[::-1]):
            r = run(mode)
            runs[mode].append(r)
            extra = ""
            if mode == "recorder":
                extra = (f", recorded {r.get('recorded')}, lost {r.get('lost')}"
                         + (f", recorder CPU {100 * r['recorder_cpu_share']:.1f} %"
                            if "recorder_cpu_share" in r else "")
                         + (f", {r['bytes_per_sim_s'] / 1e3:.0f} kB per simulated second"
                            if "bytes_per_sim_s" in r else ""))
            print(f"{label}, {mode:8s}: {r.get('samples_per_s', 0):.0f} samples/s{extra}",
                  flush=True)
    out = {"runs": runs}
    base = runs.get("none")
    for mode in modes:
        if mode == "none" or not base:
            continue
        pairs = [b["samples_per_s"] / a["samples_per_s"] for a, b in zip(base, runs[mode])
                 if a.get("samples_per_s") and b.get("samples_per_s")]
        if not pairs:
            continue
        out[f"cost_{mode}"] = {"paired_ratios": pairs, "median_cost": 1 - statistics.median(pairs)}
        print(f"{label} {mode}: median paired cost {100 * (1 - statistics.median(pairs)):+.1f} %"
              f" (pairs {', '.join(f'{x:.2f}' for x in pairs)})", flush=True)
    return out


# ------------------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="paced run length [s]")
    ap.add_argument("--samples", type=int, default=10000, help="lockstep / burst samples")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--depth", type=int, default=1000, help="publishers' keep_last depth")
    ap.add_argument("--domain", type=int, default=90)
    ap.add_argument("--only", default="paced,burst,lockstep")
    ap.add_argument("--launch", action="store_true",
                    help="also time the real graph: scripts/launch.sh with and without "
                    "--no-record")
    ap.add_argument("--launch-duration", type=float, default=10.0, metavar="S")
    ap.add_argument("--recorder-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra recorder parameter (repeatable), e.g. read_period:=0.02")
    ap.add_argument("--modes", default="none,null,recorder",
                    help="lockstep variants: none, null (a subscriber that drops all), recorder")
    ap.add_argument("--role", choices=("plant", "controller", "null"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role:
        return _child(args.role, args.samples, args.depth)
    env = _env(args.domain)
    for p in args.recorder_param:
        RECORDER_ARGS.extend(["-p", p])
    only = set(args.only.split(","))
    report: dict = {}
    if "paced" in only:
        runs = [stream(2000.0, int(args.seconds / T), args.depth, env) for _ in range(args.repeat)]
        report["paced_2kHz"] = runs
        for r in runs:
            print(f"paced 2 kHz: {r['msgs_per_s']:.0f} msg/s recorded ({r['recorded']}/"
                  f"{r['published']}, lost {r['lost']}), recorder CPU "
                  f"{100 * r['recorder_cpu_share']:.1f} % of a core "
                  f"({r['recorder_cpu_us_per_msg']:.1f} us/msg), "
                  f"{r['bytes_per_sim_s'] / 1e3:.0f} kB per simulated second", flush=True)
    if "burst" in only:
        runs = [stream(0.0, args.samples, args.depth, env) for _ in range(args.repeat)]
        report["burst"] = runs
        for r in runs:
            print(f"burst: {r['msgs_per_s']:.0f} msg/s recorded ({r['recorded']}/"
                  f"{r['published']}, lost {r['lost']}), recorder CPU "
                  f"{100 * r['recorder_cpu_share']:.1f} %", flush=True)
    modes = [m for m in args.modes.split(",") if m]
    if "lockstep" in only:
        report["lockstep"] = compare("lockstep", modes, args.repeat,
                                     lambda mode: lockstep(args.samples, args.depth, env, mode))
    if args.launch:
        if launch_available():
            report["launch"] = compare("launch.sh", modes, args.repeat,
                                       lambda mode: launch_run(mode, args.launch_duration, env))
        else:
            print("launch.sh with --no-record is not available: skipped", flush=True)
    print(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
