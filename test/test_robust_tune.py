"""Robust tuning scores: every candidate over a spec's runs, checked against the batch engine
run directly and against the single-run simulator."""
import math

import pytest

from axis_offline import robust_tune
from axis_offline.batch import run_batch
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from axis_offline.study_spec import parse_spec

pytestmark = pytest.mark.unit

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


def test_the_paper_cases_run_the_labels_overrides():
    """A label with controller overrides: its paper cases get them too (with the candidate's)."""
    spec_dict = dict(SPEC, controllers={"aappc_be": {
        "controller_type": "aappc",
        "set": {"command_filter_discretization": "backward_euler", "filter_gain_2": 40000.0}}})
    spec = parse_spec(spec_dict)
    (good,) = robust_tune.evaluate([GOOD], spec, "aappc_be")
    sets = ["ppc_controller/command_filter_discretization=backward_euler",
            "ppc_controller/filter_gain_2=40000.0", "ppc_controller/k1=431.0"]
    step = simulate(resolve("default", sets=sets, scenario="step", controller="aappc"),
                    spec.duration, steady_window=spec.steady_window)
    plain = simulate(resolve("default", sets=sets[2:], scenario="step", controller="aappc"),
                     spec.duration, steady_window=spec.steady_window)
    assert good["paper_um"]["step"] == step.metrics["max_abs_z1"] * 1e6
    assert step.metrics["max_abs_z1"] != plain.metrics["max_abs_z1"]


def _tune(*args):
    import subprocess
    import sys
    from pathlib import Path
    spec = Path(__file__).resolve().parent.parent / "config" / "studies" / "tune_default.yaml"
    return subprocess.run([sys.executable, "-m", "axis_offline.tuning", "--spec", str(spec), *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.graph
def test_a_bad_search_range_is_one_line_naming_it():
    for arg, words in (("k9=1:2", "'k9' is not a double parameter"),
                       ("k1=5:1", "needs LO < HI"), ("k1=a:b", "expected NAME=LO:HI"),
                       ("phi3_ratio=0.5:3", "must be > 1")):
        proc = _tune("--search", arg, "--candidates", "0", "--refine", "0", "--out", "/dev/null")
        assert proc.returncode != 0, arg
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr, proc.stderr


def test_a_searched_ppf_ratio_sets_the_final_bound():
    from axis_offline import tuning as tune
    out = tune.overrides({"phi3_initial": 300.0, "phi3_ratio": 1.5, "phi2_initial": 0.2})
    assert out == {"phi3_initial": 300.0, "phi3_final": 200.0, "phi2_initial": 0.2,
                   "phi2_final": 0.1}
    space = tune.search_space(["phi3_ratio=1.2:4", "filter_gain_2=5000:200000"])
    assert space["phi3_ratio"] == (1.2, 4.0, True) and space["filter_gain_2"][:2] == (5000.0, 2e5)
    from ppc_controller.parameters import CONTROLLER_CORE
    default = CONTROLLER_CORE.preset("default")
    start = tune.current_point(space)
    assert start["phi3_ratio"] == default["phi3_initial"] / default["phi3_final"]
    assert start["filter_gain_2"] == default["filter_gain_2"]


def test_targets_follow_the_reference_and_the_realtime_timing():
    """The target is the reference signal's (whatever the scenario's label), twice it when the
    plant applies its commands one sample late; realtime-timing runs are scored apart
    (worst_realtime) and rank only after the lockstep worst."""
    step = resolve("default", scenario="step")
    late = resolve("default", sets=["hydraulic_plant/command_delay=1"], scenario="multisine")
    assert robust_tune.target(step) == 5e-6 and not robust_tune.realtime_timing(step)
    assert robust_tune.target(late) == 2 * 8e-6 and robust_tune.realtime_timing(late)
    delayed = {"delay": {"params": "hydraulic_plant/command_delay", "value": {"fixed": 1}},
               "compensation": {"params": "ppc_controller/delay_compensation", "value": {"fixed": 1}}}
    spec = parse_spec(dict(SPEC, scenarios={"step": {"set": {"scenario": "step"}},
                                            "late_step": {"set": {"scenario": "step"},
                                                          "uncertain": delayed}}))
    (good,) = robust_tune.evaluate([GOOD], spec, "aappc")
    runs = [r for r in spec.runs() if r.controller == "aappc"]
    direct = run_batch([resolve(spec.preset, sets=list(r.sets) + ["ppc_controller/k1=431.0"])
                        for r in runs], spec.duration, spec.steady_window)
    by = {False: [], True: []}
    for r, d in zip(runs, direct):
        if d["status"] == "ok" and d["bound_violations"] == 0:
            by[r.scenario == "late_step"].append(d["metrics"]["max_abs_z1"])
    assert by[False] and by[True] and good["succeeded"] == len(by[False]) + len(by[True])
    assert good["worst"] == max(by[False]) / 5e-6
    assert good["worst_realtime"] == max(by[True]) / 10e-6
    better_late = dict(good, worst_realtime=good["worst_realtime"] / 2)
    worse_lockstep = dict(good, worst=good["worst"] * 1.01, worst_realtime=0.0)
    assert sorted([good, worse_lockstep, better_late], key=robust_tune.rank_key) == [
        better_late, good, worse_lockstep]


def test_the_adopted_result_of_a_record():
    """A record's preset comes from its winner, or from the candidate its adopted_id names."""
    a, b = {"id": 0, "point": {"k1": 1.0}}, {"id": 7, "point": {"k1": 2.0}}
    record = {"winner_result": a, "top": [a, b]}
    assert robust_tune.adopted(record) is a
    assert robust_tune.adopted(dict(record, adopted_id=7)) is b
    with pytest.raises(ValueError, match="adopted_id 3"):
        robust_tune.adopted(dict(record, adopted_id=3))
