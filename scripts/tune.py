#!/usr/bin/env python3
"""Reproducible tuning of the ``default`` preset: seeded random search, then local refinement.

    scripts/tune.sh [--seed 1] [--candidates 48] [--refine 24] [--jobs 2] [--out docs/tuning_result.json]

Each candidate is evaluated on the paper's set-up (40 s, 0.5 ms, default plant) for AAPPC and AAC
on Case 1 (step) and Case 2 (sine) with the candidate's parameters (AAC uses the same ones).
Constraints: AAPPC keeps every |chi_i| < 1, max|u| <= 0.25 V in Case 1, and the largest
sample-to-sample change of u after the first second (steady state and every later transition)
is at most 1 % of u's range. The gain ranges keep omega_i k_i T <= 1. The score is the
worst of the target ratios (smaller is better, <= 1 meets every target):
``max|z1|_step / 2 um``, ``max|z1|_sine / 3 um``, ``2 max|z1|_AAPPC / max|z1|_AAC`` (each case).
The result table and the winner go to ``--out``; ``ppc_controller/parameters.py``
(``DEFAULT_TUNED``) holds the winner, and a test checks that the two agree.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from multiprocessing import Pool

import numpy as np

from axis_tools.config import resolve
from ppc_controller.parameters import DEFAULT_TUNED
from axis_tools.simulation import simulate

DURATION = 40.0
#: searched parameter -> (low, high, log scale); the PPF finals follow their initials
SPACE = {
    # omega_i k_i T <= 1: faster discrete loops ring at the sample rate (alternating u)
    "k1": (150.0, 1000.0, True), "k2": (100.0, 1000.0, True), "k3": (50.0, 500.0, True),
    "phi1_initial": (1e-4, 8e-4, True), "phi2_initial": (0.1, 0.8, True),
    "phi3_initial": (50.0, 400.0, True),
    "adaptation_rate_1": (4e6, 4e8, True), "adaptation_rate_2": (2e3, 2e5, True),
    "adaptation_rate_3": (7e4, 7e6, True), "adaptation_rate_4": (7.0, 700.0, True),
    "adaptation_rate_6": (1e5, 1e7, True), "robust_gain_2": (1e-3, 1.0, True),
    "robust_gain_3": (0.1, 100.0, True),
}
PPF_RATIO = {"phi1": 2.0, "phi2": 2.0, "phi3": 3.0}  # Phi_i0 / Phi_i_inf as printed


def overrides(point: dict) -> dict:
    out = dict(point)
    for i in (1, 2, 3):
        key = f"phi{i}_initial"
        if key in out:
            out[f"phi{i}_final"] = out[key] / PPF_RATIO[f"phi{i}"]
    return out


def evaluate(point: dict) -> dict:
    sets = [f"ppc_controller/{k}={v!r}" for k, v in overrides(point).items()]
    res = {}
    for scenario in ("step", "sine"):
        for controller in ("aappc", "aac"):
            run = simulate(resolve("default", None, sets, scenario, controller), DURATION)
            m = dict(run.metrics)
            after = run["t"] >= 1.0  # whole run after the first second, not only the steady window
            du = np.abs(np.diff(run["u"][after])).max() if after.sum() > 1 else np.inf
            m["du_to_range_after_1s"] = float(du / m["u_range"]) if m["u_range"] else np.inf
            res[f"{controller}_{scenario}"] = m
    a_step, a_sine = res["aappc_step"], res["aappc_sine"]
    feasible = (a_step["bounds_held"] and a_sine["bounds_held"] and a_step["max_abs_u"] <= 0.25
                and all(res[k]["du_to_range_after_1s"] <= 0.01 for k in ("aappc_step", "aappc_sine")))
    score = math.inf
    if a_step["status"] == "ok" and a_sine["status"] == "ok":
        ratios = [a_step["max_abs_z1"] / 2e-6, a_sine["max_abs_z1"] / 3e-6]
        for case in ("step", "sine"):
            aac = res[f"aac_{case}"]
            ratios.append(2 * res[f"aappc_{case}"]["max_abs_z1"] / aac["max_abs_z1"]
                          if aac["status"] == "ok" and aac["max_abs_z1"] else 0.0)
        score = max(ratios)
    return {"point": point, "feasible": bool(feasible), "score": score,
            "z1_um": {k: (None if v["max_abs_z1"] is None else v["max_abs_z1"] * 1e6) for k, v in res.items()},
            "max_u_step": a_step["max_abs_u"], "max_chi_step": a_step["max_abs_chi"],
            "max_chi_sine": a_sine["max_abs_chi"]}


def sample(rng: np.random.Generator, center: dict | None, spread: float) -> dict:
    point = {}
    for name, (lo, hi, log) in SPACE.items():
        if center is None:
            x = math.exp(rng.uniform(math.log(lo), math.log(hi))) if log else rng.uniform(lo, hi)
        else:
            x = center[name] * math.exp(rng.normal(0.0, spread))
            x = min(hi, max(lo, x))
        point[name] = float(f"{x:.3g}")
    return point


def baseline() -> dict:
    from ppc_controller.parameters import CONTROLLER_CORE
    defaults = CONTROLLER_CORE.preset("paper")
    base = {name: defaults[name] for name in SPACE}
    base.update({"phi1_initial": 4e-4, "phi2_initial": 0.4, "phi3_initial": 150.0,
                 "robust_gain_2": 0.01, "robust_gain_3": 1.0})
    return base


def rank_key(r: dict):
    return (not r["feasible"], r["score"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tune.sh", description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--candidates", type=int, default=48)
    ap.add_argument("--refine", type=int, default=24)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="docs/tuning_result.json")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    start = time.time()
    stage1 = [baseline()] + [sample(rng, None, 0.0) for _ in range(args.candidates)]
    with Pool(args.jobs) as pool:
        results = pool.map(evaluate, stage1)
        best = min(results, key=rank_key)
        stage2 = [sample(rng, best["point"], 0.25) for _ in range(args.refine)]
        results += pool.map(evaluate, stage2)
    for i, r in enumerate(results):
        r["id"] = i
        r["stage"] = 1 if i < len(stage1) else 2
    results.sort(key=rank_key)
    winner = results[0]
    table = ["| rank | id | feasible | score | AAPPC step um | AAC step um | AAPPC sine um | AAC sine um | max u step V |",
             "|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda x: "fault" if x is None else f"{x:.3f}"  # noqa: E731
    for rank, r in enumerate(results[:12], 1):
        z = r["z1_um"]
        table.append(f"| {rank} | {r['id']} | {r['feasible']} | {r['score']:.3f} | {fmt(z['aappc_step'])} | "
                     f"{fmt(z['aac_step'])} | {fmt(z['aappc_sine'])} | {fmt(z['aac_sine'])} | {r['max_u_step']:.4f} |")
    summary = {"command": "scripts/tune.sh " + " ".join(argv if argv is not None else sys.argv[1:]),
               "seed": args.seed, "evaluated": len(results), "wall_time_s": round(time.time() - start, 1),
               "winner": overrides(winner["point"]), "winner_result": winner,
               "baseline_result": next(r for r in results if r["id"] == 0), "table": table,
               "all": results}
    with open(args.out, "w") as fh:
        json.dump(summary, fh, indent=1, default=float)
    print("\n".join(table))
    print("winner overrides:", json.dumps(overrides(winner["point"])))
    print(f"{len(results)} candidates in {summary['wall_time_s']} s -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
