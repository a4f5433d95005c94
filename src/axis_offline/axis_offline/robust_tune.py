"""Robust tuning on the batch engine: score a law's parameter candidates over a study spec.

Main entries: :func:`evaluate` (candidates x the spec's runs for one controller label, plus the
paper's two cases, as lanes of batch calls), :func:`rank_key` and :func:`search` (the search of
``tune.sh --spec``, its record kept as it goes: docs/OFFLINE.md, "Tuning"). The scores (``succeeded``,
``worst``, ``worst_realtime``, ``paper``) and the ranking: docs/OFFLINE.md, "Tuning". No
rclpy.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Iterable

import numpy as np

from axis_common.paramspec import ParamError
from .batch import run_batch
from axis_runtime.config import resolve
from .study_runs import set_text

__all__ = ["TARGETS", "REALTIME_FACTOR", "PAPER_TARGETS", "target", "realtime_timing",
           "evaluate", "rank_key", "candidate_sets", "adopted", "best", "inputs", "search",
           "search_main"]

#: M_e target [m] of the envelope per reference signal (``reference_gen/scenario``)
TARGETS = {"step": 5e-6, "sine": 8e-6, "multisine": 8e-6}
#: the target's factor under the realtime timing (``hydraulic_plant/command_delay`` >= 1)
REALTIME_FACTOR = 2.0
#: last round's targets of the paper cases: M_e [m] per case, and max |u| [V] of the step case
PAPER_TARGETS = {"step": 2e-6, "sine": 3e-6, "max_abs_u_step": 0.25}


def candidate_sets(point: dict) -> list[str]:
    """``ppc_controller/NAME=VALUE`` overrides of a candidate."""
    return [f"ppc_controller/{name}={value!r}" for name, value in point.items()]


def _succeeded(result: dict) -> bool:
    return (result["status"] == "ok" and result["bound_violations"] == 0
            and result["metrics"]["bounds_held"] is not False)


def realtime_timing(config) -> bool:
    """Whether a run's plant applies its commands one sample (or more) late."""
    return config.plant["command_delay"] >= 1


def target(config) -> float:
    """The M_e target [m] of a run's configuration (docs/OFFLINE.md, "Tuning")."""
    base = TARGETS[config.reference["scenario"]]
    return base * (REALTIME_FACTOR if realtime_timing(config) else 1.0)


def evaluate(points: list[dict], spec, controller: str, threads: int | None = None,
             guards: Iterable[str] = ()) -> list[dict]:
    """The result dict of every candidate of ``points`` (docs/OFFLINE.md, "Tuning").

    ``guards``: other controller labels of the spec whose runs must also end without a fault
    with the candidate's values (a law that shares the preset, e.g. AAC); each guard run that
    does not counts as a failed run (``guard_failed``)."""
    every, wanted = spec.runs(), set(guards)
    runs = [r for r in every if r.controller == controller]
    guard_runs = [r for r in every if r.controller in wanted]
    for label in [controller, *sorted(wanted - {r.controller for r in guard_runs})]:
        if not any(r.controller == label for r in runs + guard_runs):
            raise ValueError(f"the spec has no run of controller '{label}'")
    label = spec.controllers[controller]
    # the paper cases run the label's configuration too (its controller overrides)
    own = [f"ppc_controller/{name}={set_text(value, name)}" for name, value in label.set]
    configs, owners = [], []
    for point in points:
        extra = candidate_sets(point)
        configs += [resolve(spec.preset, sets=list(r.sets) + extra) for r in runs + guard_runs]
        configs += [resolve("default", sets=own + extra, scenario=s, controller=label.controller_type)
                    for s in ("step", "sine")]
        owners.append(len(runs) + len(guard_runs) + 2)
    # the targets do not depend on the candidate: candidate 0's configurations give them
    targets = [(target(cfg), realtime_timing(cfg)) for cfg in configs[:len(runs)]]
    results = run_batch(configs, spec.duration, spec.steady_window, threads=threads)
    out, at = [], 0
    for point, n in zip(points, owners):
        mine = results[at:at + n]
        scored = _score(point, runs, targets, mine[:len(runs)], mine[n - 2:])
        guarded = mine[len(runs):n - 2]
        scored["guard_runs"] = len(guarded)
        scored["guard_failed"] = sum(r["status"] != "ok" for r in guarded)
        out.append(scored)
        at += n
    return out


def _score(point: dict, runs, targets: list[tuple[float, bool]], spec_results: list[dict],
           paper: list[dict]) -> dict:
    """``targets``: (M_e target [m], realtime timing) of each spec run."""
    ok = [_succeeded(r) for r in spec_results]
    ratios = {False: [], True: []}  # lockstep / realtime timing
    for (goal, late), r, good in zip(targets, spec_results, ok):
        if good:
            ratios[late].append(r["metrics"]["max_abs_z1"] / goal)
    scored = ratios[False] or ratios[True]
    step, sine = paper
    paper_ok = (all(_succeeded(r) for r in paper)
                and step["metrics"]["max_abs_z1"] <= PAPER_TARGETS["step"]
                and sine["metrics"]["max_abs_z1"] <= PAPER_TARGETS["sine"]
                and step["metrics"]["max_abs_u"] <= PAPER_TARGETS["max_abs_u_step"])
    failures = [(run.run, run.scenario, r["status"], r["fault_cause"])
                for run, r, good in zip(runs, spec_results, ok) if not good]
    return {"point": dict(point), "runs": len(runs), "succeeded": int(sum(ok)),
            "worst": max(scored) if scored else math.inf,
            "p95": float(np.percentile(scored, 95)) if scored else math.inf,
            "worst_realtime": max(ratios[True]) if ratios[True] else None,
            "paper_ok": bool(paper_ok),
            "paper_um": {name: (None if r["metrics"]["max_abs_z1"] is None
                                else r["metrics"]["max_abs_z1"] * 1e6)
                         for name, r in zip(("step", "sine"), paper)},
            "first_failures": failures[:5]}


def rank_key(result: dict):
    """Sort key: meeting everything first (by worst ratio, then worst realtime ratio), then
    fewest failures."""
    guard_failed = result.get("guard_failed", 0)
    complete = result["paper_ok"] and result["succeeded"] == result["runs"] and not guard_failed
    late = result.get("worst_realtime")
    return (not complete, result["runs"] - result["succeeded"] + guard_failed
            + (0 if result["paper_ok"] else 1), result["worst"],
            math.inf if late is None else late)


def adopted(record: dict) -> dict:
    """The result a search record's preset was taken from: its ``winner_result``, or the
    candidate ``adopted_id`` names (one of ``top``, chosen on checks outside the tuning spec;
    its ``note`` says why)."""
    if "adopted_id" not in record:
        return record["winner_result"]
    chosen = [r for r in record["top"] if r["id"] == record["adopted_id"]]
    if not chosen:
        raise ValueError(f"adopted_id {record['adopted_id']} is not among the record's top results")
    return chosen[0]


def best(results: Iterable[dict]) -> dict:
    """The best result by :func:`rank_key`."""
    return min(results, key=rank_key)


# ----------------------------------------------------------------------------- the search
def _late(result: dict) -> str:
    late = result.get("worst_realtime")
    return "" if late is None else f"realtime {late:.3f} "


def _batches(points, size: int):
    it = iter(points)
    while chunk := list(itertools.islice(it, size)):
        yield chunk


def inputs(args, earlier: dict | None):
    """``(spec, space, first, settings)`` of ``tune.sh --spec``: the spec, the searched space,
    candidate 0 and what defines the search (a ValueError: one line naming the problem)."""
    from .study_spec import load_spec
    from .tuning import ROBUST_SETTINGS, current_point, search_space

    space = search_space(args.search)  # a bad range is refused before the spec's runs are built
    try:
        spec = load_spec(args.spec)
        digest = hashlib.sha256(Path(args.spec).read_bytes()).hexdigest()
    except (ParamError, OSError) as exc:
        raise ValueError(f"--spec {args.spec}: {exc}") from None
    for label in [args.study_controller] + args.guard:
        if label not in spec.controllers:
            raise ValueError(f"{args.spec} has no controller '{label}' (controllers: "
                             f"{', '.join(spec.controllers)})")
    first = current_point(space)
    if args.start:  # continue a search: its winner (the searched values) is candidate 0
        try:
            won = json.loads(Path(args.start).read_text())["winner_result"]["searched"]
            first.update({k: v for k, v in won.items() if k in space})
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"--start {args.start}: not a finished robust search "
                             f"({type(exc).__name__}: {exc})") from None
    settings = dict({k: getattr(args, k) for k in ROBUST_SETTINGS}, spec_sha256=digest)
    if earlier and earlier["settings"].get("spec_sha256") != digest:
        raise ValueError(f"--resume {args.resume}: {args.spec} changed since the search began")
    return spec, space, first, settings


def search(args, spec, space: dict, first: dict, record, report) -> list[dict]:
    """``tune.sh --spec``: candidate 0 (``first``) and ``--candidates`` random points, then
    ``--rounds`` rounds of ``--refine`` points around the best, ``--batch`` candidates per
    batch-engine call; every batch's results into ``record`` (those it holds are taken from
    it), each new one's line to ``report``."""
    from .tuning import ROUND_SPREADS, around, first_stage, overrides

    rng = np.random.default_rng(args.seed)
    results: list[dict] = []
    spreads = ROUND_SPREADS[:args.rounds]
    for stage in range(1 + len(spreads)):
        points = (first_stage(rng, first, space, args.candidates) if stage == 0 else
                  around(rng, best(results)["searched"], spreads[stage - 1], space,
                         args.refine))
        for chunk in _batches(points, args.batch):
            ids = range(len(results), len(results) + len(chunk))
            known = [record.known(i, raw) for i, raw in zip(ids, chunk)]
            todo = [overrides(raw) for raw, k in zip(chunk, known) if k is None]
            fresh = iter(evaluate(todo, spec, args.study_controller, guards=args.guard)
                         if todo else [])
            new = []
            for i, raw, r in zip(ids, chunk, known):
                if r is None:
                    r = next(fresh)
                    r.update(id=i, stage=stage + 1, searched=raw)
                    new.append(r)
                results.append(r)
            record.add(new)
            for r in new:
                report.line(f"succeeded {r['succeeded']}/{r['runs']} guards failed "
                            f"{r['guard_failed']}/{r['guard_runs']} worst {r['worst']:.3f} "
                            f"{_late(r)}paper_ok {r['paper_ok']} {r['paper_um']} <- "
                            f"{json.dumps(r['searched'])}")
    return results


def search_main(args, spec, space: dict, first: dict, record, report) -> int:
    """:func:`search`, then the result into ``record`` (finished) and the winner on stdout."""
    results = sorted(search(args, spec, space, first, record, report), key=rank_key)
    winner = results[0]
    record.finish({"command": record.command, "spec": args.spec,
                   "controller": args.study_controller, "seed": args.seed,
                   "evaluated": len(results), "wall_time_s": record.wall_time(),
                   "winner": winner["point"], "winner_result": winner,
                   "baseline_result": next(r for r in results if r["id"] == 0),
                   "top": results[:10]})
    print("winner overrides:", json.dumps(winner["point"]))
    print(f"winner: succeeded {winner['succeeded']}/{winner['runs']}, worst M_e/target "
          f"{winner['worst']:.3f}, {_late(winner)}paper cases {winner['paper_um']} um (targets "
          f"met: {winner['paper_ok']})")
    print(f"{len(results)} candidates in {record.wall_time()} s -> {record.path}")
    return 0
