"""Tuning AAPPC for one identified axis, on the batch engine:

    scripts/tune.sh --plant DIR/plant.yaml [--accuracy 10e-6] [--method cma|random]
                    [--budget 96] [--duration 20] [--seed 1] [--out FILE.yaml]
    scripts/tune.sh --resume FILE.record.json

The runs: the paper's two cases (step, sine) on the identified axis at the centre and at the
corners of its identified intervals (identification.json beside plant.yaml) of mass, bulk
modulus and flow gain, each widened to at least the accuracy identification is checked to
(:data:`WIDEN`: 5 % mass, 3 % bulk modulus and flow gain). With ``--accuracy A`` the
prescribed bound's final value Phi_1,inf is A (its start Phi_1,0 is searched, at least 2 A)
and the gains are searched to hold every bound on every run; without it Phi_1,inf follows
Phi_1,0 as in the envelope tuning. ``--method cma`` searches
with CMA-ES (the ``cma`` package), ``random`` with the seeded random search and refinement of
the envelope tuning; both spend ``--budget`` candidates. The winner is written as a preset
(a parameter file: the identified plant, its nominal model and the gains). The search's record
(``FILE.record.json`` beside the preset) is written after every batch of candidates; SIGINT or
SIGTERM ends the search with one line and 130 or 143, and ``--resume`` replays it (same seed,
same candidates, the recorded ones not run again) to the preset of an uninterrupted search.

Main entries: :func:`axis_runs`, :func:`score`, :func:`search`, :func:`main`.
docs/IDENTIFICATION.md, "Tuning for the axis". No rclpy.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from axis_common.paramspec import ParamError
from axis_common.yaml_io import read_yaml
from axis_runtime.cli import Parser, fail, real, whole
from axis_runtime.config import resolve
from .batch import run_batch
from .stopping import catch_signals, exit_status, held_signals, signal_name, unwritable
from .tune_record import (RecordError, SearchRecord, adopt_settings, check_counts, fresh_out,
                          load_record)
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
    """Scores of candidates, in id order; those ``record`` holds are taken from it, the others'
    written into it after each call."""

    def __init__(self, plant_file: Path, accuracy: float | None, duration: float,
                 record: SearchRecord | None = None) -> None:
        self.plant_file, self.accuracy, self.duration = plant_file, accuracy, duration
        self.runs = axis_runs(plant_file)
        self.evaluated: list[dict] = []
        self.record = record

    def __call__(self, points: list[dict]) -> list[dict]:
        known = [self.record.known(len(self.evaluated) + i, dict(p)) if self.record else None
                 for i, p in enumerate(points)]
        fresh = iter(self.run([p for p, k in zip(points, known) if k is None]))
        out = [k if k is not None else next(fresh) for k in known]
        for s in out:
            s["id"] = len(self.evaluated)
            self.evaluated.append(s)
        if self.record:
            self.record.add([s for s, k in zip(out, known) if k is None])
        return out

    def run(self, points: list[dict]) -> list[dict]:
        """The scores of ``points`` on the batch engine (no id yet)."""
        if not points:
            return []
        configs = []
        for point in points:
            extra = [f"ppc_controller/{n}={v!r}" for n, v in
                     _candidate(point, self.accuracy).items()]
            for _, sets in self.runs:
                scenario = sets[0].split("=", 1)[1]
                configs.append(resolve(params_file=self.plant_file, scenario=scenario,
                                       controller="aappc", sets=sets[1:] + extra))
        results = run_batch(configs, self.duration, min(10.0, self.duration / 2))
        n = len(self.runs)
        return [dict(score(results[i * n:(i + 1) * n], self.accuracy, self.duration),
                     point=dict(point)) for i, point in enumerate(points)]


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
    base = read_yaml(plant_file, f"--plant {plant_file}")
    controller = next(k for k in base if k.endswith("ppc_controller"))
    base[controller]["ros__parameters"].update(values)
    head = (f"# Tuned for the axis of {plant_file} by {command}\n# worst steady M_e "
            f"{winner['worst_m_e'] * 1e6:.3g} um over {winner['runs']} runs, {winner['failed']} "
            "failed (docs/IDENTIFICATION.md, \"Tuning for the axis\")\n")
    path.write_text(head + yaml.safe_dump(base, sort_keys=False))


#: what defines a search (a resumed one must have the same), with its default
DEFAULTS = {"plant": None, "accuracy": None, "method": "cma", "budget": 96, "duration": 20.0,
            "seed": 1, "out": None}


def _settle(args, earlier: dict | None) -> str | None:
    """The search's settings (the record's with ``--resume``, else the defaults), checked."""
    problem = adopt_settings(args, earlier, DEFAULTS)
    if problem:
        return problem
    if args.plant is None:
        return "--plant DIR/plant.yaml is required"
    if not Path(args.plant).is_file():
        return f"--plant {args.plant}: no such file"
    if args.accuracy is not None and not 1e-7 <= args.accuracy <= 1e-3:
        return f"--accuracy {args.accuracy:g}: between 1e-7 and 1e-3 m"
    return check_counts(args, ("budget", "duration", "seed"))


def _paths(args, earlier: dict | None) -> tuple[Path, Path, str | None]:
    """The preset, the record and why one of them cannot be written (or None)."""
    out = Path(args.out or Path(args.plant).parent / "tuned.yaml")
    record = Path(args.resume) if earlier else out.with_suffix(".record.json")
    problem = unwritable(out)
    if problem:
        return out, record, f"--out {args.out or out}: {problem}"
    return out, record, None if earlier else fresh_out(record, "the record")


def _main(args, argv: list[str], earlier: dict | None) -> int:
    if earlier and earlier["search"] != "plant":
        return fail(PROG, f"--resume {args.resume}: a record of the {earlier['search']} "
                    "search, not of --plant")
    if earlier:
        args.resume = os.path.abspath(args.resume)
    problem = _settle(args, earlier)
    if problem:
        return fail(PROG, problem)
    out, record_path, problem = _paths(args, earlier)
    if problem:
        return fail(PROG, problem)
    plant_file = Path(args.plant)
    settings = dict({k: getattr(args, k) for k in DEFAULTS},
                    plant_sha256=hashlib.sha256(plant_file.read_bytes()).hexdigest())
    if earlier and earlier["settings"].get("plant_sha256") != settings["plant_sha256"]:
        return fail(PROG, f"--resume {args.resume}: {plant_file} changed since the search began")
    record = SearchRecord(record_path, "plant", settings, "scripts/tune.sh " + " ".join(argv),
                          earlier=earlier)
    try:
        evaluate = _Evaluator(plant_file, args.accuracy, args.duration, record)
    except (ParamError, ValueError, KeyError) as exc:
        return fail(PROG, f"--plant {plant_file}: {exc}")
    try:
        record.write()
        return _tune(args, evaluate, record, out)
    except KeyboardInterrupt:
        print(f"{PROG}: stopped by {signal_name()} after {len(record.results)} of {args.budget} "
              f"candidates; {record.path} keeps them; continue with: scripts/tune.sh --resume "
              f"{shlex.quote(str(record.path))}", file=sys.stderr, flush=True)
        return exit_status()


def _tune(args, evaluate: _Evaluator, record: SearchRecord, out: Path) -> int:
    start = time.time()

    def progress(done):
        best = min(done, key=lambda s: s["objective"])
        print(f"[{len(done)}/{args.budget} {time.time() - start:6.1f} s] best: {best['failed']}"
              f"/{best['runs']} failed, worst M_e {best['worst_m_e'] * 1e6:.3g} um", flush=True)

    winner = search(evaluate, args.method, args.budget, args.seed, progress=progress)
    baseline = evaluate.evaluated[0]
    with held_signals():  # a stop signal waits until both are written
        _write_preset(out, Path(args.plant), winner, args.accuracy, record.command)
        record.finish({"command": record.command, "evaluated": len(evaluate.evaluated),
                       "wall_time_s": record.wall_time(), "preset": str(out), "winner": winner,
                       "baseline": baseline, "results": evaluate.evaluated})
    print(f"{PROG}: {args.method}, {len(evaluate.evaluated)} candidates in "
          f"{time.time() - start:.0f} s: winner {winner['failed']}/{winner['runs']} runs failed, "
          f"worst M_e {winner['worst_m_e'] * 1e6:.3g} um (the preset's gains: "
          f"{baseline['failed']} failed, {baseline['worst_m_e'] * 1e6:.3g} um); -> {out}",
          flush=True)
    return 0 if winner["failed"] == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    """The options; those of :data:`DEFAULTS` parse to None when not given (see --resume)."""
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", metavar="DIR/plant.yaml")
    ap.add_argument("--accuracy", type=real, metavar="M",
                    help="Phi_1,inf, the prescribed final bound [m] the gains must hold")
    ap.add_argument("--method", choices=("cma", "random"), help="default cma")
    ap.add_argument("--budget", type=whole, help="candidates evaluated (default 96)")
    ap.add_argument("--duration", type=real, metavar="S", help="default 20")
    ap.add_argument("--seed", type=whole, help="default 1")
    ap.add_argument("--out", metavar="FILE.yaml",
                    help="the preset (default: tuned.yaml beside plant.yaml); the search's "
                    "record goes beside it, FILE.record.json")
    ap.add_argument("--resume", metavar="FILE.record.json",
                    help="continue the search of this record (its settings)")
    return ap


def main(argv=None, earlier: dict | None = None) -> int:
    """``tune.sh --plant``; ``earlier``: the record ``--resume`` names, read by the caller."""
    argv_list = sys.argv[1:] if argv is None else list(argv)
    catch_signals()
    try:
        args = build_parser().parse_args(argv_list)
        if args.resume and earlier is None:
            earlier = load_record(args.resume)
        return _main(args, argv_list, earlier)
    except RecordError as exc:
        return fail(PROG, str(exc), exc.status)
    except KeyboardInterrupt:
        print(f"{PROG}: stopped by {signal_name()} before the search began", file=sys.stderr)
        return exit_status()
    except Exception as exc:  # noqa: BLE001 - an engine error: one line, never a traceback
        return fail(PROG, f"{type(exc).__name__}: {exc}", 1)


if __name__ == "__main__":
    sys.exit(main())
