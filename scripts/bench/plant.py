#!/usr/bin/env python3
"""Measure the plant core's speed: samples per second of ``HydraulicPlant.step``.

Usage: ``scripts/bench.sh plant [--samples N] [--substeps S ...]``. The input is a
0.05 V sine with sign changes (both valve branches of Eq. 3) plus a weak position feedback
``-200 V/m * y`` that keeps the open-loop-integrating piston off its end-stops. A 40 s run at
T = 0.5 ms is 80,000 samples; the closed loop has to finish it in about 2 s.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(_ROOT, "src", "hydraulic_plant"))

from hydraulic_plant.model import HydraulicPlant  # noqa: E402
from hydraulic_plant.parameters import PLANT_CORE  # noqa: E402


def bench(samples: int, substeps: int, repeats: int = 3) -> float:
    """Best-of-``repeats`` samples/s for ``samples`` steps with ``substeps`` RK4 substeps."""
    params = {**PLANT_CORE.preset("default"), "integrator_substeps": substeps}
    plant = HydraulicPlant(params)
    T = plant.sample_time
    inputs = [0.05 * math.sin(2.0 * math.pi * 3.0 * k * T) for k in range(samples)]
    best = math.inf
    for _ in range(repeats):
        plant.reset()
        step = plant.step
        start = time.perf_counter()
        y = plant.state[0]
        for u in inputs:
            y = step(u - 200.0 * y)[0]
        best = min(best, time.perf_counter() - start)
    return samples / best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=80_000)
    parser.add_argument("--substeps", type=int, nargs="+", default=[2])
    args = parser.parse_args(argv)
    for s in args.substeps:
        rate = bench(args.samples, s)
        print(f"substeps={s}: {rate:,.0f} samples/s  ({1e6 / rate:.2f} us/sample, "
              f"{args.samples / rate:.3f} s for {args.samples} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
