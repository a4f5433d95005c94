#!/usr/bin/env python3
"""Batch engine against the single-run simulator, side by side in one run (prints figures).

    scripts/bench.sh batch                    # 1000 runs of 40 s, every figure below
    scripts/bench.sh batch --runs 200 --duration 10 --skip-study

Figures (each the median of ``--repeats`` where it is cheap to repeat):

1. the single-run simulator, ``simulate()`` of a 40 s AAPPC step run in this process;
2. the batch engine, ``run_batch()`` of ``--runs`` runs of ``--duration`` s (AAPPC, step,
   every lane its own load mass, bulk modulus and load force), in SIMD lanes (the default)
   and with every run one at a time (``engine="scalar"``), each against ``--runs`` x the
   single run of (1) measured in the same process, and whether both gave the same results;
3. ``scripts/simulate.sh --duration 40`` with its outputs, as a whole process, against the
   same command for one sample (``--duration 0.0005``: the process start-up, imports and
   loading the compiled kernels), and the difference;
4. ``scripts/study.sh`` of a ``--runs``-run spec as a whole process: wall time and peak
   resident memory (``wait4`` rusage of the child).

The first use of the kernels on a machine compiles them (about 30 s, cached after); a warm-up
call runs before anything is timed. Exit 0 always: it measures, it does not judge.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _single(duration: float, repeats: int) -> float:
    from axis_runtime.config import resolve
    from axis_offline.simulation import simulate

    config = resolve("default", scenario="step", controller="aappc")
    simulate(config, 0.01)  # load the compiled kernels
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(config, duration, keep=False)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _lane_configs(runs: int) -> list:
    from axis_runtime.config import resolve

    out = []
    for i in range(runs):
        x = (i % 97) / 96.0
        out.append(resolve("default", scenario="step", controller="aappc", sets=[
            f"hydraulic_plant/load_mass={24.0 + 21.0 * x!r}",
            f"hydraulic_plant/bulk_modulus={5.6e8 + 2.8e8 * ((i * 37) % 101) / 100.0!r}",
            f"hydraulic_plant/load_force.offset={600.0 * ((i * 13) % 89) / 88.0!r}"]))
    return out


def _batch(runs: int, duration: float, engine: str) -> tuple[float, int, list]:
    from axis_offline.batch import run_batch

    configs = _lane_configs(runs)
    run_batch(configs[:2], 0.01, engine=engine)  # load the compiled kernels
    start = time.perf_counter()
    results = run_batch(configs, duration, engine=engine)
    wall = time.perf_counter() - start
    return wall, sum(r["status"] != "ok" for r in results), results


def _process(cmd: list[str]) -> tuple[float, int]:
    """Wall time [s] and peak RSS [KiB] of a whole child process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode not in (0, 1):
        print(f"bench_batch: {' '.join(cmd)} failed ({proc.returncode}): {err.strip()[-300:]}",
              file=sys.stderr)
    return wall, usage.ru_maxrss


def _simulate_cli(repeats: int) -> tuple[float, float]:
    sim = str(ROOT / "scripts" / "simulate.sh")
    full, start = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats + 1):
            w_full, _ = _process([sim, "--duration", "40", "--out", f"{tmp}/f{i}"])
            w_one, _ = _process([sim, "--duration", "0.0005", "--out", f"{tmp}/o{i}"])
            if i:  # the first pair warms the file cache
                full.append(w_full)
                start.append(w_one)
    return statistics.median(full), statistics.median(start)


def _study(runs: int, duration: float) -> tuple[float, int]:
    spec = (f"name: bench\nduration: {duration!r}\nseed: 1\ndraws: {runs - 1}\n"
            "controllers: {aappc: {controller_type: aappc}}\n"
            "scenarios: {step: {set: {scenario: step}}}\nuncertain:\n"
            "  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24.0, 45.0]}}\n"
            "  bulk_modulus: {params: hydraulic_plant/bulk_modulus, "
            "value: {uniform: [5.6e8, 8.4e8]}}\n")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(spec)
        return _process([str(ROOT / "scripts" / "study.sh"), "--spec", str(path), "--out",
                         f"{tmp}/out", "--no-progress"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=40.0, help="[s] per batch run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-study", action="store_true", help="skip figure 4")
    ap.add_argument("--skip-cli", action="store_true", help="skip figure 3")
    args = ap.parse_args(argv)
    import numba

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.get_num_threads()} threads")
    single = _single(40.0, args.repeats)
    print(f"1. single-run simulator, 40 s AAPPC step: {single:.3f} s "
          f"({80000 / single / 1e3:.0f} k samples/s)")
    per_run_single = single * args.duration / 40.0
    walls, results = {}, {}
    for engine in ("lanes", "scalar"):
        walls[engine], faults, results[engine] = _batch(args.runs, args.duration, engine)
        print(f"2. batch engine ({engine}), {args.runs} runs of {args.duration:g} s: "
              f"{walls[engine]:.1f} s wall ({walls[engine] / args.runs * 1e3:.1f} ms per run, "
              f"{faults} faulted); {args.runs} x single = {args.runs * per_run_single:.1f} s, "
              f"ratio {args.runs * per_run_single / walls[engine]:.2f}x")
    print(f"   lanes against scalar: {walls['scalar'] / walls['lanes']:.2f}x faster; results "
          f"{'identical' if results['lanes'] == results['scalar'] else 'DIFFERENT'}")
    if not args.skip_cli:
        full, start = _simulate_cli(args.repeats)
        print(f"3. simulate.sh --duration 40 with outputs: {full:.2f} s; one sample (start-up, "
              f"imports, kernels): {start:.2f} s; beyond start-up: {full - start:.2f} s")
    if not args.skip_study:
        s_wall, rss = _study(args.runs, args.duration)
        print(f"4. study.sh, {args.runs} runs of {args.duration:g} s: {s_wall:.1f} s wall, "
              f"peak RSS {rss / 1024:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
