"""axis_offline.study_spec: a robustness-study YAML spec -> the list of runs (no simulation)."""
from __future__ import annotations

import itertools
import os
import pickle
import shlex
import textwrap

import pytest
import yaml

from axis_common.paramspec import ParamError
from axis_runtime import config
from axis_offline.simulate_cli import build_parser
from axis_offline.study_spec import (MAX_SPEC_FILE, load_spec, parse_spec, quantity_columns,
                                   simulate_command)

pytestmark = pytest.mark.unit

#: the example of docs/OFFLINE.md, "The study spec" (the brief), with the load_force quantity the figure
#: names (the brief's example lists load_force in figures.success_grid but defines no such
#: quantity; see test_brief_example_without_load_force_is_refused)
EXAMPLE = """\
name: envelope
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261215
draws: 100
corners: 32
nominal: true
controllers:
  aappc: {controller_type: aappc}
  aac:   {controller_type: aac, set: {k1: 500}}
scenarios:
  step:
    set: {scenario: step}
    uncertain:
      step_height: {params: reference_gen/step.high, value: {uniform: [0.002, 0.02]}}
  sine: {set: {scenario: sine}}
uncertain:
  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}
  load_force: {params: hydraulic_plant/load_force.offset, value: {uniform: [0, 600]}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {uniform: [0.9, 1.1]}}
  viscous_friction:
    params: [hydraulic_plant/viscous_friction.offset, hydraulic_plant/viscous_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
figures:
  success_grid: [load_force, load_mass]
  bins: 6
"""


def write(tmp_path, text, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def small(extra="", draws=3, corners="none", nominal="true", seed=7, uncertain=None):
    """A small spec text: two controllers, one step scenario, the given quantities."""
    uncertain = uncertain or "  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}\n"
    return (f"name: small\nseed: {seed}\ndraws: {draws}\ncorners: {corners}\nnominal: {nominal}\n"
            "controllers:\n  aappc: {controller_type: aappc}\n  pid: {controller_type: pid}\n"
            "scenarios:\n  step: {set: {scenario: step}}\n"
            f"uncertain:\n{uncertain}{extra}")


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    return load_spec(write(tmp_path_factory.mktemp("spec"), EXAMPLE))


# -- parsing and the shape of the runs -------------------------------------------------------


def test_example_parses(example):
    assert (example.name, example.preset, example.duration, example.steady_window) == \
        ("envelope", "default", 40.0, 10.0)
    assert (example.seed, example.draws, example.corners, example.nominal) == (20261215, 100, 32, True)
    assert list(example.controllers) == ["aappc", "aac"]
    assert example.controllers["aac"].set == (("k1", 500.0),)
    assert list(example.scenarios) == ["step", "sine"]
    assert list(example.uncertain) == ["load_mass", "load_force", "flow_gain", "viscous_friction"]
    assert example.figures.success_grid == ("load_force", "load_mass") and example.figures.bins == 6
    runs = example.runs()
    # step: 5 ranged quantities -> 32 vertices; sine: 4 -> all 16 (N is capped at 2^n)
    assert len(runs) == 2 * ((1 + 32 + 100) + (1 + 16 + 100))
    assert [r.run for r in runs] == list(range(len(runs)))


def test_brief_example_without_load_force_is_refused(tmp_path):
    text = EXAMPLE.replace("  load_force: {params: hydraulic_plant/load_force.offset, "
                           "value: {uniform: [0, 600]}}\n", "")
    with pytest.raises(ParamError, match=r"figures.success_grid: 'load_force' is not a quantity label"):
        load_spec(write(tmp_path, text))


def test_order_is_scenario_point_controller_and_controllers_share_points(example):
    runs = example.runs()
    keys = [(list(example.scenarios).index(r.scenario), r.point,
             list(example.controllers).index(r.controller)) for r in runs]
    assert keys == sorted(keys)
    by_point = {}
    for r in runs:
        by_point.setdefault((r.scenario, r.point), []).append(r)
    for group in by_point.values():
        assert [r.controller for r in group] == ["aappc", "aac"]
        assert group[0].values == group[1].values and group[0].kind == group[1].kind
        assert group[0].sets[-5:] == group[1].sets[-5:]  # the quantities' overrides
    step = [r for r in runs if r.scenario == "step" and r.controller == "aappc"]
    assert [r.kind for r in step] == ["nominal"] + ["corner"] * 32 + ["draw"] * 100
    assert [r.point for r in step] == list(range(133))


def test_runs_are_deterministic_for_the_seed_and_differ_for_another(tmp_path, example):
    again = load_spec(write(tmp_path, EXAMPLE))
    assert [(r.values, r.sets) for r in again.runs()] == [(r.values, r.sets) for r in example.runs()]
    other = load_spec(write(tmp_path, EXAMPLE.replace("seed: 20261215", "seed: 1"), "other.yaml"))
    draws = lambda s: [r.values for r in s.runs() if r.kind == "draw"]  # noqa: E731
    assert draws(other) != draws(example)
    assert all(a != b for a, b in zip(draws(other), draws(example)))


def test_draws_stay_in_their_support_and_global_draws_match_across_scenarios(example):
    draws = [r for r in example.runs() if r.kind == "draw" and r.controller == "aappc"]
    for r in draws:
        assert 24 <= r.values["load_mass"] <= 45 and 0.9 <= r.values["flow_gain"] <= 1.1
    step = [r.values["load_mass"] for r in draws if r.scenario == "step"]
    sine = [r.values["load_mass"] for r in draws if r.scenario == "sine"]
    assert step == sine and len(set(step)) == 100


def test_sets_are_scenario_then_controller_then_quantities(example):
    run = next(r for r in example.runs() if r.controller == "aac" and r.kind == "draw"
               and r.scenario == "step")
    assert run.sets[:3] == ("reference_gen/scenario=step", "ppc_controller/controller_type=aac",
                            "ppc_controller/k1=500.0")
    targets = [s.split("=")[0] for s in run.sets[3:]]
    assert targets == ["hydraulic_plant/load_mass", "hydraulic_plant/load_force.offset",
                       "hydraulic_plant/flow_gain", "hydraulic_plant/viscous_friction.offset",
                       "hydraulic_plant/viscous_friction.amplitude", "reference_gen/step.high"]
    assert config.parse_set(run.sets[3])[2] == run.values["load_mass"]  # exact round trip


def test_nominal_point_is_the_preset(example):
    run = example.runs()[0]
    assert run.kind == "nominal"
    preset = config.resolve("default")
    assert run.values == {"load_mass": preset.plant["load_mass"],
                          "load_force": preset.plant["load_force.offset"], "flow_gain": 1.0,
                          "viscous_friction": 1.0, "step_height": preset.reference["step.high"]}
    assert run.config("default").plant == preset.plant


def test_values_reach_the_run_configuration(example):
    for run in example.runs()[::37]:
        cfg = run.config(example.preset)
        assert cfg.plant["load_mass"] == run.values["load_mass"]
        assert cfg.plant["load_force.offset"] == run.values["load_force"]
        assert cfg.controller["controller_type"] == example.controllers[run.controller].controller_type
        assert cfg.reference["scenario"] == run.scenario
        if run.scenario == "step":
            assert cfg.reference["step.high"] == run.values["step_height"]


def test_factor_quantities_multiply_the_nominal(example):
    preset = config.resolve("default")
    for run in example.runs()[1::29]:
        cfg = run.config("default")
        assert cfg.plant["flow_gain"] == run.values["flow_gain"] * preset.plant["flow_gain"]
        for name in ("viscous_friction.offset", "viscous_friction.amplitude"):
            assert cfg.plant[name] == run.values["viscous_friction"] * preset.plant[name]


def test_factor_uses_the_nominal_of_the_spec_preset(tmp_path):
    text = small(uncertain="  k2: {params: ppc_controller/k2, factor: {normal: [1.0, 0.05]}}\n")
    spec = load_spec(write(tmp_path, "preset: paper\n" + text))
    paper = config.resolve("paper").controller["k2"]
    assert paper != config.resolve("default").controller["k2"]
    for run in spec.runs():
        assert run.config("paper").controller["k2"] == run.values["k2"] * paper
        assert 0.7 <= run.values["k2"] <= 1.3


def test_corners_all_are_the_range_vertices(tmp_path):
    uncertain = ("  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}\n"
                 "  flow_gain: {params: hydraulic_plant/flow_gain, factor: {loguniform: [0.5, 2.0]}}\n"
                 "  coulomb: {params: hydraulic_plant/coulomb_friction.offset, value: {normal: [100, 5]}}\n"
                 "  mode: {params: reference_gen/step.period, value: {choice: [6.0, 8.0]}}\n")
    spec = load_spec(write(tmp_path, small(uncertain=uncertain, corners="all", draws=2)))
    corners = [r for r in spec.runs() if r.kind == "corner" and r.controller == "aappc"]
    assert sorted((r.values["load_mass"], r.values["flow_gain"]) for r in corners) == \
        sorted(itertools.product((24.0, 45.0), (0.5, 2.0)))
    for r in corners:  # the others at their nominal
        assert (r.values["coulomb"], r.values["mode"]) == (100.0, 8.0)


def test_corners_n_are_distinct_vertices(tmp_path):
    uncertain = "".join(f"  q{i}: {{params: hydraulic_plant/{p}, factor: {{uniform: [0.5, 2.0]}}}}\n"
                        for i, p in enumerate(["load_mass", "flow_gain", "bulk_modulus",
                                               "coulomb_friction.offset", "stribeck_friction.offset"]))
    spec = load_spec(write(tmp_path, small(uncertain=uncertain, corners=10, draws=1)))
    corners = [tuple(r.values.values()) for r in spec.runs() if r.kind == "corner" and r.controller == "pid"]
    assert len(corners) == len(set(corners)) == 10
    assert all(set(c) <= {0.5, 2.0} for c in corners)
    again = load_spec(write(tmp_path, small(uncertain=uncertain, corners=10, draws=1), "b.yaml"))
    assert [r.values for r in again.runs()] == [r.values for r in spec.runs()]


def test_grid_is_crossed_with_the_draws(tmp_path):
    uncertain = ("  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}\n"
                 "  period: {params: reference_gen/step.period, value: {grid: [4.0, 8.0, 12.0]}}\n"
                 "  substeps: {params: hydraulic_plant/integrator_substeps, value: {grid: [1, 2]}}\n"
                 "  ramp: {params: reference_gen/step.ramp_time, value: {fixed: 0.5}}\n")
    spec = load_spec(write(tmp_path, small(uncertain=uncertain, draws=4, nominal="false")))
    runs = [r for r in spec.runs() if r.controller == "aappc"]
    assert len(spec.runs()) == 2 * 3 * 2 * 4 and all(r.kind == "draw" for r in runs)
    cells = {}
    for r in runs:
        cells.setdefault((r.values["period"], r.values["substeps"]), []).append(r.values["load_mass"])
        assert r.values["ramp"] == 0.5 and r.config().reference["step.ramp_time"] == 0.5
    assert sorted(cells) == sorted(itertools.product((4.0, 8.0, 12.0), (1, 2)))
    assert all(len(v) == 4 and v == cells[4.0, 1] for v in cells.values())  # the same draws
    assert runs[0].config().plant["integrator_substeps"] == runs[0].values["substeps"]


def test_quantity_columns_are_global_then_scenario_labels(example):
    assert quantity_columns(example) == ("load_mass", "load_force", "flow_gain",
                                         "viscous_friction", "step_height")


def test_simulate_command_parses_back_to_the_same_sets(example):
    for run in example.runs()[::41]:
        line = simulate_command(run, example)
        words = shlex.split(line)
        assert words[0] == "scripts/simulate.sh"
        args = build_parser().parse_args(words[1:])
        assert args.sets == list(run.sets)
        assert (args.preset, args.duration, args.out) == ("default", 40.0, f"runs/{run.run}")
        cfg = config.resolve(args.preset, args.params, args.sets, args.scenario, args.controller)
        assert cfg == run.config("default")


def test_string_and_bool_values_round_trip(tmp_path):
    uncertain = ("  policy: {params: ppc_controller/bound_policy, value: {choice: [fault, clamp]}}\n"
                 "  clock: {params: hydraulic_plant/publish_clock, value: {grid: [true, false]}}\n")
    spec = load_spec(write(tmp_path, small(uncertain=uncertain, draws=6)))
    for run in spec.runs():
        cfg = run.config()
        if run.kind == "draw":
            assert cfg.controller["bound_policy"] == run.values["policy"]
            assert cfg.plant["publish_clock"] is run.values["clock"]


# -- bad input: one ParamError line naming the problem and the key ---------------------------

LOAD_MASS = "  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}\n"
CONTROL = "{controller_type: pid}"
STEP = "{set: {scenario: step}}"
THIRTEEN = ["load_mass", "flow_gain", "bulk_modulus", "piston_area", "supply_pressure",
            "chamber1_volume", "chamber2_volume", "friction_shape_c1", "friction_shape_c2",
            "friction_shape_c3", "viscous_friction.offset", "coulomb_friction.offset",
            "stribeck_friction.offset"]


def one(param, dist, extra="", **kwargs):
    """``small`` with the one quantity ``m``: ``{params: PARAM, DIST}``."""
    return small(uncertain=f"  m: {{params: {param}, {dist}{extra}}}\n", **kwargs)


BAD = {
    "unknown top key": (small("colour: red\n"), ["colour", "unknown key", "allowed: name"]),
    "unknown controller key": (small().replace(CONTROL, "{controller_type: pid, gain: 2}"),
                               ["controllers.pid.gain", "unknown key 'gain'", "controller_type, set"]),
    "unknown scenario key": (small().replace(STEP, "{set: {scenario: step}, ref: 1}"),
                             ["scenarios.step.ref", "allowed: set, uncertain"]),
    "unknown quantity key": (one("hydraulic_plant/load_mass", "value: {fixed: 30}", ", unit: kg"),
                             ["uncertain.m.unit", "allowed: params, value, factor"]),
    "unknown figure key": (small("figures: {bins: 4, title: x}\n"),
                           ["figures.title", "success_grid, bins"]),
    "unknown node": (one("plant/load_mass", "value: {fixed: 30}"),
                     ["uncertain.m.params", "unknown node 'plant'", "hydraulic_plant"]),
    "unknown parameter": (one("hydraulic_plant/load_mas", "value: {fixed: 30}"),
                          ["unknown parameter 'load_mas'", "did you mean load_mass"]),
    "unknown set parameter": (small().replace(STEP, "{set: {scenery: step}}"),
                              ["scenarios.step.set.scenery", "unknown parameter 'scenery'"]),
    "bare name": (one("load_mass", "value: {fixed: 30}"), ["expected NODE/NAME"]),
    "zero draws": (small(draws=0), ["draws", "integer >= 1", "got 0"]),
    "negative draws": (small(draws=-5), ["draws", "got -5"]),
    "unknown distribution": (one("hydraulic_plant/load_mass", "value: {gauss: [30, 1]}"),
                             ["uncertain.m.value", "unknown distribution 'gauss'",
                              "uniform, loguniform"]),
    "lo >= hi": (one("hydraulic_plant/load_mass", "value: {uniform: [45, 24]}"),
                 ["uncertain.m.value.uniform", "lo < hi"]),
    "loguniform lo": (one("hydraulic_plant/flow_gain", "factor: {loguniform: [0, 2]}"),
                      ["loguniform needs lo > 0"]),
    "support outside": (one("hydraulic_plant/load_mass", "value: {uniform: [-1, 45]}"),
                        ["uncertain.m.value", "uniform [-1.0, 45.0]",
                         "range of hydraulic_plant/load_mass", "out of range"]),
    "factor support outside": (one("hydraulic_plant/flow_gain", "factor: {uniform: [0.5, 2.0e7]}"),
                               ["uncertain.m.factor", "times the nominal 7.937e-08", "flow_gain",
                                "must be <= 1.0"]),
    "normal 6 sd": (one("hydraulic_plant/load_mass", "value: {normal: [30, 6]}"),
                    ["normal mean +- 6 sd = [-6.0, 66.0]", "load_mass", "out of range"]),
    "choice outside": (one("reference_gen/scenario", "value: {choice: [step, ramp]}").replace(STEP, "{}"),
                       ["uncertain.m.value", "must be one of"]),
    "continuous on integer": (one("hydraulic_plant/integrator_substeps", "value: {uniform: [1, 4]}"),
                              ["uniform needs a double parameter", "integer"]),
    "value and factor": (one("hydraulic_plant/load_mass", "value: {fixed: 3}", ", factor: {fixed: 1}"),
                         ["exactly one of 'value'"]),
    "figure not a label": (small("figures: {success_grid: [load_mass, mass]}\n"),
                           ["figures.success_grid", "'mass' is not a quantity label"]),
    "figure one label": (small("figures: {success_grid: [load_mass]}\n"),
                         ["two different quantity labels"]),
    "controller_type": (small().replace(CONTROL, "{controller_type: lqr}"),
                        ["controllers.pid.controller_type", "unknown controller_type 'lqr'",
                         "aappc, aac, pid"]),
    "controller set out of range": (small().replace(CONTROL, "{controller_type: pid, set: {k1: -3}}"),
                                    ["controllers.pid.set.k1", "out of range"]),
    "global and scenario": (small().replace(STEP, "{uncertain: {" + LOAD_MASS.strip() + "}}"),
                            ["scenarios.step.uncertain.load_mass",
                             "listed both in uncertain and in scenarios.step"]),
    "parameter twice": (small(uncertain=LOAD_MASS + "  m2: {params: hydraulic_plant/load_mass, "
                              "factor: {fixed: 1}}\n"),
                        ["uncertain.m2.params", "hydraulic_plant/load_mass is set by both "
                         "quantity 'load_mass' and quantity 'm2'"]),
    "set and quantity": (one("reference_gen/scenario", "value: {choice: [step, sine]}"),
                         ["reference_gen/scenario is set by both scenarios.step.set and quantity 'm'"]),
    "reserved label": (small(uncertain="  kind: {params: hydraulic_plant/load_mass, value: {fixed: 30}}\n"),
                       ["uncertain.kind", "reserved"]),
    "bad label": (small().replace("  pid:", "  'p i d':"), ["controllers.p i d", "label"]),
    "no scenario": (small().replace(f"  step: {STEP}\n", ""), ["scenarios", "at least one"]),
    "missing name": (small().replace("name: small\n", ""), ["missing key 'name'"]),
    "corners too many": (small(corners="all", uncertain="".join(
        f"  q{i}: {{params: hydraulic_plant/{p}, factor: {{uniform: [0.9, 1.1]}}}}\n"
        for i, p in enumerate(THIRTEEN))), ["corners", "2^13 vertices > 4096"]),
    "corners zero": (small(corners=0), ["corners", "none, all or an integer"]),
    "steady window": (small("steady_window: 50\n"), ["steady_window", "<= duration = 40.0"]),
    "duration": (small("duration: -1\n"), ["duration", "must be > 0 s"]),
    "preset": (small("preset: tuned\n"), ["preset", "unknown preset 'tuned'"]),
    "duplicate key": (small("draws: 5\n"), ["line 13", "duplicate key 'draws'"]),
    "malformed": (small() + "figures: [bins: 3\n", ["malformed YAML at line", "spec.yaml"]),
    "cross-parameter rule": (one("reference_gen/step.ramp_time", "value: {grid: [1.0, 5.0]}", draws=1),
                             ["run 4 (scenario 'step', controller 'aappc', draw point 2: m=5.0)",
                              "'step.ramp_time' = 5.0 s must be at most half of 'step.period'"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_param_error_naming_the_problem(tmp_path, case):
    text, expected = BAD[case]
    path = write(tmp_path, text)
    with pytest.raises(ParamError) as info:
        load_spec(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path) + ":"), message
    for part in expected:
        assert part in message, (part, message)


def test_malformed_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "name: x\nseed: 1\ncontrollers: {a: [\n  b\nscenarios: {}\n")
    with pytest.raises(ParamError, match=r"spec.yaml: malformed YAML at line 5"):
        load_spec(path)


def test_not_a_regular_file_or_too_big(tmp_path):
    with pytest.raises(ParamError, match="not a regular file \\(a directory\\)"):
        load_spec(tmp_path)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ParamError, match="not a regular file \\(a FIFO or device\\)"):
        load_spec(fifo)
    big = write(tmp_path, small() + "#" * MAX_SPEC_FILE + "\n", "big.yaml")
    with pytest.raises(ParamError, match="over the limit of 1048576 bytes"):
        load_spec(big)
    with pytest.raises(ParamError, match="does not exist"):
        load_spec(tmp_path / "absent.yaml")


def test_parse_spec_takes_a_mapping_and_names_its_origin():
    data = yaml.safe_load(small())
    assert len(parse_spec(data).runs()) == 2 * (1 + 3)
    data["draws"] = 0
    with pytest.raises(ParamError, match=r"^<spec>: draws: expected an integer >= 1, got 0$"):
        parse_spec(data)
    with pytest.raises(ParamError, match=r"^mine: top level: expected a mapping"):
        parse_spec([1, 2], origin="mine")


def test_yaml_exponents_without_a_dot_are_numbers(tmp_path):
    """YAML 1.1 reads 1e-12 as text; the spec takes it as the number, as --set does."""
    uncertain = ("  leakage: {params: hydraulic_plant/internal_leakage.offset, "
                 "value: {loguniform: [1e-12, 1e-11]}}\n")
    spec = load_spec(write(tmp_path, small(uncertain=uncertain, draws=5)))
    for run in spec.runs():
        assert run.config().plant["internal_leakage.offset"] == run.values["leakage"]
        if run.kind == "draw":
            assert 1e-12 <= run.values["leakage"] <= 1e-11


def test_spec_is_frozen_pickles_and_runs_are_a_fresh_list(example):
    with pytest.raises(AttributeError):
        example.draws = 3
    with pytest.raises(TypeError, match="read-only"):
        example.controllers["lqr"] = example.controllers["aac"]
    first = example.runs()
    first.clear()
    assert len(example.runs()) == 500
    copy = pickle.loads(pickle.dumps(example))  # a spec handed to a worker process
    assert copy == example and copy.runs() == example.runs()
