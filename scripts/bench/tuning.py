#!/usr/bin/env python3
"""The robust search's evaluation of one batch of candidates, this tree against an older one.

    scripts/bench.sh tuning                      # this tree, then commit 9972ee8's, in turn
    scripts/bench.sh tuning --baseline none      # this tree only

What ``scripts/tune.sh --spec config/studies/tune_default.yaml --guard aac`` does per batch
(``--batch`` 6 candidates: every run of the spec for AAPPC, the same runs for AAC as the guard,
the paper's two cases; 40 s each), timed in a child process per tree after a warm-up batch of
one candidate (compiling or loading the kernels). The baseline tree is taken from git history
(``git archive``) and runs with its own packages first on PYTHONPATH and numba's JIT. Prints
the wall times and the ratio; exit 0 always: it measures, it does not judge.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from baseline_tree import REPO, extract

#: the tree before the SIMD lanes
BEFORE_LANES = "9972ee8"
_CHILD = r"""
import sys, time
import numpy as np
from axis_offline.study_spec import load_spec
from axis_offline.robust_tune import evaluate
from axis_offline.tuning import current_point, first_stage, overrides, search_space
spec = load_spec(sys.argv[1])
space = search_space([])
first = current_point(space)
points = [overrides(p) for p in first_stage(np.random.default_rng(1), first, space,
                                            int(sys.argv[2]) - 1)]
evaluate(points[:1], spec, "aappc", guards=["aac"])
start = time.perf_counter()
out = evaluate(points, spec, "aappc", guards=["aac"])
print(time.perf_counter() - start, len(points) * (out[0]["runs"] + out[0]["guard_runs"] + 2))
"""


def _measure(tree: Path, spec: Path, candidates: int, jit: bool) -> tuple[float, int]:
    env = dict(os.environ)
    if jit:
        env["AXIS_KERNELS"] = "jit"
        env["PYTHONPATH"] = os.pathsep.join(
            [str(p) for p in sorted((tree / "src").iterdir()) if p.is_dir()]
            + [env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", _CHILD, str(spec), str(candidates)], cwd=tree,
                         env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"tuning: the run in {tree} failed: {out.stderr.strip()[-400:]}")
    wall, runs = out.stdout.split()
    return float(wall), int(runs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--candidates", type=int, default=6, help="candidates in the batch")
    ap.add_argument("--baseline", default=BEFORE_LANES,
                    help=f"git revision to compare with (default {BEFORE_LANES}; none: skip)")
    args = ap.parse_args(argv)
    spec = REPO / "config" / "studies" / "tune_default.yaml"
    wall, runs = _measure(REPO, spec, args.candidates, jit=False)
    print(f"this tree: {args.candidates} candidates, {runs} runs of 40 s: {wall:.1f} s")
    if args.baseline != "none":
        with tempfile.TemporaryDirectory() as tmp:
            tree = extract(args.baseline, Path(tmp), prog="tuning")
            base, _ = _measure(tree, spec, args.candidates, jit=True)
        print(f"commit {args.baseline}: {base:.1f} s; this tree {base / wall:.2f}x faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
