#!/usr/bin/env python3
"""Benchmark the in-process closed loop: a 40 s run, wall time and ratio to real time.

    scripts/bench.sh sim [--duration 40] [--repeats 3] [--check-seconds 2]

Prints the best and median wall time of ``repeats`` runs per (scenario, controller) and the
speed-up over real time (goal: >= 20x, i.e. under 2 s for 40 s). It then checks that the
optimised cores give the same results as the straightforward implementation of the tests
(test/reference_loop.py: numpy plant RK4 + vector-form law) over ``--check-seconds``, and
prints the largest differences. Every law of ``ppc_controller.registry.LAWS``. Printed
figures, not a test.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "test"))

from hydraulic_plant.parameters import PLANT_CORE  # noqa: E402
from axis_runtime.config import resolve  # noqa: E402
from ppc_controller.parameters import CONTROLLER_CORE  # noqa: E402
from ppc_controller.registry import LAWS  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--check-seconds", type=float, default=2.0)
    args = ap.parse_args(argv)
    print(f"in-process closed loop, {args.duration:g} s simulated ({round(args.duration / 5e-4)} samples), "
          f"best/median of {args.repeats}")
    print("| scenario | controller | best wall [s] | median wall [s] | x real time (best) | samples/s |")
    print("|---|---|---|---|---|---|")
    for scenario in ("step", "sine"):
        for controller in LAWS:
            config = resolve(scenario=scenario, controller=controller)
            walls = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                simulate(config, args.duration)
                walls.append(time.perf_counter() - start)
            best = min(walls)
            print(f"| {scenario} | {controller} | {best:.3f} | {statistics.median(walls):.3f} | "
                  f"{args.duration / best:.1f} | {args.duration / 5e-4 / best:,.0f} |")
    from reference_loop import straightforward_run

    samples = round(args.check_seconds / 5e-4)
    for controller in LAWS:
        config = resolve(scenario="step", controller=controller)
        fast = simulate(config, args.check_seconds)
        start = time.perf_counter()
        y, u = straightforward_run(PLANT_CORE.select(config.plant), CONTROLLER_CORE.select(config.controller),
                                   samples)
        slow = time.perf_counter() - start
        print(f"{controller}: straightforward implementation {slow:.2f} s for {args.check_seconds:g} s "
              f"({args.check_seconds / slow:.2f}x real time); max |dy| = {np.abs(fast['y'] - y).max():.3e} m, "
              f"max |du| = {np.abs(fast['u'] - u).max():.3e} V")
    return 0


if __name__ == "__main__":
    sys.exit(main())
