"""The presets: one declaration, generated files in sync, printed values unchanged, tuned values traced."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import NODE_GROUPS, load_params_file, resolve
from ppc_controller.parameters import CONTROLLER_CORE, DEFAULT_TUNED

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent

#: Section 4 of the paper, typed in again here (not read from the declarations).
PRINTED = {
    "k1": 500.0, "k2": 300.0, "k3": 200.0, "filter_gain_1": 2000.0, "filter_gain_2": 2000.0,
    "filter_robust_gain_1": 1e-4, "filter_robust_gain_2": 1e-4, "adaptation_leakage": 1e-7,
    "adaptation_rate_1": 4e7, "adaptation_rate_2": 2e4, "adaptation_rate_3": 7e5, "adaptation_rate_4": 70.0,
    "adaptation_rate_5": 5e-10, "adaptation_rate_6": 1e6, "control_weight_1": 2.0, "control_weight_2": 2.0,
    "control_weight_3": 2.0, "phi1_initial": 1e-4, "phi1_final": 5e-5, "phi2_initial": 0.4, "phi2_final": 0.2,
    "phi3_initial": 150.0, "phi3_final": 50.0, "ppf_decay_rate": 1.5, "h_numerator": 1.0, "h_offset": 500.0,
    "theta_hat_initial_1": 2000.0, "theta_hat_initial_2": 1.0, "theta_hat_initial_3": 1.0,
    "theta_hat_initial_4": 0.0, "theta_hat_initial_5": 1e-13, "theta_hat_initial_6": 0.0,
    "load_mass": 30.0, "supply_pressure": 10e6, "return_pressure": 0.1e6, "piston_area": 904.778e-6,
    "chamber1_volume": 3.98e-5, "chamber2_volume": 3.98e-5, "bulk_modulus": 700e6, "flow_gain": 7.937e-8,
    "sample_time": 5e-4, "gain_scaling": "chi",
}
PRINTED_PLANT = {"viscous_friction.offset": 4000.0, "viscous_friction.amplitude": 20.0,
                 "coulomb_friction.offset": 100.0, "coulomb_friction.amplitude": 5.0,
                 "stribeck_friction.offset": 100.0, "stribeck_friction.amplitude": 2.0,
                 "internal_leakage.offset": 7e-12, "internal_leakage.amplitude": 1e-13,
                 "load_force.offset": 300.0, "load_force.amplitude": 10.0,
                 "flow_disturbance_1.amplitude": -1e-7, "flow_disturbance_2.amplitude": 1e-7}


def test_paper_preset_holds_the_printed_values():
    paper = resolve("paper")
    for name, value in PRINTED.items():
        assert paper.controller[name] == value, name
    for name, value in PRINTED_PLANT.items():
        assert paper.plant[name] == value, name


def test_default_preset_is_the_tuning_result():
    """The adopted robust search's candidate (docs/records/tuning/adopted.json), and for the
    values it did not search the paper-case tuning's (docs/records/tuning/paper_cases.json)."""
    from axis_offline.robust_tune import adopted
    record = json.loads((ROOT / "docs" / "records" / "tuning" / "adopted.json").read_text())
    robust = adopted(record)["point"]
    first = json.loads((ROOT / "docs" / "records" / "tuning" / "paper_cases.json").read_text())["winner"]
    default = resolve("default").controller
    assert set(robust) <= set(DEFAULT_TUNED)
    for name, value in {**first, **robust}.items():
        assert default[name] == pytest.approx(value, rel=1e-12), name
        assert DEFAULT_TUNED[name] == pytest.approx(value, rel=1e-12), name
    # the search's spec ran AAPPC with controller overrides (the command filters' stepping):
    # those the search did not set are the default's too
    from axis_offline.study_spec import load_spec
    label = load_spec(ROOT / record["spec"]).controllers[record["controller"]]
    assert label.controller_type == "aappc"
    fixed = {name: value for name, value in label.set if name not in robust}
    for name, value in fixed.items():
        assert default[name] == value, name


def test_pid_preset_is_its_tuning_result():
    """The PID's tuned values (no printed PID: the paper preset is the same)."""
    from ppc_controller.pid import PID_PARAMS, PID_TUNED

    tuning = json.loads((ROOT / "docs" / "records" / "tuning" / "pid.json").read_text())
    assert tuning["controller"] == "pid"
    default, paper = resolve("default").controller, resolve("paper").controller
    for name, value in tuning["winner"].items():
        assert PID_TUNED[name] == pytest.approx(value, rel=1e-12), name
        assert default[name] == paper[name] == pytest.approx(value, rel=1e-12), name
    for spec in PID_PARAMS.specs:
        assert spec.value_for("paper") == spec.default and not spec.gap, spec.name


@pytest.mark.graph
def test_generated_files_are_in_sync_with_the_declarations():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "dev" / "gen_config.py"), "--check"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_config_files_load_to_the_preset(preset):
    from_file = resolve("default", ROOT / "config" / f"{preset}.yaml")
    assert from_file == resolve(preset)
    sections = load_params_file(ROOT / "config" / f"{preset}.yaml")
    assert set(sections) == set(NODE_GROUPS)
    for node, group in NODE_GROUPS.items():
        assert set(sections[node]) == set(group.names())


def test_every_declaration_has_a_description_and_unit_or_choices():
    for group in NODE_GROUPS.values():
        for spec in group.specs:
            assert spec.description
            if spec.type_name in ("double", "integer"):
                assert spec.unit, spec.name
            if spec.type_name == "string" and spec.name not in ("wait_for_subscriber",):  # a node name
                assert spec.choices or spec.pattern, spec.name


def test_departures_from_the_paper_are_explained():
    for spec in CONTROLLER_CORE.specs:
        if spec.name in PRINTED and spec.default != PRINTED[spec.name]:
            assert spec.name in DEFAULT_TUNED or spec.note, spec.name


def test_resolve_validates_each_value_once_and_the_rules_on_the_final_set():
    """resolve() takes each preset's values validated once (ParamGroup.valid_preset) and
    checks the rules on the set after every --set: the result equals a full validate() of
    the same values, a rule broken only on the way is no error, one broken at the end is."""
    sets = ["ppc_controller/phi1_initial=0.0003", "ppc_controller/phi1_final=0.0001",
            "hydraulic_plant/load_mass=40", "reference_gen/scenario=sine"]
    config = resolve("default", sets=sets)
    for node, values in config.items():
        assert values == NODE_GROUPS[node].validate(dict(values)), node
    assert config.controller["phi1_initial"] == 0.0003
    assert config.controller["phi1_final"] == 0.0001
    with pytest.raises(ParamError, match="phi1_final"):
        resolve("default", sets=["ppc_controller/phi1_final=0.002"])
    with pytest.raises(ParamError, match="load_mass"):
        resolve("default", sets=["hydraulic_plant/load_mass=-1"])
    group = NODE_GROUPS["hydraulic_plant"]
    first = group.valid_preset("default")
    first["load_mass"] = -1.0  # a copy: the next run's preset is untouched
    assert group.valid_preset("default")["load_mass"] == group.preset("default")["load_mass"]
