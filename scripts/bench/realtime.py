#!/usr/bin/env python3
"""The realtime goals, run for real: each default law on each scenario, 2 kHz on the wall clock.

    scripts/bench.sh realtime [--duration 40] [--laws aappc,aac] [--scenarios step,sine]
                              [--arrangement composed+fifo|composed|separate+fifo|separate]
                              [--keep-cpus-awake] [--domain-id 33] [--json FILE]

For every law and scenario: the lockstep run of the same configuration (the in-process
simulator, which equals lockstep over ROS bit for bit) and one ``scripts/launch.sh --mode
realtime`` run with the recorder (launch.sh's realtime timing: command k applied from k + 1
on, compensated by the controller), in the chosen process arrangement (default: the three
nodes composed in one process under SCHED_FIFO 20, ``--compose --rt-priority 20``). The
realtime run's metrics come from its recording (``scripts/report.sh``), its timing from the
plant's last log line. Printed per run: outcome, every bound held (the default
``bound_policy = fault`` stops at the first violated bound, so a run that finishes has no
clamped sample), M_e of both runs and their ratio (goal <= 2), late commands (goal <= 1 %)
and missing ones, the step period p50 (goal: the sample time, 0.5 ms), p99 (goal < 1 ms) and
max, the loop's wall time against its sample time (goal: within 0.2 s, no drift; the
plant's ``wall``, from the start of the schedule, not start-up), the late fraction of a bare
Python loop sleeping to the same 2 kHz deadlines just before the run, under the same
scheduler (``scripts/
bench_lockstep.py``'s ``sleep`` / ``sleep:fifo``; late = woken more than one period after
its deadline), and their ratio (goal <= 3), and the states the controller skipped (it acts on the
newest state: those samples have no controller row, and the report checks u and the bounds
on the others). ``--keep-cpus-awake`` gives every realtime run launch.sh's SCHED_IDLE busy
loops, and the bare loop the same loops. Figures, not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lockstep import COMPOSED, FIFO, FIFO_PRIORITY, ROOT, run_launch, sleep_loop  # noqa: E402

ARRANGEMENTS = {"composed+fifo": COMPOSED + FIFO, "composed": COMPOSED,
                "separate+fifo": FIFO, "separate": []}


def lockstep_metrics(law: str, scenario: str, duration: float) -> dict:
    from axis_runtime.config import resolve
    from axis_offline.simulation import simulate

    return simulate(resolve(controller=law, scenario=scenario), duration, keep=False).metrics


def recorded_metrics(run_dir: Path) -> dict:
    out = run_dir / "report"
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "report.sh"), "--out", str(out),
                           str(run_dir / "run")], capture_output=True, text=True, timeout=600)
    if proc.returncode not in (0, 2) or not (out / "metrics.json").exists():
        return {"status": f"report failed: {proc.stderr.strip()[-200:]}"}
    return next(iter(json.loads((out / "metrics.json").read_text()).values()))


def bare_loop(args) -> dict:
    """The bare sleep loop under the run's scheduler (and its busy loops, if asked)."""
    awake = [subprocess.Popen(["chrt", "-i", "0", "sh", "-c", "while :; do :; done"])
             for _ in range(os.cpu_count() or 1)] if args.keep_cpus_awake else []
    try:
        return sleep_loop(args.duration, fifo=FIFO_PRIORITY if "fifo" in args.arrangement else 0)
    finally:
        for proc in awake:
            proc.kill()
            proc.wait()


def one(law: str, scenario: str, args, tmp: Path) -> dict:
    ideal = lockstep_metrics(law, scenario, args.duration)
    bare = bare_loop(args)
    run_dir = tmp / f"{law}-{scenario}"
    timing = run_launch(["--mode", "realtime", "--controller", law, "--scenario", scenario,
                         *ARRANGEMENTS[args.arrangement],
                         *(["--keep-cpus-awake"] if args.keep_cpus_awake else [])],
                        run_dir, args.domain_id,
                        args.duration)
    real = recorded_metrics(run_dir) if (run_dir / "run").exists() else {"status": "no bag"}
    me_ideal, me_real = ideal.get("max_abs_z1"), real.get("max_abs_z1")
    return {"law": law, "scenario": scenario, "launch_status": timing.get("code"),
            "launch_error": timing.get("error"),
            "status": real.get("status"), "bounds_held": real.get("bounds_held"),
            "not_computed": real.get("samples_not_computed"),
            "me_lockstep_um": None if me_ideal is None else 1e6 * me_ideal,
            "me_realtime_um": None if me_real is None else 1e6 * me_real,
            "me_ratio": None if not (me_ideal and me_real) else me_real / me_ideal,
            "samples": timing.get("samples"), "late": timing.get("late"),
            "late_percent": None if not timing.get("samples") else
            100.0 * timing["late"] / timing["samples"],
            "missing": timing.get("missing"),
            "period_p50_ms": timing.get("period_p50"), "period_p99_ms": timing.get("period_p99"),
            "period_max_ms": timing.get("period_max"),
            "sim_time_s": timing.get("sim_time"), "wall_s": timing.get("wall"),
            "bare_late_percent": 100.0 * bare["late"] / bare["samples"],
            "command_latency_p99_ms": timing.get("command_latency_p99")}


def _ratio(row: dict):
    """Late fraction of the run over the bare loop's (None when either is unknown; inf when
    the bare loop had no late wake-up and the run had some)."""
    late, bare = row["late_percent"], row["bare_late_percent"]
    if late is None or bare is None:
        return None
    return late / bare if bare else (0.0 if late == 0 else float("inf"))


def _drift(row: dict):
    """The loop's wall time minus its sample time [s] (None when either is unknown)."""
    wall, sim = row["wall_s"], row["sim_time_s"]
    return None if wall is None or sim is None else wall - sim


def _cell(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=40.0, help="sample time per run [s]")
    ap.add_argument("--laws", default="aappc,aac")
    ap.add_argument("--scenarios", default="step,sine")
    ap.add_argument("--arrangement", choices=ARRANGEMENTS, default="composed+fifo")
    ap.add_argument("--keep-cpus-awake", action="store_true",
                    help="launch.sh --keep-cpus-awake, and the same busy loops for the bare loop")
    ap.add_argument("--domain-id", type=int, default=33)
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--keep", metavar="DIR", help="keep every run's directory (bag, logs) here")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_realtime_") as tmpdir:
        base = Path(args.keep) if args.keep else Path(tmpdir)
        for law in args.laws.split(","):
            for scenario in args.scenarios.split(","):
                rows.append(one(law.strip(), scenario.strip(), args, base))
                print(f"{law}/{scenario}: {rows[-1]}", flush=True)
    awake = ", CPUs kept awake" if args.keep_cpus_awake else ""
    print(f"\nrealtime ({args.arrangement}{awake}, recorder on) against lockstep, {args.duration:g} s "
          f"each; goals: no fault, bounds held, M_e ratio <= 2, late <= 1 % and <= 3 x the bare "
          f"loop, p50 0.5 ms, p99 < 1 ms, |wall - sample time| < 0.2 s")
    print(f"{'run':12} {'launch':>7} {'status':>8} {'bounds':>7} {'M_e lockstep um':>16} "
          f"{'M_e realtime um':>16} {'ratio':>6} {'late %':>7} {'missing':>8} {'bare %':>7} "
          f"{'x bare':>7} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'wall s':>7} "
          f"{'drift s':>8} {'skipped':>8}")
    for r in rows:
        status = "ok" if r["status"] == "ok" else "FAULT"
        print(f"{r['law'] + '/' + r['scenario']:12} {r['launch_status']:>7} {status:>8} "
              f"{str(r['bounds_held']):>7} "
              f"{_cell(r['me_lockstep_um'], '.3f'):>16} {_cell(r['me_realtime_um'], '.3f'):>16} "
              f"{_cell(r['me_ratio'], '.2f'):>6} {_cell(r['late_percent'], '.3f'):>7} "
              f"{_cell(r['missing'], '.0f'):>8} "
              f"{_cell(r['bare_late_percent'], '.3f'):>7} {_cell(_ratio(r), '.1f'):>7} "
              f"{_cell(r['period_p50_ms'], '.3f'):>7} {_cell(r['period_p99_ms'], '.3f'):>7} "
              f"{_cell(r['period_max_ms'], '.3f'):>7} {_cell(r['wall_s'], '.3f'):>7} "
              f"{_cell(_drift(r), '+.3f'):>8} {_cell(r['not_computed'], 'd'):>8}")
        if status != "ok":
            print(f"    {r['status']}")
        if r["launch_status"] != 0:  # the run's numbers may still be whole: say why it failed
            print(f"    launch.sh: {(r['launch_error'] or '').strip().splitlines()[-1:]}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
