#!/usr/bin/env python3
"""Start-up of a one-sample simulate.sh, taken apart: what the process costs before its first sample.

    scripts/bench.sh startup [--repeats 5]

Each row is a whole process, timed from fork to exit (median of ``--repeats``, the rows
interleaved round by round because the machine is noisy):

1. ``python -c pass``: the interpreter alone;
2. ``import numpy, yaml``: what every command of the project imports;
3. ``import numba``: the compiler's import, which any compiled kernel needs;
4. ``import numba`` and one cached kernel loaded and called: numba's first use initialises its
   typing and lowering registries (on this machine that includes importing scipy.linalg for
   its BLAS check);
5. the plant's kernels loaded and one sample stepped, as every node and tool loads numba
   (``axis_common.jit``: scipy.linalg and coverage kept out of numba's loading), beside
6. the same with scipy.linalg and coverage imported first, which is what numba's own loading
   costs;
7. ``python -m axis_offline.simulate_cli --duration 0.0005``: one sample with its outputs,
   without ``scripts/env.sh``;
8. ``scripts/simulate.sh --duration 0.0005``: the same through the script (env.sh's checks).

Rows 1-8 with the kernels JIT-compiled by numba (``AXIS_KERNELS=jit``); then 5, 7 and 8 again
with the kernels compiled ahead of time (``axis_common.aot``: no numba import; built by
``scripts/dev/warm_kernels.py``, which ``scripts/test.sh`` and ``scripts/demo.sh`` run).

Exit 0 always: it measures, it does not judge.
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
_KERNEL = ("import numba\n"
           "@numba.njit(cache=True)\n"
           "def f(x):\n    return x + 1.0\n"
           "f(1.0)\n")
_PLANT = ("from hydraulic_plant.model import HydraulicPlant\n"
          "from hydraulic_plant.parameters import PLANT_CORE\n"
          "HydraulicPlant(PLANT_CORE.preset()).step(0.1)\n")


def _rows(tmp: Path) -> list[tuple[str, list[str]]]:
    py = sys.executable
    probe = tmp / "kernel_probe.py"
    probe.write_text(_KERNEL)
    out = lambda i: ["--out", str(tmp / f"run{i}")]  # noqa: E731 - a fresh directory each
    cli = [py, "-m", "axis_offline.simulate_cli", "--duration", "0.0005", "OUT"]
    script = ["bash", str(ROOT / "scripts" / "simulate.sh"), "--duration", "0.0005", "OUT"]
    jit = [
        ("python -c pass", [py, "-c", "pass"]),
        ("import numpy, yaml", [py, "-c", "import numpy, yaml"]),
        ("import numba", [py, "-c", "import numba"]),
        ("import numba + one cached kernel", [py, str(probe)]),
        ("plant's kernels, one step", [py, "-c", _PLANT]),
        ("the same, numba's own loading", [py, "-c", "import scipy.linalg, coverage\n" + _PLANT]),
        ("simulate_cli, one sample", cli),
        ("scripts/simulate.sh, one sample", script),
    ]
    ahead = [("plant's kernels, one step [aot]", [py, "-c", _PLANT]),
             ("simulate_cli, one sample [aot]", cli),
             ("scripts/simulate.sh, one sample [aot]", script)]
    return [(n, a, "jit") for n, a in jit] + [(n, a, "aot") for n, a in ahead], out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds (median printed)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        rows, out = _rows(tmp)
        times: dict[str, list[float]] = {name: [] for name, _, _ in rows}
        run = 0
        for _ in range(max(1, args.repeats) + 1):  # the first round warms the page cache
            for name, argv, mode in rows:
                if argv[-1] == "OUT":
                    run += 1
                    argv = argv[:-1] + out(run)
                start = time.perf_counter()
                proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, env=dict(os.environ, AXIS_KERNELS=mode),
                                      cwd=tmp)
                spent = time.perf_counter() - start
                if proc.returncode != 0:
                    print(f"{name}: failed ({proc.stderr.strip()[-200:]})")
                    return 0
                times[name].append(spent)
        print(f"start-up, whole processes, median of {args.repeats} (first round dropped):")
        for name, _, _ in rows:
            print(f"  {name:42s} {statistics.median(times[name][1:]):.3f} s")
        from axis_common import aot
        print(f"  ({aot.status()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
