"""Reproducible tuning of the ``default`` preset: seeded random search, then local refinement.

    scripts/tune.sh [--controller aappc|pid] [--seed 1] [--candidates 48] [--refine 24] [--jobs 2]
                    [--out FILE.json] [--duration S] [--[no-]progress]
    scripts/tune.sh --resume FILE.json [--jobs N]

Main entry: :func:`main` (paper cases for AAPPC/AAC, ``--spec FILE.yaml`` robust search on the
batch engine, ``--controller pid`` over a class of set-ups). The result file is the search's
record while it runs (every finished candidate, :mod:`axis_offline.tune_record`); SIGINT or
SIGTERM ends it with one line and 130 or 143, ``--resume`` continues it to the result of an
uninterrupted search. Constraints, scores and where the winners go: docs/OFFLINE.md, "Tuning".
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from collections import deque
from functools import partial
from multiprocessing import Pool

import numpy as np

from axis_runtime.cli import Parser, fail, real, whole
from axis_runtime.config import resolve
from axis_offline.report import progress_bar
from axis_offline.simulation import simulate
from axis_offline.stopping import catch_signals, exit_status, quiet_worker, signal_name
from axis_offline.tune_record import (RecordError, SearchRecord, adopt_settings, check_counts,
                                      fresh_out, load_record)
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
    NAME is a double parameter of the controller or ``phi<i>_ratio`` (Phi_i0 / Phi_iinf). A
    ValueError (one line, naming the item) for a bad one."""
    from ppc_controller.parameters import CONTROLLER_CORE
    space = dict(ROBUST_SPACE)
    doubles = {s.name for s in CONTROLLER_CORE.specs if s.type_name == "double"}
    for item in extra:
        name, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            low, high = float(lo), float(hi)
        except ValueError:
            raise ValueError(f"--search {item!r}: expected NAME=LO:HI") from None
        if name not in doubles and name not in ("phi1_ratio", "phi2_ratio", "phi3_ratio"):
            raise ValueError(f"--search {item!r}: '{name}' is not a double parameter of the "
                             "controller nor phi1_ratio/phi2_ratio/phi3_ratio")
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"--search {item!r}: needs LO < HI, both finite")
        if name.endswith("_ratio") and low <= 1.0:
            raise ValueError(f"--search {item!r}: a PPF ratio must be > 1")
        space[name] = (low, high, low > 0.0)
    return space


# ----------------------------------------------------------------------------- the searches
PROG = "tune.sh"
#: what defines a search (a resumed one must have the same), with its default
DEFAULTS = {"controller": "aappc", "seed": 1, "candidates": 48, "refine": 24,
            "duration": DURATION, "spec": None, "study_controller": "aappc", "guard": [],
            "rounds": 2, "start": None, "search": []}
PAPER_SETTINGS = ("controller", "seed", "candidates", "refine", "duration")
ROBUST_SETTINGS = ("spec", "study_controller", "guard", "seed", "candidates", "refine",
                   "rounds", "search", "start")
#: refinement spreads of the robust search, one per round
ROUND_SPREADS = (0.3, 0.15, 0.08, 0.04)
_COUNTS = ("seed", "candidates", "refine", "jobs", "rounds", "batch", "duration")


def first_stage(rng: np.random.Generator, first: dict, space: dict, n: int):
    """Candidate 0 (``first``), then ``n`` seeded random points, each drawn when it is taken."""
    yield first
    for _ in range(n):
        yield sample(rng, None, 0.0, space)


def around(rng: np.random.Generator, center: dict, spread: float, space: dict, n: int):
    """``n`` seeded points around ``center``, each drawn when it is taken."""
    for _ in range(n):
        yield sample(rng, center, spread, space)


def _ordered(pool, job, items, width: int):
    """``(i, point, result)`` of every ``(i, point, known)`` of ``items``, in order: ``known``
    when it is not None, else ``job(point)`` in ``pool`` (at most ``width`` at once)."""
    window: deque = deque()

    def head():
        i, point, got = window.popleft()
        return i, point, got if isinstance(got, dict) else got.get()

    for i, point, known in items:
        window.append((i, point, known if known is not None else pool.apply_async(job, (point,))))
        while window and (len(window) >= width or isinstance(window[0][2], dict)):
            yield head()
    while window:
        yield head()


class _Reporter:
    """Each new candidate's line on stdout and the progress bar (stderr)."""

    def __init__(self, total: int, record: SearchRecord, progress) -> None:
        self.total, self.record, self.start = total, record, time.time()
        self.bar = progress_bar(total=total, desc="candidates", unit="cand", enabled=progress)
        self.bar.update(record.recorded)
        if record.recorded:
            self.bar.write(f"{PROG}: {record.recorded} candidates taken from {record.path}",
                           file=sys.stdout)

    def line(self, text: str) -> None:
        self.bar.update(1)
        self.bar.write(f"[{len(self.record.results)}/{self.total} "
                       f"{time.time() - self.start:6.1f} s] {text}", file=sys.stdout)
        sys.stdout.flush()


def paper_search(args, record: SearchRecord, report: _Reporter) -> list[dict]:
    """The paper-case (or PID) search: candidate 0 and ``--candidates`` random points, then
    ``--refine`` points around the best, in a pool of ``--jobs`` processes."""
    evaluate_one, space, start_point, *_ = SEARCHES[args.controller]
    rng = np.random.default_rng(args.seed)
    job = partial(evaluate_one, duration=args.duration)
    results: list[dict] = []
    with Pool(args.jobs, initializer=quiet_worker) as pool:
        for stage in (1, 2):
            if stage == 1:
                points = first_stage(rng, start_point(), space, args.candidates)
            else:
                best = min(results, key=rank_key)
                points = around(rng, best["point"], 0.25, space, args.refine)
            items = ((i, p, record.known(i, p)) for i, p in enumerate(points, len(results)))
            for i, point, r in _ordered(pool, job, items, 2 * args.jobs):
                if "id" not in r:
                    r.update(id=i, stage=stage)
                    record.add([r])
                    z = ", ".join(f"{k} {_fmt(v)}" for k, v in r["z1_um"].items())
                    report.line(f"feasible={r['feasible']} score={r['score']:.3f}: {z} um <- "
                                f"{json.dumps(point)}")
                results.append(r)
    return results


def paper_main(args, record: SearchRecord, report: _Reporter) -> int:
    _, _, _, derived, make_table, _ = SEARCHES[args.controller]
    results = sorted(paper_search(args, record, report), key=rank_key)
    winner = results[0]
    table = make_table(results)
    record.finish({"command": record.command, "controller": args.controller,
                   "seed": args.seed, "evaluated": len(results),
                   "wall_time_s": record.wall_time(), "winner": derived(winner["point"]),
                   "winner_result": winner,
                   "baseline_result": next(r for r in results if r["id"] == 0),
                   "table": table, "all": results})
    print("\n".join(table))
    print("winner overrides:", json.dumps(derived(winner["point"])))
    print(f"{len(results)} candidates in {record.wall_time()} s -> {record.path}")
    return 0


# ----------------------------------------------------------------------------- command line
def build_parser() -> argparse.ArgumentParser:
    """The options; those of :data:`DEFAULTS` parse to None when not given (see ``--resume``)."""
    ap = Parser(prog=PROG, description=__doc__.split("\n")[0])
    ap.add_argument("--controller", choices=[c for c in SEARCHES if c in LAWS],
                    help="the law whose preset is tuned (aappc, the default: AAPPC and AAC "
                    "together)")
    ap.add_argument("--seed", type=whole, help="default 1")
    ap.add_argument("--candidates", type=whole, help="random candidates (default 48)")
    ap.add_argument("--refine", type=whole, help="refinement candidates (default 24)")
    ap.add_argument("--jobs", type=whole, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", default=None, help="result file, the search's record while it "
                    "runs (default: per law, see docs/OFFLINE.md)")
    ap.add_argument("--resume", metavar="FILE.json", default=None,
                    help="continue the search whose record FILE is (interrupted); its "
                    "settings are the record's")
    ap.add_argument("--duration", type=real, metavar="S",
                    help="every run at most S seconds (default 40: the paper's runs)")
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                    help="progress bar on stderr (candidates, ETA); default: only when stderr "
                    "is a terminal")
    ap.add_argument("--spec", metavar="FILE.yaml", default=None,
                    help="robust search: score every candidate over the runs of this study "
                    "spec on the batch engine (AAPPC; see axis_offline.robust_tune)")
    ap.add_argument("--study-controller", metavar="LABEL",
                    help="with --spec: the spec's controller label whose runs are scored "
                    "(default aappc)")
    ap.add_argument("--guard", action="append", metavar="LABEL",
                    help="with --spec: another controller label of the spec whose runs must "
                         "also end without a fault (a law sharing the preset, e.g. aac); "
                         "repeatable")
    ap.add_argument("--rounds", type=whole, help="with --spec: refinement rounds (default 2)")
    ap.add_argument("--start", metavar="RESULT.json", default=None,
                    help="with --spec: start from the winner of an earlier robust search")
    ap.add_argument("--batch", type=whole, default=6,
                    help="with --spec: candidates per batch-engine call")
    ap.add_argument("--search", action="append", metavar="NAME=LO:HI",
                    help="with --spec: also search NAME in [LO, HI] (log scale when LO > 0); "
                         "NAME = a double parameter of the controller or phi<i>_ratio "
                         "(Phi_i0 / Phi_iinf, default 2, 2, 3); repeatable")
    return ap


def _resume_path(argv: list[str]) -> str | None:
    pre = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    pre.add_argument("--resume")
    try:
        return pre.parse_known_args(argv)[0].resume
    except argparse.ArgumentError:
        return None  # the full parser says what is wrong


def _settle(args, earlier: dict | None) -> str | None:
    """Fill in the search's settings (the record's with ``--resume``, else the defaults) and
    check them; the problem (one line) or None."""
    robust = earlier["search"] == "robust" if earlier else args.spec is not None
    if earlier:
        if args.out is not None:
            return f"--resume {args.resume} continues that record: give no --out"
        args.out = os.path.abspath(args.resume)
    problem = adopt_settings(args, earlier, DEFAULTS)
    if problem:
        return problem
    problem = check_counts(args, _COUNTS)
    if problem:
        return problem
    args.out = args.out or ("out/tune/robust.json" if robust else SEARCHES[args.controller][5])
    return None


def _search(args, argv: list[str], earlier: dict | None) -> int:
    from axis_offline import robust_tune

    problem = _settle(args, earlier)
    if problem:
        return fail(PROG, problem)
    robust = args.spec is not None
    try:
        inputs = robust_tune.inputs(args, earlier) if robust else None
    except ValueError as exc:
        return fail(PROG, str(exc))
    problem = None if earlier else fresh_out(args.out, "--out")
    if problem:
        return fail(PROG, problem)
    settings = inputs[3] if robust else {k: getattr(args, k) for k in PAPER_SETTINGS}
    record = SearchRecord(args.out, "robust" if robust else args.controller, settings,
                          "scripts/tune.sh " + " ".join(argv),
                          key="searched" if robust else "point", earlier=earlier)
    total = 1 + args.candidates + args.refine * (len(ROUND_SPREADS[:args.rounds]) if robust
                                                 else 1)
    try:
        record.write()  # from the start: a stop before the first candidate keeps the settings
        report = _Reporter(total, record, args.progress)
        try:
            if robust:
                return robust_tune.search_main(args, *inputs[:3], record, report)
            return paper_main(args, record, report)
        finally:
            report.bar.close()
    except KeyboardInterrupt:
        print(f"{PROG}: stopped by {signal_name()} after {len(record.results)} of {total} "
              f"candidates; {record.path} keeps them; continue with: scripts/tune.sh "
              f"--resume {shlex.quote(str(record.path))}", file=sys.stderr, flush=True)
        return exit_status()


def _dispatch(argv: list[str]) -> int:
    resume = _resume_path(argv)
    earlier = load_record(resume) if resume else None
    if earlier and earlier["complete"]:
        print(f"{PROG}: {resume}: the search is complete ({earlier.get('evaluated')} "
              "candidates): nothing to resume")
        return 0
    if any(a == "--plant" or a.startswith("--plant=") for a in argv) or (
            earlier and earlier["search"] == "plant"):
        from axis_offline.plant_tune import main as plant_main  # tuning for an identified axis

        return plant_main(argv, earlier)
    return _search(build_parser().parse_args(argv), argv, earlier)


def main(argv=None) -> int:
    """``scripts/tune.sh``: SIGINT/SIGTERM end it with one line and 130/143, the record kept."""
    argv_list = sys.argv[1:] if argv is None else list(argv)
    catch_signals()
    try:
        return _dispatch(argv_list)
    except RecordError as exc:
        return fail(PROG, str(exc), exc.status)
    except KeyboardInterrupt:
        print(f"{PROG}: stopped by {signal_name()} before the search began", file=sys.stderr)
        return exit_status()
    except Exception as exc:  # noqa: BLE001 - an engine error: one line, never a traceback
        return fail(PROG, f"{type(exc).__name__}: {exc}", 1)


if __name__ == "__main__":
    sys.exit(main())
