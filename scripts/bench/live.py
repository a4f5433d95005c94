#!/usr/bin/env python3
"""What the live bridge costs the lockstep loop: one graph, with and without the bridge.

    scripts/bench.sh live [--duration 10] [--repeats 3] [--variants off,idle,viewed]
                                 [--record] [--domain-id 33] [--json FILE]

(after ``source scripts/env.sh``). Every run is a real ``scripts/launch.sh`` run (reference
generator, controller, plant; ``--no-record`` unless ``--record``; localhost-only discovery;
``--domain-id``), its figures what the plant reports in its last log line (the loop alone,
as in ``scripts/bench.sh lockstep``, whose run helper this script reuses). Variants,
interleaved in ``--repeats`` rounds (the shared machine is noisy: compare within one round):

``off``       no bridge (launch.sh without ``--live``)
``idle``      the bridge (``python -m axis_runtime.live_bridge``, same domain, namespace and Fast
              DDS profile as the graph) is up, no viewer: no subscription exists
``viewed``    the bridge with a WebSocket client (``websockets``, subprotocol
              ``foxglove.sdk.v1``, in this process) subscribed to every channel from before
              the run starts: one more reader on every topic, every message forwarded
``viewed:state``
              the same client subscribed to ``state`` only (a plot of the position)
``viewed:nice0``
              ``viewed`` with the bridge at the graph's priority (``nice:=0``; default 19)
``rt:off``, ``rt:viewed:state``, ``rt:viewed``
              the same in realtime mode (bench_lockstep.py's realtime run: AAC holding r = 0):
              late commands and step period p99 (not run by default)

Printed: x real time, samples/s and CPU per sample (the graph + the bridge + the client)
per variant, median [min-max]; each variant's samples/s over ``off``'s of the same round;
the CPU of the bridge and of the client over the run, the messages the bridge forwarded and
the client received.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lockstep import REALTIME_ARGS, fmt, run_launch  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
ALL = None  # the viewer subscribes to every channel
#: variant -> (launch.sh arguments, bridge, viewer: False or the relative topics it views)
VARIANTS = {"off": ([], False, False), "idle": ([], True, False),
            "viewed:state": ([], True, ("state",)), "viewed": ([], True, ALL),
            "viewed:nice0": ([], ("-p", "nice:=0"), ALL),
            "rt:off": (REALTIME_ARGS, False, False),
            "rt:viewed:state": (REALTIME_ARGS, True, ("state",)),
            "rt:viewed": (REALTIME_ARGS, True, ALL)}
DEFAULT = ("off", "idle", "viewed:state", "viewed", "viewed:nice0")


def fastdds_profile(out: Path) -> Path:
    """The Fast DDS profile the launcher gives its nodes, written to ``out``."""
    from axis_runtime.launch_processes import FASTDDS_PROFILE

    path = out / "fastdds.xml"
    path.write_text(FASTDDS_PROFILE)
    return path


def _cpu_of(pid: int) -> float:
    """utime + stime of a process [s] from /proc (0 if gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class BridgeProcess:
    """The bridge on a free port of 127.0.0.1, logging to ``out/live_bridge.log``."""

    def __init__(self, out: Path, domain: int, ros_args: tuple[str, ...] = ()) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.log_path = out / "live_bridge.log"
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1",
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   FASTRTPS_DEFAULT_PROFILES_FILE=str(fastdds_profile(out)))
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "axis_runtime.live_bridge", "--ros-args", "-p", "port:=0",
                 *ros_args], env=env, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL)
        self.port = int(self.wait_for(r"live view on ws://127\.0\.0\.1:(\d+)").group(1))

    def text(self) -> str:
        return self.log_path.read_text() if self.log_path.exists() else ""

    def wait_for(self, pattern: str, count: int = 1, timeout_s: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = list(re.finditer(pattern, self.text()))
            if len(found) >= count:
                return found[0]
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise SystemExit(f"bench_live: no '{pattern}' from the bridge:\n{self.text()[-2000:]}")

    def cpu(self) -> float:
        return _cpu_of(self.proc.pid)

    def stop(self) -> int:
        """SIGINT; the number of messages it forwarded (from its last log line)."""
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        match = re.search(r"forwarded (\d+) messages", self.text())
        return int(match.group(1)) if match else 0


class Viewer(threading.Thread):
    """A WebSocket client subscribed to the channels of ``topics`` (None: every channel),
    counting message frames."""

    def __init__(self, port: int, topics: tuple[str, ...] | None) -> None:
        super().__init__(daemon=True)
        self.port, self.topics = port, topics
        self.channels: list[dict] = []
        self.frames = 0
        self.error = ""
        self.ready, self.done = threading.Event(), threading.Event()
        self.start()
        if not self.ready.wait(30.0) or self.error:
            raise SystemExit(f"bench_live: viewer: {self.error or 'no advertise in 30 s'}")

    def _subscribe(self, ws) -> None:
        json.loads(ws.recv(timeout=20))  # serverInfo
        channels = json.loads(ws.recv(timeout=20))["channels"]  # advertise
        self.channels = [c for c in channels if self.topics is None
                         or c["topic"].rsplit("/", 1)[-1] in self.topics]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": c["id"], "channelId": c["id"]} for c in self.channels]}))

    def run(self) -> None:
        from websockets.sync.client import connect

        try:
            with connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL],
                         max_size=None) as ws:
                self._subscribe(ws)
                self.ready.set()
                while not self.done.is_set():
                    try:
                        msg = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    self.frames += isinstance(msg, bytes) and msg[:1] == b"\x01"
        except Exception as exc:  # noqa: BLE001 - closed, or the handshake failed
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        finally:
            self.ready.set()

    def stop(self) -> int:
        self.done.set()
        self.join(timeout=5)
        return self.frames


def _self_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_variant(name: str, out: Path, domain: int, duration: float, record: bool) -> dict:
    args, with_bridge, view = VARIANTS[name]
    args = list(args) + ([] if record else ["--no-record"])
    bridge = None
    if with_bridge:
        bridge = BridgeProcess(out / "bridge", domain,
                               () if with_bridge is True else tuple(with_bridge))
    viewer = None
    if view is not False:
        viewer = Viewer(bridge.port, view)
        bridge.wait_for(r"viewed: subscribed to ", count=len(viewer.channels))
    cpu0 = (bridge.cpu() if bridge else 0.0, _self_cpu())
    fields = run_launch(args, out / "run", domain, duration)
    if bridge:
        fields["bridge_cpu"] = bridge.cpu() - cpu0[0]
    if viewer:
        fields["viewer_frames"] = viewer.stop()
        fields["viewer_cpu"] = _self_cpu() - cpu0[1]
    if bridge:
        fields["forwarded"] = bridge.stop()
    return fields


def _cpu_per_sample(r: dict) -> float:
    return 1e6 * (r["cpu"] + r.get("bridge_cpu", 0.0) + r.get("viewer_cpu", 0.0)) / r["samples"]


def report(results: dict[str, list[dict]], duration: float) -> None:
    print(f"\nmedian [min-max] of {max(len(v) for v in results.values())} interleaved rounds, "
          f"{duration:g} s of sample time each (2000 samples/s = 1.0 x real time)")
    print(f"{'variant':13} {'x real time':>22} {'samples/s':>20} {'CPU us/sample':>16} "
          f"{'bridge CPU s':>16} {'client CPU s':>16} {'forwarded':>10} {'received':>10}")
    for name, runs in results.items():
        ok = [r for r in runs if r.get("ok") and r.get("samples")]
        print(f"{name:13} {fmt([r.get('realtime_ratio', 0.0) for r in ok]):>22} "
              f"{fmt([r.get('samples_per_s', 0.0) for r in ok], 0):>20} "
              f"{fmt([_cpu_per_sample(r) for r in ok], 0):>16} "
              f"{fmt([r['bridge_cpu'] for r in ok if 'bridge_cpu' in r], 2):>16} "
              f"{fmt([r['viewer_cpu'] for r in ok if 'viewer_cpu' in r], 2):>16} "
              f"{fmt([r['forwarded'] for r in ok if 'forwarded' in r], 0):>10} "
              f"{fmt([r['viewer_frames'] for r in ok if 'viewer_frames' in r], 0):>10}"
              + ("" if len(ok) == len(runs) else f"  ({len(runs) - len(ok)} failed)"))
        if name.startswith("rt:") and ok:
            late = [100.0 * r.get("late", 0.0) / r["samples"] for r in ok]
            print(f"{'':13} late commands {fmt(late, 2)} %, step period p99 "
                  f"{fmt([r.get('period_p99', 0.0) for r in ok])} ms")
    for name, runs in results.items():
        base = results.get("rt:off" if name.startswith("rt:") else "off")
        if base is None or runs is base or name.startswith("rt:"):
            continue
        ratios = [a["samples_per_s"] / b["samples_per_s"] for a, b in zip(runs, base)
                  if a.get("samples_per_s") and b.get("samples_per_s")]
        print(f"{name} / off samples/s, per round: " + (", ".join(f"{r:.3f}" for r in ratios)
                                                         or "-")
              + (f" (median {statistics.median(ratios):.3f})" if ratios else ""))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="sample time per run [s]")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", default=",".join(DEFAULT),
                    help=f"comma-separated subset of {', '.join(VARIANTS)}")
    ap.add_argument("--record", action="store_true", help="every run with the recorder")
    ap.add_argument("--domain-id", type=int, default=33)
    ap.add_argument("--json", metavar="FILE", help="write every run's figures as JSON")
    args = ap.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}")
    if not 0 <= args.domain_id <= 232 or args.duration <= 0 or args.repeats < 1:
        ap.error("--domain-id must be 0..232, --duration > 0, --repeats >= 1")
    results: dict[str, list[dict]] = {name: [] for name in names}
    with tempfile.TemporaryDirectory(prefix="bench_live_") as tmpdir:
        for rnd in range(args.repeats):
            for name in names:
                out = Path(tmpdir) / f"{name.replace(':', '_')}-{rnd}"
                fields = run_variant(name, out, args.domain_id, args.duration, args.record)
                results[name].append(fields)
                brief = {k: round(fields[k], 3) for k in ("samples_per_s", "realtime_ratio",
                                                          "bridge_cpu", "late")
                         if k in fields}
                print(f"round {rnd + 1} {name}: {brief}"
                      + (f" ERROR {fields['error']}" if "error" in fields else ""), flush=True)
        report(results, args.duration)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
