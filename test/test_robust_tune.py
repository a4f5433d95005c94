"""Robust tuning scores: every candidate over a spec's runs, checked against the batch engine
run directly and against the single-run simulator."""
import math

from axis_tools import robust_tune
from axis_tools.batch import run_batch
from axis_tools.config import resolve
from axis_tools.simulation import simulate
from axis_tools.study_spec import parse_spec

SPEC = {
    "name": "tiny", "duration": 1.5, "steady_window": 0.5, "seed": 3, "draws": 3,
    "controllers": {"aappc": {"controller_type": "aappc"}, "pid": {"controller_type": "pid"}},
    "scenarios": {"step": {"set": {"scenario": "step"}}},
    "uncertain": {"load_force": {"params": "hydraulic_plant/load_force.offset",
                                 "value": {"uniform": [0.0, 1500.0]}}},
}
GOOD = {"k1": 431.0}
BAD = {"gain_scaling": "chi"}  # faults in the first samples (docs/CONTROLLER.md)


def test_scores_count_the_runs_the_batch_engine_gives():
    spec = parse_spec(SPEC)
    good, bad = robust_tune.evaluate([GOOD, BAD], spec, "aappc")
    runs = [r for r in spec.runs() if r.controller == "aappc"]
    assert good["runs"] == bad["runs"] == len(runs) == 4
    direct = run_batch([resolve(spec.preset, sets=list(r.sets) + ["ppc_controller/k1=431.0"])
                        for r in runs], spec.duration, spec.steady_window)
    held = [d for d in direct if d["status"] == "ok" and d["bound_violations"] == 0]
    assert good["succeeded"] == len(held)
    assert good["worst"] == max(d["metrics"]["max_abs_z1"] / 5e-6 for d in held)
    assert bad["succeeded"] == 0 and bad["worst"] == math.inf and not bad["paper_ok"]
    assert bad["first_failures"] and "prescribed bound" in bad["first_failures"][0][3]
    # the paper cases are simulate()'s, with the candidate's values
    step = simulate(resolve("default", sets=["ppc_controller/k1=431.0"], scenario="step",
                            controller="aappc"), spec.duration, steady_window=spec.steady_window)
    assert good["paper_um"]["step"] == step.metrics["max_abs_z1"] * 1e6


def test_ranking_puts_complete_candidates_first():
    a = {"paper_ok": True, "runs": 10, "succeeded": 10, "worst": 0.9}
    b = {"paper_ok": True, "runs": 10, "succeeded": 10, "worst": 0.5}
    c = {"paper_ok": True, "runs": 10, "succeeded": 9, "worst": 0.1}
    d = {"paper_ok": False, "runs": 10, "succeeded": 10, "worst": 0.1}
    assert sorted([a, b, c, d], key=robust_tune.rank_key) == [b, a, c, d]
    assert robust_tune.best([a, c, d]) is a


def test_a_spec_without_the_controller_is_refused():
    spec = parse_spec(SPEC)
    try:
        robust_tune.evaluate([GOOD], spec, "lqr")
    except ValueError as exc:
        assert "lqr" in str(exc)
    else:
        raise AssertionError("no error")
