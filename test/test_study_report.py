"""axis_offline.study_report: the table, summary, figures, worst cases and page of a study.

Synthetic rows (no simulation) for the runs of a real spec: two controllers (aappc, pid),
two scenarios (step with its own step_height, sine) and two global quantities (load_mass,
flow_gain); every outcome is a function of the run's values (:func:`outcome`), so the
expected numbers are computed here independently (:func:`expected_success`, numpy).
"""
from __future__ import annotations

import json
import math
import shlex
import textwrap

import numpy as np
import pytest

from axis_offline import study_figures as sf
from axis_offline import study_report as sr
from axis_offline.simulate_cli import build_parser
from axis_offline.study_spec import load_spec

pytestmark = pytest.mark.unit

SPEC = """\
name: report
seed: 11
draws: 24
corners: all
nominal: true
controllers:
  aappc: {controller_type: aappc}
  pid: {controller_type: pid}
scenarios:
  step:
    set: {scenario: step}
    uncertain:
      step_height: {params: reference_gen/step.high, value: {uniform: [0.002, 0.02]}}
  sine: {set: {scenario: sine}}
uncertain:
  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {uniform: [0.9, 1.1]}}
figures:
  success_grid: [flow_gain, load_mass]
  bins: 3
"""
BOUND = "prescribed bound violated: |chi_1| = 1.03 >= 1, \"z_1\" = 4e-05 m\n(second line)"
END_STOP = "end-stop: chamber 1 volume 9.8e-08 m^3 at or below minimum_chamber_volume"
COMMAND = "scripts/study.sh --spec studies/report.yaml --out out/report"
SCOPES = ("step", "sine", None)
N_WORST = 10  #: worst cases on the page (aappc's reach its bound faults)


def write_spec(tmp_path, text=SPEC):
    path = tmp_path / "spec.yaml"
    path.write_text(textwrap.dedent(text))
    return load_spec(path)


def outcome(run, worse=False):
    """The metrics of a synthetic run: aappc faults (bound) for a large mass and (non-finite)
    on sine with a small flow gain, breaks its bounds or clamps just below that mass; pid hits
    the end-stop for a flow gain over nominal and faults otherwise on tall steps. ``worse``:
    aappc faults above 26 kg and has 100 times the error."""
    m, g = run.values["load_mass"], run.values["flow_gain"]
    fault = cause = None
    if run.controller == "aappc":
        if m > (26 if worse else 43.5):
            fault, cause = (60.0 - m, "controller_fault"), BOUND
        elif run.scenario == "sine" and g < 0.92:
            fault, cause = (2.0 + g, "controller_fault"), "non-finite z_2 = nan"
        me = 1e-7 * (1 + (m - 24) / 7) * g * (100 if worse else 1)
    else:
        if g > 1.0:
            fault, cause = (3.0 + m / 10, "plant_fault"), END_STOP
        elif run.scenario == "step" and run.values["step_height"] > 0.0185:
            fault, cause = (7.5, "plant_fault"), "watchdog: step too slow"
        me = 3e-7 * (m / 24) / g
    bounds = run.controller == "aappc"
    row = {"run": run.run, "controller": run.controller, "scenario": run.scenario,
           "point": run.point, "kind": run.kind, **run.values,
           "status": "ok" if fault is None else fault[1],
           "fault_time": None if fault is None else fault[0], "fault_cause": cause,
           "M_e": None if fault else me, "mu": None if fault else me / 4,
           "sigma": None if fault else 1e-7, "rms": None if fault else me / 3,
           "max_abs_u": 0.1 * m, "max_abs_chi1": m / 50 if bounds else None,
           "max_abs_chi2": 0.25 if bounds else None, "max_abs_chi3": 0.1 + 0.2 if bounds else None,
           "bounds_held": (not (fault or 42.5 < m <= 43.5)) if bounds else None,
           "bound_violations": 3 if bounds and not fault and 41.5 < m <= 42.5 else 0,
           "samples": 40000 if fault is None else int(1000 * fault[0])}
    return row


def expected_success(run, worse=False):
    """Whether :func:`outcome` succeeds, from the rules directly."""
    m, g = run.values["load_mass"], run.values["flow_gain"]
    if run.controller == "aappc":
        return m <= (26 if worse else 41.5) and not (run.scenario == "sine" and g < 0.92)
    return g <= 1.0 and not (run.scenario == "step" and run.values["step_height"] > 0.0185)


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    return write_spec(tmp_path_factory.mktemp("spec"))


@pytest.fixture(scope="module")
def rows(spec):
    return [outcome(r) for r in spec.runs()]


def in_scope(run, controller, scope):
    return run.controller == controller and (scope is None or run.scenario == scope)


# -- table -----------------------------------------------------------------------------------


def test_table_columns_and_exact_round_trip(tmp_path, spec, rows):
    path = sr.write_table(rows, spec, tmp_path / "runs.csv")
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == ["run", "controller", "scenario", "point", "kind", "load_mass", "flow_gain",
                      "step_height", "status", "fault_time", "fault_cause", "M_e", "mu", "sigma",
                      "rms", "max_abs_u", "max_abs_chi1", "max_abs_chi2", "max_abs_chi3",
                      "bounds_held", "bound_violations", "samples"]
    full = [{name: row.get(name) for name in header} for row in rows]  # sine rows: no step_height
    back = sr.read_table(path, spec)
    assert back == full
    for got, want in zip(back, full):  # the types too (True == 1, 1.0 == 1)
        assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in want.items()}
    sine = next(r for r in back if r["scenario"] == "sine")
    assert sine["step_height"] is None and sine["max_abs_chi3"] in (0.1 + 0.2, None)
    assert all(r["sigma"] == 1e-7 for r in back if r["status"] == "ok")
    assert {r["fault_cause"] for r in back} >= {None, BOUND, END_STOP}
    assert {r["bounds_held"] for r in back} == {None, True, False}


def test_read_table_refuses_a_table_of_another_spec(tmp_path, spec, rows):
    other = write_spec(tmp_path, SPEC.replace(
        "    uncertain:\n      step_height: {params: reference_gen/step.high, value: {uniform: "
        "[0.002, 0.02]}}\n", ""))
    path = sr.write_table(rows[:4], other, tmp_path / "runs.csv")
    with pytest.raises(ValueError, match="are not those of study 'report'"):
        sr.read_table(path, spec)
    path.write_text(path.read_text().replace("aappc,step,0,nominal,30.0", "aappc,step,zero,nominal,30.0"))
    with pytest.raises(ValueError, match=r"row 1, column point: cannot read 'zero'"):
        sr.read_table(path, other)


# -- summary ---------------------------------------------------------------------------------


@pytest.mark.parametrize("cause, kind", [
    (BOUND, "bound violated"), (END_STOP, "end-stop"), ("non-finite z_2 = nan", "non-finite"),
    ("non-finite valve command u=nan", "non-finite"), ("watchdog", "other"), (None, "other")])
def test_fault_kind(cause, kind):
    assert sr.fault_kind(cause) == kind


def test_summary_matches_independent_numbers(spec, rows):
    summary = sr.summarize(rows, spec)
    json.dumps(summary, allow_nan=False)
    assert (summary["runs"], summary["planned_runs"]) == (len(rows), len(spec.runs())) == (124, 124)
    for ctl in spec.controllers:
        for scope in SCOPES:
            s = summary["controllers"][ctl]["all" if scope is None else "scenarios"]
            s = s if scope is None else s[scope]
            runs = [r for r in spec.runs() if in_scope(r, ctl, scope)]
            mine = [outcome(r) for r in runs]
            ok = [m for m in mine if m["status"] == "ok"]
            me = np.array([m["M_e"] for m in ok])
            assert s["runs"] == len(runs)
            assert s["ok_fraction"] == len(ok) / len(runs)
            assert s["success_fraction"] == sum(expected_success(r) for r in runs) / len(runs)
            assert [s["M_e"][k] for k in ("p50", "p90", "p95", "p99")] == \
                pytest.approx(list(np.percentile(me, [50, 90, 95, 99])), rel=1e-12)
            assert s["M_e"]["max"] == me.max()
            assert s["mu_median"] == pytest.approx(float(np.median(me / 4)), rel=1e-12)
            causes = [sr.fault_kind(m["fault_cause"]) for m in mine if m["status"] != "ok"]
            assert s["faults"] == {k: causes.count(k) for k in sr.FAULT_KINDS}
            first = min((m for m in mine if m["status"] != "ok"),
                        key=lambda m: (m["fault_time"], m["run"]))
            assert s["worst"] == {"run": first["run"], "M_e": None, "status": first["status"]}
    aappc = summary["controllers"]["aappc"]["all"]
    assert 0 < aappc["success_fraction"] < aappc["ok_fraction"] < 1  # clamped/broken bounds
    assert aappc["faults"]["bound violated"] > 0 and aappc["faults"]["non-finite"] > 0
    pid = summary["controllers"]["pid"]["scenarios"]["step"]["faults"]
    assert pid["end-stop"] > 0 and pid["other"] > 0


def test_summary_is_json_clean_without_ok_runs(spec, rows):
    broken = [dict(r, status="plant_fault", fault_time=1.0, fault_cause=END_STOP, M_e=None, mu=None)
              if r["controller"] == "pid" else dict(r) for r in rows]
    broken[0]["M_e"] = math.nan  # an ok run with a non-finite M_e
    summary = sr.summarize(broken, spec)
    json.dumps(summary, allow_nan=False)
    pid = summary["controllers"]["pid"]["all"]
    assert pid["ok_fraction"] == 0.0 and pid["mu_median"] is None
    assert set(pid["M_e"].values()) == {None}
    assert summary["controllers"]["aappc"]["scenarios"]["step"]["M_e"]["p50"] is None
    with pytest.raises(ValueError, match="not of study 'report'"):
        sr.summarize([dict(rows[0], controller="aac")], spec)


# -- figures ---------------------------------------------------------------------------------


@pytest.mark.parametrize("controller", ["aappc", "pid"])
@pytest.mark.parametrize("scenario", SCOPES)
def test_success_grid_matches_a_hand_count(spec, rows, controller, scenario):
    x_edges, y_edges, fraction = sf.success_grid(rows, spec, controller, scenario)
    assert np.array_equal(x_edges, np.linspace(0.9, 1.1, 4))
    assert np.array_equal(y_edges, np.linspace(24.0, 45.0, 4))
    good, total = np.zeros((3, 3)), np.zeros((3, 3))
    for run in spec.runs():
        if not in_scope(run, controller, scenario):
            continue
        x, y = run.values["flow_gain"], run.values["load_mass"]
        i = next(k for k in range(3) if x_edges[k] <= x < x_edges[k + 1] or (k == 2 and x == 1.1))
        j = next(k for k in range(3) if y_edges[k] <= y < y_edges[k + 1] or (k == 2 and y == 45))
        total[i, j] += 1
        good[i, j] += expected_success(run)
    assert total.sum() == len([r for r in spec.runs() if in_scope(r, controller, scenario)])
    assert np.array_equal(np.isnan(fraction), total == 0)
    assert np.allclose(fraction[total > 0], (good / np.where(total, total, 1))[total > 0], rtol=0)


def test_success_grid_leaves_cells_without_runs_blank(spec, rows):
    few = [r for r in rows if r["kind"] == "corner"]  # only the corner cells hold runs
    _, _, fraction = sf.success_grid(few, spec, "aappc", "step")
    assert np.isnan(fraction[1, :]).all() and np.isnan(fraction[:, 1]).all()
    assert fraction[0, 0] == 1.0 and fraction[2, 2] == 0.0  # (0.9, 24 kg) and (1.1, 45 kg)


def check_files(paths, names):
    assert [p.name for p in paths] == [f"{n}.{ext}" for n in names for ext in ("png", "svg")]
    for p in paths:
        data = p.read_bytes()
        assert len(data) > 1000
        if p.suffix == ".png":
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert data.lstrip().startswith(b"<?xml") and b"<svg" in data[:2000]


def test_figures_are_written_as_png_and_svg(tmp_path, spec, rows):
    paths = sf.write_figures(rows, spec, tmp_path / "figures")
    check_files(paths, ["success_grid", "me_cdf"])
    svg = (tmp_path / "figures" / "success_grid.svg").read_text()
    assert "Success fraction" not in svg  # the caption is not in the image


def test_without_success_grid_only_the_cdf_is_drawn(tmp_path, rows):
    spec = write_spec(tmp_path, SPEC.split("figures:")[0])
    check_files(sf.write_figures(rows, spec, tmp_path / "figures"), ["me_cdf"])


def test_success_grid_of_a_text_and_a_loguniform_quantity(tmp_path):
    head = SPEC.split("uncertain:\n  load_mass")[0].replace("corners: all", "corners: none")
    spec = write_spec(tmp_path, head + (
        "uncertain:\n"
        "  policy: {params: ppc_controller/bound_policy, value: {choice: [fault, clamp]}}\n"
        "  gain: {params: hydraulic_plant/flow_gain, factor: {loguniform: [0.5, 2.0]}}\n"
        "figures: {success_grid: [policy, gain], bins: 2}\n"))
    rows = []
    for run in spec.runs():  # succeeds with clamp below nominal gain
        ok = run.values["policy"] == "clamp" and run.values["gain"] < 1.0
        rows.append({"run": run.run, "controller": run.controller, "scenario": run.scenario,
                     **run.values, "status": "ok", "bounds_held": ok, "M_e": 1e-6 * run.values["gain"]})
    x_edges, y_edges, fraction = sf.success_grid(rows, spec, "aappc")
    assert list(x_edges) == [-0.5, 0.5, 1.5]  # fault, clamp
    assert np.allclose(y_edges, [0.5, 1.0, 2.0], rtol=1e-15)
    mine = [r for r in rows if r["controller"] == "aappc"]
    for i, policy in enumerate(("fault", "clamp")):
        for j, (lo, hi) in enumerate(((0.5, y_edges[1]), (y_edges[1], 2.0))):
            cell = [r for r in mine if r["policy"] == policy and lo <= r["gain"] < hi]
            want = sum(r["bounds_held"] for r in cell) / len(cell) if cell else math.nan
            assert fraction[i, j] == pytest.approx(want, nan_ok=True)
    assert fraction[1, 0] == 1.0 and fraction[0, 0] == 0.0
    check_files(sf.write_figures(rows, spec, tmp_path / "figures"), ["success_grid", "me_cdf"])


# -- worst cases -----------------------------------------------------------------------------


def test_worst_cases_order_and_commands(spec, rows):
    worst = sr.worst_cases(rows, spec, n=6)
    runs = spec.runs()
    for ctl in spec.controllers:
        mine = [r for r in rows if r["controller"] == ctl]
        faults = sorted((r for r in mine if r["status"] != "ok"),
                        key=lambda r: (r["fault_time"], r["run"]))
        ok = sorted((r for r in mine if r["status"] == "ok"), key=lambda r: (-r["M_e"], r["run"]))
        got = [w for w in worst if w["controller"] == ctl]
        assert [w["run"] for w in got] == [r["run"] for r in (faults + ok)[:6]]
        assert [w["rank"] for w in got] == list(range(1, 7))
        for w in got:
            run = runs[w["run"]]
            assert (w["scenario"], w["point"], w["kind"], w["values"]) == \
                (run.scenario, run.point, run.kind, run.values)
            words = shlex.split(w["command"])
            assert words[0] == "scripts/simulate.sh"
            args = build_parser().parse_args(words[1:])
            assert args.sets == list(run.sets) and args.out == f"runs/{run.run}"
            assert (args.preset, args.duration) == (spec.preset, spec.duration)
    many = sr.worst_cases(rows, spec, n=1000)
    assert len(many) == len(rows) and sr.worst_cases(rows, spec, n=0) == []
    with pytest.raises(ValueError, match="not a run of study 'report'"):
        sr.worst_cases([dict(rows[0], run=1)], spec)  # run 1 is pid's


# -- markdown --------------------------------------------------------------------------------


def page(tmp_path, spec, rows, draw=True):
    summary = sr.summarize(rows, spec)
    files = sf.write_figures(rows, spec, tmp_path / "figures") if draw else []
    text = sr.markdown(spec, summary, sr.worst_cases(rows, spec, n=N_WORST),
                       [f.relative_to(tmp_path) for f in files], COMMAND)
    return text, summary


def comparison(text):
    return text.split("## Where AAPPC is better and where it is not", 1)[1]


def test_markdown_holds_command_numbers_figures_and_worst_cases(tmp_path, spec, rows):
    text, summary = page(tmp_path, spec, rows)
    assert text.startswith("# Robustness study `report`")
    assert f"```sh\n{COMMAND}\n```" in text
    assert "Runs: 124 of 124 planned" in text
    for quantity, unit in (("load_mass", "kg"), ("flow_gain", "x nominal"), ("step_height", "m")):
        assert f"| `{quantity}` |" in text and f"| {unit} |" in text
    for ctl in spec.controllers:
        for scope in SCOPES:
            runs = [r for r in spec.runs() if in_scope(r, ctl, scope)]
            ok = [outcome(r) for r in runs if outcome(r)["status"] == "ok"]
            me = np.array([m["M_e"] for m in ok])
            success = sum(expected_success(r) for r in runs) / len(runs)
            line = (f"| {ctl} | {len(runs)} | {100 * len(ok) / len(runs):.1f} % | "
                    f"{100 * success:.1f} % | {1e6 * np.percentile(me, 50):.4g} | "
                    f"{1e6 * np.percentile(me, 95):.4g} | {1e6 * me.max():.4g} |")
            assert line in text
    for name in ("success_grid", "me_cdf"):
        assert f"![{name}](figures/{name}.png)" in text and f"[SVG](figures/{name}.svg)" in text
    assert str(tmp_path) not in text
    for w in sr.worst_cases(rows, spec, n=N_WORST):
        assert w["command"] in text
    assert "prescribed bound violated: \\|chi_1\\| = 1.03" in text  # a pipe kept out of the table
    assert "µm" in text and " um" not in text


def test_comparison_sentence_follows_the_numbers(tmp_path, spec, rows):
    text, summary = page(tmp_path, spec, rows, draw=False)
    a = summary["controllers"]["aappc"]["scenarios"]["step"]
    b = summary["controllers"]["pid"]["scenarios"]["step"]
    assert a["success_fraction"] > b["success_fraction"] and a["M_e"]["p95"] < b["M_e"]["p95"]
    assert a["runs"] == b["runs"] == 33
    sentence = (f"In scenario step, aappc succeeds more often than pid "
                f"({100 * a['success_fraction']:.1f} % vs {100 * b['success_fraction']:.1f} % of "
                f"{a['runs']} runs each) and its M_e p95 over the ok runs is smaller "
                f"than pid's ({1e6 * a['M_e']['p95']:.4g} µm vs {1e6 * b['M_e']['p95']:.4g} µm), "
                f"so aappc is better here.")
    assert sentence in comparison(text)
    assert len([ln for ln in comparison(text).splitlines() if ln.startswith("- ")]) == 3

    worse = [outcome(r, worse=True) for r in spec.runs()]
    text, summary = page(tmp_path, spec, worse, draw=False)
    lines = [ln for ln in comparison(text).splitlines() if ln.startswith("- ")]
    assert len(lines) == 3
    for ln in lines:
        assert "aappc succeeds less often than pid" in ln and "is larger than pid's" in ln
        assert ln.endswith("so aappc is worse here.")
    a = summary["controllers"]["aappc"]["all"]
    assert f"{100 * a['success_fraction']:.1f} % vs" in lines[-1]


def test_comparison_skips_a_missing_controller(tmp_path, rows):
    spec = write_spec(tmp_path, SPEC.replace("aappc: {controller_type: aappc}",
                                             "aac: {controller_type: aac}"))
    mine = [dict(r, controller="aac") if r["controller"] == "aappc" else r for r in rows]
    text = sr.markdown(spec, sr.summarize(mine, spec), [], [], COMMAND)
    assert "No aappc controller in this study: nothing to compare." in comparison(text)
    only_step = [r for r in rows if r["scenario"] == "step" or r["controller"] == "pid"]
    text = sr.markdown(write_spec(tmp_path), sr.summarize(only_step, write_spec(tmp_path)), [], [],
                       COMMAND)
    scopes = [ln.split(",")[0] for ln in comparison(text).splitlines() if ln.startswith("- ")]
    assert scopes == ["- In scenario step", "- In all scenarios"]  # no aappc run on sine
