"""Tuning AAPPC for one identified axis, on the batch engine:

    scripts/tune.sh --plant DIR/plant.yaml [--accuracy 10e-6] [--method cma|random]
                    [--budget 96] [--duration 20] [--seed 1] [--out FILE.yaml]

The runs: the paper's two cases (step, sine) on the identified axis at the centre and at the
corners of its identified intervals (identification.json beside plant.yaml) of mass, bulk
modulus and flow gain, each widened to at least the accuracy identification is checked to
(:data:`WIDEN`: 5 % mass, 3 % bulk modulus and flow gain). With ``--accuracy A`` the
prescribed bound's final value Phi_1,inf is A (its start Phi_1,0 is searched, at least 2 A)
and the gains are searched to hold every bound on every run; without it Phi_1,inf follows
Phi_1,0 as in the envelope tuning. ``--method cma`` searches
with CMA-ES (the ``cma`` package), ``random`` with the seeded random search and refinement of
the envelope tuning; both spend ``--budget`` candidates. The winner is written as a preset
(a parameter file: the identified plant, its nominal model and the gains).

Main entries: :func:`axis_runs`, :func:`score`, :func:`search`, :func:`main`.
docs/IDENTIFICATION.md, "Tuning for the axis". No rclpy.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from axis_common.paramspec import ParamError
from axis_runtime.cli import fail, run_cli
from axis_runtime.config import resolve
from .batch import run_batch
from .tuning import ROBUST_SPACE, current_point, overrides

__all__ = ["WIDEN", "axis_runs", "score", "search", "main"]

PROG = "tune.sh"
#: the least half-width of each identified interval the runs cover (relative)
WIDEN = {"load_mass": 0.05, "bulk_modulus": 0.03, "flow_gain": 0.03}
#: Phi_1,0 / Phi_1,inf with --accuracy
PHI1_RATIO = 2.0
#: a failed run (a violated bound or a fault) outweighs any M_e ratio
FAILURE_WEIGHT = 10.0


def axis_runs(plant_file: Path) -> list[tuple[str, list[str]]]:
    """``(label, sets)`` of every run: (step, sine) x (centre, the 8 interval corners)."""
    info = plant_file.parent / "identification.json"
    record = json.loads(info.read_text()) if info.exists() else {"estimates": {}}
    base = resolve(params_file=plant_file).plant
    ranges = {}
    for name, widen in WIDEN.items():
        centre = float(base[name])
        lo, hi = record["estimates"].get(name, {}).get("interval_95", (centre, centre))
        half = max(abs(hi - lo) / 2.0, widen * centre)
        ranges[name] = (centre - half, centre, centre + half)
    points = [("centre", {n: r[1] for n, r in ranges.items()})]
    for bits in itertools.product((0, 2), repeat=len(ranges)):
        label = "".join("-+"[b // 2] for b in bits)
        points.append((label, {n: ranges[n][b] for n, b in zip(ranges, bits)}))
    runs = []
    for scenario in ("step", "sine"):
        for label, values in points:
            runs.append((f"{scenario} {label}", [f"scenario={scenario}"] + [
                f"hydraulic_plant/{n}={v!r}" for n, v in values.items()]))
    return runs


def _candidate(point: dict, accuracy: float | None) -> dict:
    values = overrides(point)
    if accuracy is not None:  # the bound ends at the accuracy; where it starts is searched
        values.update(phi1_final=accuracy,
                      phi1_initial=max(values.get("phi1_initial", 0.0), PHI1_RATIO * accuracy))
    return values


def score(results: list[dict], accuracy: float | None, duration: float) -> dict:
    """Failures (a fault or a violated bound), the worst steady M_e, and the objective: per
    failed run :data:`FAILURE_WEIGHT` x (1 - half the share of the run it lasted), so that a
    search where every candidate fails still climbs towards later faults; plus the worst M_e
    of the others over the target (the accuracy, else 5 um)."""
    target = accuracy or 5e-6
    failed = [r for r in results if r["status"] != "ok" or r["bound_violations"] != 0
              or r["metrics"]["bounds_held"] is False]
    errors = [r["metrics"]["max_abs_z1"] for r in results if r not in failed]
    worst = max(errors) if errors else math.inf
    ratio = min(worst / target, 1e3) if errors else 1e3
    lasted = [min(float(r["fault_time"] or duration), duration) / duration for r in failed]
    penalty = FAILURE_WEIGHT * sum(1.0 - 0.5 * x for x in lasted)
    return {"failed": len(failed), "runs": len(results), "worst_m_e": worst,
            "objective": penalty + ratio}


class _Evaluator:
    def __init__(self, plant_file: Path, accuracy: float | None, duration: float) -> None:
        self.plant_file, self.accuracy, self.duration = plant_file, accuracy, duration
        self.runs = axis_runs(plant_file)
        self.evaluated: list[dict] = []

    def __call__(self, points: list[dict]) -> list[dict]:
        configs = []
        for point in points:
            extra = [f"ppc_controller/{n}={v!r}" for n, v in
                     _candidate(point, self.accuracy).items()]
            for _, sets in self.runs:
                scenario = sets[0].split("=", 1)[1]
                configs.append(resolve(params_file=self.plant_file, scenario=scenario,
                                       controller="aappc", sets=sets[1:] + extra))
        results = run_batch(configs, self.duration, min(10.0, self.duration / 2))
        out = []
        n = len(self.runs)
        for i, point in enumerate(points):
            s = score(results[i * n:(i + 1) * n], self.accuracy, self.duration)
            s.update(point=dict(point), id=len(self.evaluated))
            self.evaluated.append(s)
            out.append(s)
        return out


def _space(accuracy: float | None) -> dict:
    return dict(ROBUST_SPACE)


def _to_point(x: np.ndarray, space: dict) -> dict:
    """A point of the unit cube as parameter values (log scale where the space says so)."""
    point = {}
    for xi, (name, (lo, hi, log)) in zip(np.clip(x, 0.0, 1.0), space.items()):
        v = lo * (hi / lo) ** xi if log else lo + (hi - lo) * xi
        point[name] = float(f"{v:.4g}")
    return point


def _to_unit(point: dict, space: dict) -> np.ndarray:
    return np.array([(math.log(point[n] / lo) / math.log(hi / lo)) if log
                     else (point[n] - lo) / (hi - lo)
                     for n, (lo, hi, log) in space.items()]).clip(0.0, 1.0)


def search(evaluate: _Evaluator, method: str, budget: int, seed: int, batch: int = 12,
           progress=None) -> dict:
    """The best candidate after ``budget`` evaluations; candidate 0 is the preset's."""
    space = _space(evaluate.accuracy)
    start = current_point(space)
    if method == "cma":
        import cma

        es = cma.CMAEvolutionStrategy(_to_unit(start, space), 0.25, {
            "bounds": [0.0, 1.0], "seed": seed, "popsize": batch, "verbose": -9})
        evaluate([start])
        while len(evaluate.evaluated) < budget:
            xs = es.ask()[:budget - len(evaluate.evaluated)]
            scores = evaluate([_to_point(x, space) for x in xs])
            if len(xs) == es.popsize:
                es.tell(xs, [s["objective"] for s in scores])
            if progress:
                progress(evaluate.evaluated)
    else:
        from .tuning import sample

        rng = np.random.default_rng(seed)
        first = max(1, budget // 2)
        evaluate([start] + [sample(rng, None, 0.0, space) for _ in range(first - 1)])
        spreads = iter([0.3, 0.15, 0.08, 0.04] * budget)
        while len(evaluate.evaluated) < budget:
            best = min(evaluate.evaluated, key=lambda s: s["objective"])
            n = min(batch, budget - len(evaluate.evaluated))
            spread = next(spreads)
            evaluate([sample(rng, best["point"], spread, space) for _ in range(n)])
            if progress:
                progress(evaluate.evaluated)
    return min(evaluate.evaluated, key=lambda s: (s["objective"], s["id"]))


def _write_preset(path: Path, plant_file: Path, winner: dict, accuracy, command: str) -> None:
    values = _candidate(winner["point"], accuracy)
    base = yaml.safe_load(plant_file.read_text())
    controller = next(k for k in base if k.endswith("ppc_controller"))
    base[controller]["ros__parameters"].update(values)
    head = (f"# Tuned for the axis of {plant_file} by {command}\n# worst steady M_e "
            f"{winner['worst_m_e'] * 1e6:.3g} um over {winner['runs']} runs, {winner['failed']} "
            "failed (docs/IDENTIFICATION.md, \"Tuning for the axis\")\n")
    path.write_text(head + yaml.safe_dump(base, sort_keys=False))


def _main(args) -> int:
    plant_file = Path(args.plant)
    if not plant_file.is_file():
        return fail(PROG, f"--plant {plant_file}: no such file")
    if args.accuracy is not None and not 1e-7 <= args.accuracy <= 1e-3:
        return fail(PROG, f"--accuracy {args.accuracy:g}: between 1e-7 and 1e-3 m")
    if args.budget < 2:
        return fail(PROG, f"--budget {args.budget}: at least 2 candidates")
    try:
        evaluate = _Evaluator(plant_file, args.accuracy, args.duration)
    except (ParamError, ValueError, KeyError) as exc:
        return fail(PROG, f"--plant {plant_file}: {exc}")
    start = time.time()

    def progress(done):
        best = min(done, key=lambda s: s["objective"])
        print(f"[{len(done)}/{args.budget} {time.time() - start:6.1f} s] best: {best['failed']}"
              f"/{best['runs']} failed, worst M_e {best['worst_m_e'] * 1e6:.3g} um", flush=True)

    winner = search(evaluate, args.method, args.budget, args.seed, progress=progress)
    out = Path(args.out or plant_file.parent / "tuned.yaml")
    command = "scripts/tune.sh " + " ".join(sys.argv[1:])
    _write_preset(out, plant_file, winner, args.accuracy, command)
    baseline = evaluate.evaluated[0]
    print(f"{PROG}: {args.method}, {len(evaluate.evaluated)} candidates in "
          f"{time.time() - start:.0f} s: winner {winner['failed']}/{winner['runs']} runs failed, "
          f"worst M_e {winner['worst_m_e'] * 1e6:.3g} um (the preset's gains: "
          f"{baseline['failed']} failed, {baseline['worst_m_e'] * 1e6:.3g} um); -> {out}",
          flush=True)
    return 0 if winner["failed"] == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", required=True, metavar="DIR/plant.yaml")
    ap.add_argument("--accuracy", type=float, default=None, metavar="M",
                    help="Phi_1,inf, the prescribed final bound [m] the gains must hold")
    ap.add_argument("--method", choices=("cma", "random"), default="cma")
    ap.add_argument("--budget", type=int, default=96, help="candidates evaluated")
    ap.add_argument("--duration", type=float, default=20.0, metavar="S")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, metavar="FILE.yaml",
                    help="the preset (default: tuned.yaml beside plant.yaml)")
    return ap


def main(argv=None) -> int:
    return run_cli(PROG, _main, build_parser().parse_args(argv), interrupted=130)


if __name__ == "__main__":
    sys.exit(main())
