"""Reproducible tuning of the ``default`` preset: seeded random search, then local refinement.

    scripts/tune.sh [--controller aappc|pid] [--seed 1] [--candidates 48] [--refine 24] [--jobs 2]
                    [--out FILE.json] [--duration S] [--[no-]progress]

Main entry: :func:`main` (paper cases for AAPPC/AAC, ``--spec FILE.yaml`` robust search on the
batch engine, ``--controller pid`` over a class of set-ups). Constraints, scores and where the
winners go: docs/OFFLINE.md, "Tuning".
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from functools import partial
from multiprocessing import Pool

import numpy as np

from axis_runtime.config import resolve
from axis_offline.report import progress_bar
from axis_offline.simulation import simulate
from ppc_controller.registry import LAWS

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
    """The parameter values of a searched point: each PPF final = its initial / the ratio
    (``phi<i>_ratio`` when searched, else :data:`PPF_RATIO`)."""
    out = {k: v for k, v in point.items() if not k.endswith("_ratio")}
    for i in (1, 2, 3):
        key = f"phi{i}_initial"
        if key in out:
            ratio = point.get(f"phi{i}_ratio", PPF_RATIO[f"phi{i}"])
            out[f"phi{i}_final"] = out[key] / ratio
    return out


def _chatter(run) -> float:
    """Largest sample-to-sample |du| after the first second, over u's range."""
    after = run["t"] >= 1.0  # whole run after the first second, not only the steady window
    du = np.abs(np.diff(run["u"][after])).max() if after.sum() > 1 else np.inf
    return float(du / run.metrics["u_range"]) if run.metrics["u_range"] else np.inf


def evaluate(point: dict, duration: float = DURATION) -> dict:
    """One AAPPC/AAC candidate (docs/OFFLINE.md, "Tuning")."""
    sets = [f"ppc_controller/{k}={v!r}" for k, v in overrides(point).items()]
    res = {}
    for scenario in ("step", "sine"):
        for controller in ("aappc", "aac"):
            run = simulate(resolve("default", None, sets, scenario, controller), duration)
            m = dict(run.metrics)
            m["du_to_range_after_1s"] = _chatter(run)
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


def sample(rng: np.random.Generator, center: dict | None, spread: float, space=None) -> dict:
    point = {}
    for name, (lo, hi, log) in (space or SPACE).items():
        if center is None:
            x = math.exp(rng.uniform(math.log(lo), math.log(hi))) if log else rng.uniform(lo, hi)
        elif log:
            x = center[name] * math.exp(rng.normal(0.0, spread))
            x = min(hi, max(lo, x))
        else:
            x = min(hi, max(lo, center[name] + rng.normal(0.0, spread) * (hi - lo)))
        point[name] = float(f"{x:.3g}")
    return point


def baseline() -> dict:
    from ppc_controller.parameters import CONTROLLER_CORE
    defaults = CONTROLLER_CORE.preset("paper")
    base = {name: defaults[name] for name in SPACE}
    base.update({"phi1_initial": 4e-4, "phi2_initial": 0.4, "phi3_initial": 150.0,
                 "robust_gain_2": 0.01, "robust_gain_3": 1.0})
    return base


# ----------------------------------------------------------------------------- PID baseline
#: searched PID parameter -> (low, high, log scale); anti-windup values are not searched (the
#: paper's set-ups do not saturate the valve), they stay at their declared defaults
PID_SPACE = {
    "pid.kp": (200.0, 3000.0, True), "pid.ki": (3e3, 3e5, True),
    "pid.kd": (0.0, 3.0, False), "pid.feedforward": (0.8, 1.0, False),
}
#: the class of set-ups: (label, scenario, extra --set items, duration [s])
_OTHER_PLANT_1 = ["hydraulic_plant/load_mass=36.0", "hydraulic_plant/bulk_modulus=560000000.0",
                  "hydraulic_plant/viscous_friction.offset=4800.0",
                  "hydraulic_plant/load_force.offset=400.0"]
_OTHER_PLANT_2 = ["hydraulic_plant/load_mass=24.0", "hydraulic_plant/bulk_modulus=840000000.0",
                  "hydraulic_plant/viscous_friction.offset=3200.0",
                  "hydraulic_plant/flow_gain=7.5e-08", "hydraulic_plant/load_force.offset=200.0"]
PID_RUNS = (
    ("step", "step", [], DURATION),
    ("sine", "sine", [], DURATION),
    ("step_fast", "step", ["step.high=0.03", "step.period=6.0", "step.ramp_time=0.8"], 20.0),
    ("sine_fast", "sine", ["sine.amplitude=0.008", "sine.frequency=0.8"], 20.0),
    ("step_plant1", "step", _OTHER_PLANT_1, 20.0),
    ("sine_plant2", "sine", _OTHER_PLANT_2, 20.0),
)
PID_TARGET = {"step": 2e-6, "sine": 3e-6}


def evaluate_pid(point: dict, duration: float = DURATION) -> dict:
    """One PID candidate over :data:`PID_RUNS` (docs/OFFLINE.md, "Tuning"), each run at most
    ``duration`` seconds."""
    sets = [f"ppc_controller/{k}={v!r}" for k, v in point.items()]
    z1, chatter, ok, worst = {}, {}, True, 0.0
    max_u_step = None
    for label, scenario, extra, length in PID_RUNS:
        run = simulate(resolve("default", None, sets + extra, scenario, "pid"),
                       min(length, duration))
        m = run.metrics
        ok = ok and run.ok
        z1[label] = None if m["max_abs_z1"] is None else m["max_abs_z1"] * 1e6
        chatter[label] = _chatter(run) if run.ok else math.inf
        worst = max(worst, m["max_abs_z1"] / PID_TARGET[scenario] if run.ok else math.inf)
        if label == "step":
            max_u_step = m["max_abs_u"]
    feasible = ok and max_u_step <= 0.25 and all(c <= 0.01 for c in chatter.values())
    return {"point": point, "feasible": bool(feasible), "score": worst, "z1_um": z1,
            "max_u_step": max_u_step, "chatter": chatter}


def baseline_pid() -> dict:
    """Starting point (id 0), fixed so that the search is reproducible whatever the declared
    defaults are: k_p from the valve-cylinder velocity gain K_v = k_q sqrt((P_s - P_r)/2) / A
    = 0.195 m/(s V) for a position-loop crossover k_p K_v = 78 1/s (well below the hydraulic
    resonance, about 980 rad/s), k_i = 20 k_p, no D term, full feed-forward."""
    return {"pid.kp": 400.0, "pid.ki": 8000.0, "pid.kd": 0.0, "pid.feedforward": 1.0}


def _table_pid(results) -> list[str]:
    labels = [label for label, *_ in PID_RUNS]
    table = ["| rank | id | feasible | score | " + " | ".join(f"{x} um" for x in labels)
             + " | max u step V | " + " | ".join(n.split(".", 1)[1] for n in PID_SPACE) + " |",
             "|---|---|---|---|" + "---|" * (len(labels) + 1 + len(PID_SPACE))]
    for rank, r in enumerate(results[:12], 1):
        table.append(f"| {rank} | {r['id']} | {r['feasible']} | {r['score']:.3f} | "
                     + " | ".join(_fmt(r["z1_um"][x]) for x in labels)
                     + f" | {r['max_u_step']:.4f} | "
                     + " | ".join(f"{r['point'][n]:.4g}" for n in PID_SPACE) + " |")
    return table


# ----------------------------------------------------------------------------- search
def rank_key(r: dict):
    return (not r["feasible"], r["score"])


def _fmt(x) -> str:
    return "fault" if x is None else f"{x:.3f}"


def _table_aappc(results) -> list[str]:
    table = ["| rank | id | feasible | score | AAPPC step um | AAC step um | AAPPC sine um | AAC sine um | max u step V |",
             "|---|---|---|---|---|---|---|---|---|"]
    for rank, r in enumerate(results[:12], 1):
        z = r["z1_um"]
        table.append(f"| {rank} | {r['id']} | {r['feasible']} | {r['score']:.3f} | {_fmt(z['aappc_step'])} | "
                     f"{_fmt(z['aac_step'])} | {_fmt(z['aappc_sine'])} | {_fmt(z['aac_sine'])} | {r['max_u_step']:.4f} |")
    return table


#: law (family) -> (evaluate, search space, starting point, derived overrides, table, default --out)
SEARCHES = {
    "aappc": (evaluate, SPACE, baseline, overrides, _table_aappc,
              "out/tune/paper_cases.json"),
    "pid": (evaluate_pid, PID_SPACE, baseline_pid, dict, _table_pid, "out/tune/pid.json"),
}


def _each(results, done: int, total: int, bar, start: float):
    """Yield every candidate's result as it comes in: its line on stdout, the bar advanced
    (a disabled bar does not count, hence ``done``)."""
    for r in results:
        done += 1
        bar.update(1)
        z = ", ".join(f"{k} {_fmt(v)}" for k, v in r["z1_um"].items())
        bar.write(f"[{done}/{total} {time.time() - start:6.1f} s] feasible={r['feasible']} "
                  f"score={r['score']:.3f}: {z} um <- {json.dumps(r['point'])}", file=sys.stdout)
        sys.stdout.flush()
        yield r


#: the robust search (``--spec``): SPACE with wider prescribed bounds
ROBUST_SPACE = dict(SPACE, phi1_initial=(5e-5, 2e-3, True), phi2_initial=(0.05, 2.0, True),
                    phi3_initial=(50.0, 3000.0, True), k3=(50.0, 1000.0, True),
                    adaptation_rate_2=(20.0, 2e5, True), adaptation_rate_3=(700.0, 7e6, True),
                    # theta_4 (-f/m) must follow the envelope's 0-200 N load sine: the range
                    # spans the rate's useful values (docs/OFFLINE.md, "Tuning")
                    adaptation_rate_4=(7.0, 2e4, True))


def current_point(space) -> dict:
    """The declared default of every searched parameter (candidate 0); ``phi<i>_ratio`` is the
    default's Phi_i0 / Phi_iinf."""
    from ppc_controller.parameters import CONTROLLER_CORE
    defaults = CONTROLLER_CORE.preset("default")
    return {name: (defaults[f"{name[:4]}_initial"] / defaults[f"{name[:4]}_final"]
                   if name.endswith("_ratio") else defaults[name]) for name in space}


def search_space(extra: list[str]) -> dict:
    """:data:`ROBUST_SPACE` with the ``--search NAME=LO:HI`` ranges (log scale when LO > 0);
    NAME is a double parameter of the controller or ``phi<i>_ratio`` (Phi_i0 / Phi_iinf)."""
    from ppc_controller.parameters import CONTROLLER_CORE
    space = dict(ROBUST_SPACE)
    doubles = {s.name for s in CONTROLLER_CORE.specs if s.type_name == "double"}
    for item in extra:
        name, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            low, high = float(lo), float(hi)
        except ValueError:
            raise SystemExit(f"tune.sh: error: --search {item!r}: expected NAME=LO:HI") from None
        if name not in doubles and name not in ("phi1_ratio", "phi2_ratio", "phi3_ratio"):
            raise SystemExit(f"tune.sh: error: --search {item!r}: '{name}' is not a double "
                             "parameter of the controller nor phi1_ratio/phi2_ratio/phi3_ratio")
        if not low < high:
            raise SystemExit(f"tune.sh: error: --search {item!r}: needs LO < HI")
        if name.endswith("_ratio") and low <= 1.0:
            raise SystemExit(f"tune.sh: error: --search {item!r}: a PPF ratio must be > 1")
        space[name] = (low, high, low > 0.0)
    return space


def _late(result: dict) -> str:
    late = result.get("worst_realtime")
    return "" if late is None else f"realtime {late:.3f} "


def robust_main(args, argv) -> int:
    """``--spec``: candidates scored over every run of the spec on the batch engine."""
    from axis_offline import robust_tune
    from axis_offline.study_spec import load_spec

    spec = load_spec(args.spec)
    for label in [args.study_controller] + args.guard:
        if label not in spec.controllers:
            print(f"tune.sh: error: {args.spec} has no controller '{label}' (controllers: "
                  f"{', '.join(spec.controllers)})", file=sys.stderr)
            return 2
    rng = np.random.default_rng(args.seed)
    start = time.time()
    space = search_space(args.search)
    first = current_point(space)
    if args.start:  # continue a search: its winner (the searched values) is candidate 0
        earlier = json.loads(open(args.start).read())["winner_result"]["searched"]
        first.update({k: v for k, v in earlier.items() if k in space})
    stages = [[first] + [sample(rng, None, 0.0, space) for _ in range(args.candidates)]]
    spreads = [0.3, 0.15, 0.08, 0.04][:max(0, args.rounds)]
    total = len(stages[0]) + args.refine * len(spreads)
    results: list[dict] = []
    with progress_bar(total=total, desc="candidates", unit="cand", enabled=args.progress) as bar:
        for stage in range(1 + len(spreads)):
            if stage:
                top = robust_tune.best(results)
                stages.append([sample(rng, top["searched"], spreads[stage - 1], space)
                               for _ in range(args.refine)])
            batch = stages[stage]
            for i in range(0, len(batch), args.batch):
                chunk = [overrides(p) for p in batch[i:i + args.batch]]
                for r, raw in zip(robust_tune.evaluate(chunk, spec, args.study_controller,
                                                       guards=args.guard),
                                  batch[i:i + args.batch]):
                    r.update(id=len(results), stage=stage + 1, searched=raw)
                    results.append(r)
                    bar.update(1)
                    bar.write(f"[{len(results)}/{total} {time.time() - start:6.1f} s] "
                              f"succeeded {r['succeeded']}/{r['runs']} guards failed "
                              f"{r['guard_failed']}/{r['guard_runs']} worst {r['worst']:.3f} "
                              f"{_late(r)}paper_ok {r['paper_ok']} {r['paper_um']} <- "
                              f"{json.dumps(raw)}", file=sys.stdout)
                    sys.stdout.flush()
    results.sort(key=robust_tune.rank_key)
    winner = results[0]
    summary = {"command": "scripts/tune.sh " + " ".join(argv if argv is not None else sys.argv[1:]),
               "spec": args.spec, "controller": args.study_controller, "seed": args.seed,
               "evaluated": len(results), "wall_time_s": round(time.time() - start, 1),
               "winner": winner["point"], "winner_result": winner,
               "baseline_result": next(r for r in results if r["id"] == 0),
               "top": results[:10]}
    out_path = args.out or "out/tune/robust.json"
    os.makedirs(os.path.dirname(out_path) or ".", exist_ok=True)
    with open(out_path, "w") as fh:
        json.dump(summary, fh, indent=1, default=float)
    print("winner overrides:", json.dumps(winner["point"]))
    print(f"winner: succeeded {winner['succeeded']}/{winner['runs']}, worst M_e/target "
          f"{winner['worst']:.3f}, {_late(winner)}paper cases {winner['paper_um']} um (targets met: "
          f"{winner['paper_ok']})")
    print(f"{len(results)} candidates in {summary['wall_time_s']} s -> {out_path}")
    return 0


def main(argv=None) -> int:
    argv_list = sys.argv[1:] if argv is None else list(argv)
    if any(a == "--plant" or a.startswith("--plant=") for a in argv_list):
        from axis_offline.plant_tune import main as plant_main  # tuning for an identified axis

        return plant_main(argv_list)
    ap = argparse.ArgumentParser(prog="tune.sh", description=__doc__.split("\n")[0])
    ap.add_argument("--controller", choices=[c for c in SEARCHES if c in LAWS], default="aappc",
                    help="the law whose preset is tuned (aappc: AAPPC and AAC together)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--candidates", type=int, default=48)
    ap.add_argument("--refine", type=int, default=24)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="result file (default: per law, see --help)")
    ap.add_argument("--duration", type=float, default=DURATION, metavar="S",
                    help="every run at most S seconds (default 40: the paper's runs)")
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                    help="progress bar on stderr (candidates, ETA); default: only when stderr "
                    "is a terminal")
    ap.add_argument("--spec", metavar="FILE.yaml", default=None,
                    help="robust search: score every candidate over the runs of this study "
                    "spec on the batch engine (AAPPC; see axis_offline.robust_tune)")
    ap.add_argument("--study-controller", default="aappc", metavar="LABEL",
                    help="with --spec: the spec's controller label whose runs are scored")
    ap.add_argument("--guard", action="append", default=[], metavar="LABEL",
                    help="with --spec: another controller label of the spec whose runs must "
                         "also end without a fault (a law sharing the preset, e.g. aac); "
                         "repeatable")
    ap.add_argument("--rounds", type=int, default=2, help="with --spec: refinement rounds")
    ap.add_argument("--start", metavar="RESULT.json", default=None,
                    help="with --spec: start from the winner of an earlier robust search")
    ap.add_argument("--batch", type=int, default=6,
                    help="with --spec: candidates per batch-engine call")
    ap.add_argument("--search", action="append", default=[], metavar="NAME=LO:HI",
                    help="with --spec: also search NAME in [LO, HI] (log scale when LO > 0); "
                         "NAME = a double parameter of the controller or phi<i>_ratio "
                         "(Phi_i0 / Phi_iinf, default 2, 2, 3); repeatable")
    args = ap.parse_args(argv)
    if args.spec:
        return robust_main(args, argv)
    evaluate_one, space, start_point, derived, make_table, default_out = SEARCHES[args.controller]
    out_path = args.out or default_out
    rng = np.random.default_rng(args.seed)
    start = time.time()
    stage1 = [start_point()] + [sample(rng, None, 0.0, space) for _ in range(args.candidates)]
    job = partial(evaluate_one, duration=args.duration)
    total = len(stage1) + args.refine
    with Pool(args.jobs) as pool, progress_bar(total=total, desc="candidates", unit="cand",
                                               enabled=args.progress) as bar:
        results = list(_each(pool.imap(job, stage1), 0, total, bar, start))
        best = min(results, key=rank_key)
        stage2 = [sample(rng, best["point"], 0.25, space) for _ in range(args.refine)]
        results += list(_each(pool.imap(job, stage2), len(results), total, bar, start))
    for i, r in enumerate(results):
        r["id"] = i
        r["stage"] = 1 if i < len(stage1) else 2
    results.sort(key=rank_key)
    winner = results[0]
    table = make_table(results)
    summary = {"command": "scripts/tune.sh " + " ".join(argv if argv is not None else sys.argv[1:]),
               "controller": args.controller,
               "seed": args.seed, "evaluated": len(results), "wall_time_s": round(time.time() - start, 1),
               "winner": derived(winner["point"]), "winner_result": winner,
               "baseline_result": next(r for r in results if r["id"] == 0), "table": table,
               "all": results}
    os.makedirs(os.path.dirname(out_path) or ".", exist_ok=True)
    with open(out_path, "w") as fh:
        json.dump(summary, fh, indent=1, default=float)
    print("\n".join(table))
    print("winner overrides:", json.dumps(derived(winner["point"])))
    print(f"{len(results)} candidates in {summary['wall_time_s']} s -> {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
