#!/usr/bin/env python3
"""Memory of every node over one long launch.sh run: resident set size sampled from /proc.

    python scripts/dev/node_memory.py [--duration 300] [--every 5] [launch.sh arguments ...]

Starts ``scripts/launch.sh --duration D --out DIR`` (lockstep by default), samples the VmRSS of
each node every ``--every`` s of wall time, and prints one line per node: RSS after the first
sample period, at the end, its peak after the first period, the growth, and the growth per
minute of the run after the first period (start-up allocations and the first chunks excluded). Flat memory shows as growth near
0 MiB/min. Needs the environment of scripts/env.sh (the script is run by $PYTHON).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="simulated seconds")
    ap.add_argument("--every", type=float, default=5.0, help="wall seconds between samples")
    args, rest = ap.parse_known_args(argv)
    out = Path(tempfile.mkdtemp(prefix="node-memory-")) / "run"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = out.parent / "launch.out"
    with open(log, "w") as f:
        proc = subprocess.Popen(["bash", str(REPO / "scripts" / "launch.sh"), "--duration",
                                 repr(args.duration), "--out", str(out), *rest], env=env,
                                stdout=f, stderr=subprocess.STDOUT)
    series: dict[str, list[tuple[float, int]]] = {}
    pids: dict[str, int] = {}
    t0 = None
    while proc.poll() is None:
        time.sleep(args.every)
        found = dict(re.findall(r"started (\S+) \(pid (\d+)\)", log.read_text()))
        pids = {name: int(pid) for name, pid in found.items()}
        if len(pids) < 4 or not (out / "hydraulic_plant.log").exists() or \
                "present: starting" not in (out / "hydraulic_plant.log").read_text():
            continue
        t0 = t0 or time.monotonic()
        for name, pid in pids.items():
            value = rss_kib(pid)
            if value is not None:
                series.setdefault(name, []).append((time.monotonic() - t0, value))
    print(f"launch.sh exited {proc.returncode}; {log}")
    print(f"{'node':<16} {'RSS first':>10} {'RSS last':>10} {'RSS peak':>10} {'growth':>9} "
          f"{'per minute':>11}  samples over")
    for name, points in series.items():
        if len(points) < 3:
            print(f"{name:<16} (too few samples: {len(points)})")
            continue
        (ta, a), (tb, b) = points[1], points[-1]  # skip the first period: start-up
        peak = max(value for _, value in points[1:])
        rate = (b - a) / 1024 / ((tb - ta) / 60) if tb > ta else float("nan")
        print(f"{name:<16} {a / 1024:>8.1f} MiB {b / 1024:>6.1f} MiB {peak / 1024:>6.1f} MiB "
              f"{(b - a) / 1024:>+7.1f} MiB {rate:>+7.2f} MiB/min  {len(points)} x "
              f"{args.every:g} s, {tb - ta:.0f} s")
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
