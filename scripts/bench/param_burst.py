#!/usr/bin/env python3
"""Parameter bursts into a realtime run: late commands with and without, side by side.

    scripts/bench.sh param_burst [--duration 16] [--rate 100] [--count 1000] [--repeats 3]
                                 [--node /axis/ppc_controller] [--name k1] [--values 313,314]
                                 [--arrangement composed+fifo|separate+fifo] [--domain-id 34]

Each repeat runs the same realtime sine run twice, one after the other: bare, then with a burst
of ``--count`` real ``SetParameters`` calls at ``--rate`` Hz (test/nodes/param_burst.py, one
client node, as ``ros2 param set`` sends them) starting 1 s after the node answers. Printed per
run: the outcome, late commands (percent of samples), safe samples, period p99 / max; at the
end the medians and the burst's change of the late fraction in percentage points (the goal:
at most 0.1 with 100 sets per second for 10 s, no fault). Figures, not a test.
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
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lockstep import COMPOSED, FIFO, ROOT, run_launch  # noqa: E402

ARRANGEMENTS = {"composed+fifo": COMPOSED + FIFO, "separate+fifo": FIFO}
CLIENT = ROOT / "test" / "nodes" / "param_burst.py"


def burst(args, domain: int, out: list) -> None:
    """The client, started while launch.sh comes up: it waits for the node to answer."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([sys.executable, str(CLIENT), args.node, args.name, "--values",
                           args.values, "--rate", str(args.rate), "--count", str(args.count),
                           "--start-after", "1", "--timeout", "30"], env=env,
                          capture_output=True, text=True, timeout=args.duration + 120)
    done = [ln for ln in proc.stdout.splitlines() if ln.startswith("DONE ")]
    out.append(json.loads(done[0][5:]) if done else {"error": proc.stderr.strip()[-300:]})


def one(args, tmp: Path, label: str, with_burst: bool) -> dict:
    client: list = []
    thread = threading.Thread(target=burst, args=(args, args.domain_id, client))
    if with_burst:
        thread.start()
    fields = run_launch(["--mode", "realtime", "--scenario", "sine",
                         *ARRANGEMENTS[args.arrangement]], tmp / label, args.domain_id,
                        args.duration)
    if with_burst:
        thread.join()
        fields["client"] = client[0] if client else {}
    samples = fields.get("samples", 0.0) or 1.0
    fields["late_pct"] = 100.0 * fields.get("late", float("nan")) / samples
    return fields


def show(label: str, f: dict) -> None:
    client = f.get("client", {})
    sets = (f"  sets answered {client.get('answered')}/{client.get('sent')}, ok "
            f"{client.get('successful')}" if client else "")
    status = "ok" if f["ok"] else f"status {f['code']}"
    print(f"{label:>10}: {status}, late {f['late_pct']:.3f} % ({f.get('late', 0):.0f}), safe "
          f"{f.get('safe_samples', 0):.0f}, period p99 {f.get('period_p99', float('nan')):.3f} "
          f"ms, max {f.get('period_max', float('nan')):.3f} ms{sets}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=16.0, help="run length [s]")
    ap.add_argument("--rate", type=float, default=100.0, help="sets per second")
    ap.add_argument("--count", type=int, default=1000, help="sets in the burst")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--node", default="/axis/ppc_controller")
    ap.add_argument("--name", default="k1")
    ap.add_argument("--values", default="313,314", help="set in turn (YAML rules)")
    ap.add_argument("--arrangement", choices=sorted(ARRANGEMENTS), default="composed+fifo")
    ap.add_argument("--domain-id", type=int, default=34)
    args = ap.parse_args()
    print(f"realtime sine, {args.arrangement}, {args.duration:g} s; burst: {args.count} sets of "
          f"{args.node} {args.name} at {args.rate:g} Hz; {os.cpu_count()} cores", flush=True)
    bare, loaded = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            for label, with_burst, into in (("bare", False, bare), ("burst", True, loaded)):
                f = one(args, Path(tmp), f"{label}{i}", with_burst)
                show(f"{label} {i + 1}", f)
                into.append(f)
    med_bare = statistics.median(f["late_pct"] for f in bare)
    med_burst = statistics.median(f["late_pct"] for f in loaded)
    faults = sum(not f["ok"] for f in loaded)
    deltas = [b["late_pct"] - a["late_pct"] for a, b in zip(bare, loaded)]
    print(f"median late: bare {med_bare:.3f} %, burst {med_burst:.3f} %; change per pair "
          f"{', '.join(f'{d:+.3f}' for d in deltas)} pp (median {statistics.median(deltas):+.3f},"
          f" goal <= +0.1); burst runs not ok: {faults} of {len(loaded)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
