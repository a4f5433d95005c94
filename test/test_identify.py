"""Identification: the grey-box fit and what it reads and writes (scripts/identify.sh fit).

* the fit's model (:mod:`axis_offline.identify_model`, its own RK4) against the plant's kernel:
  a recording of the plant with constant coefficients and no noise gives the coefficients back
  to 1e-6 and a held-out fit of 100 %;
* a closed-loop recording with the sensors of a real axis (1 um encoder, 20 kPa pressure
  noise, the controller on an estimated velocity) and the paper's time-varying load, friction
  and flows, of an axis that is not Table 1: mass, bulk modulus, flow gain within the goal;
* a recording that cannot determine a coefficient names it and writes nothing; bad data
  (missing columns, NaN, gaps, mixed sample times, too short, no excitation) one line each;
* the written plant.yaml is a parameter file the tools load, holding the estimates.
"""
from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from axis_runtime.config import resolve
from axis_offline.identify_cli import main
from axis_offline.identify_data import DataError, check_signals, load_signals
from axis_offline.identify_fit import Signals, fit, fit_percent
from axis_offline.simulation import simulate
from hydraulic_plant import sensors

pytestmark = pytest.mark.unit

SENSORS = ["sensor.position_resolution=1e-6", "sensor.pressure_noise_std=2e4", "sensor.seed=3",
           "ppc_controller/velocity_source=estimated"]
#: a multisine that reaches the oil spring (31 Hz) and the friction (0.5 Hz, 8 mm)
EXCITE = ["multisine.frequency_1=0.5", "multisine.amplitude_1=0.008",
          "multisine.frequency_2=7", "multisine.amplitude_2=0.0005",
          "multisine.frequency_3=31", "multisine.amplitude_3=0.0001",
          "reference_gen/limits.max_acceleration=20"]
CONSTANT = [f"hydraulic_plant/{name}.amplitude=0" for name in (
    "viscous_friction", "coulomb_friction", "stribeck_friction", "internal_leakage",
    "load_force", "flow_disturbance_1", "flow_disturbance_2")]
AXIS = ["hydraulic_plant/load_mass=40", "hydraulic_plant/bulk_modulus=6e8",
        "hydraulic_plant/flow_gain=8.3e-8", "hydraulic_plant/load_force.offset=900"]


def _recording(duration: float, sets: list[str], sensed: bool = True):
    return _cached_recording(duration, tuple(sets), sensed)


@functools.lru_cache(maxsize=8)
def _cached_recording(duration: float, sets: tuple, sensed: bool):
    """A closed-loop run (PID on the multisine) as the sensors measured it, and its config."""
    config = resolve(controller="pid", scenario="multisine",
                     sets=(SENSORS if sensed else []) + EXCITE + list(sets))
    run = simulate(config, duration)
    assert run.ok, run.status
    sv = sensors.pack(config.plant)
    m = np.array([sensors.measure(sv, k, run["y"][k], run["v"][k], run["P1"][k], run["P2"][k])
                  for k in range(len(run["t"]))])
    return Signals(5e-4, run["u"], m[:, 0], m[:, 2], m[:, 3], "test"), config


def _save_npy(path, data: Signals, n: int | None = None) -> None:
    n = len(data) if n is None else n
    a = np.zeros(n, dtype=[(f, float) for f in ("t", "u", "y", "P1", "P2")])
    a["t"] = np.arange(n) * data.T
    a["u"], a["y"], a["P1"], a["P2"] = data.u[:n], data.y[:n], data.P1[:n], data.P2[:n]
    np.save(path, a)


def test_the_model_with_the_true_coefficients_is_the_plant():
    data, config = _recording(3.0, CONSTANT + AXIS, sensed=False)
    result = fit(data, resolve().plant)  # starts from Table 1, not from the truth
    for name in result.free:
        true = float(config.plant[name])
        assert result.estimate[name] == pytest.approx(true, rel=1e-6), name
        assert result.interval[name][0] <= result.estimate[name] <= result.interval[name][1]
    assert min(result.validation_fit.values()) > 99.99


def test_a_sensed_closed_loop_recording_of_another_axis_gives_its_mass_and_oil():
    data, config = _recording(5.0, AXIS)
    result = fit(data, resolve().plant)
    err = {n: result.estimate[n] / float(config.plant[n]) - 1.0 for n in result.free}
    assert abs(err["bulk_modulus"]) < 0.03 and abs(err["flow_gain"]) < 0.03, err
    assert abs(err["load_mass"]) < 0.05, err
    assert result.validation_fit["y"] > 95.0, result.validation_fit
    # the noise found is the sensors' (a 1 um step: 0.29 um; 20 kPa), plus what the model
    # does not hold (the time-varying parts), not more than twice that
    assert 2.9e-7 < result.noise["y"] < 5e-6 and 1.9e4 < result.noise["P1"] < 4e4


def test_fit_percent_is_matlabs_compare():
    x = np.sin(np.linspace(0.0, 10.0, 500))
    assert fit_percent(x, x) == 100.0
    assert fit_percent(x, np.full_like(x, x.mean())) == pytest.approx(0.0)
    assert fit_percent(x, x * np.nan) == -np.inf


def test_a_recording_without_fast_motion_names_what_it_cannot_determine(tmp_path, capsys):
    # a slow sine alone (0.5 Hz, 8 mm: m a is 2.4 N, 3 kPa of pressure difference) from a
    # loop without noise (noise in the loop dithers the valve: with the encoder's alone the
    # mass came out within 2 %), recorded by poor sensors (5 um, 0.2 MPa)
    slow = ["multisine.amplitude_2=0", "multisine.amplitude_3=0"]
    data, _ = _recording(3.0, CONSTANT + slow, sensed=False)
    rng = np.random.default_rng(5)
    data = Signals(data.T, data.u, data.y + rng.normal(0.0, 5e-6, len(data)),
                   data.P1 + rng.normal(0.0, 2e5, len(data)),
                   data.P2 + rng.normal(0.0, 2e5, len(data)), "slow")
    _save_npy(tmp_path / "slow.npy", data)
    status = main(["fit", str(tmp_path / "slow.npy"), "--out", str(tmp_path / "out"), "--fix",
                   "viscous_friction.offset,coulomb_friction.offset,stribeck_friction.offset,"
                   "internal_leakage.offset,supply_pressure"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.count("\n") == 0, err
    assert "does not determine" in err and "no estimate written" in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """identify.sh fit of a noise-free recording of the AXIS (once per module): its directory
    and what the command printed."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("fitted")
    data, _ = _recording(3.0, CONSTANT + AXIS, sensed=False)
    _save_npy(tmp / "run.npy", data)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["fit", str(tmp / "run.npy"), "--out", str(tmp / "out")]) == 0
    return tmp / "out", printed.getvalue()


def test_the_fit_writes_a_parameter_file_the_tools_load(fitted):
    out_dir, out = fitted
    assert "validation fit y 100.0 %" in out, out
    loaded = resolve(params_file=out_dir / "plant.yaml")
    for node in (loaded.plant, loaded.controller):
        assert node["load_mass"] == pytest.approx(40.0, rel=1e-6)
        assert node["flow_gain"] == pytest.approx(8.3e-8, rel=1e-6)
    record = json.loads((out_dir / "identification.json").read_text())
    for name, entry in record["estimates"].items():
        assert entry["determined"], name
        assert loaded.plant[name] == pytest.approx(entry["value"], rel=1e-9), name
    assert loaded.controller["backstepping.load_force"] == pytest.approx(900.0, rel=1e-6)
    assert record["estimates"]["bulk_modulus"]["value"] == pytest.approx(6e8, rel=1e-6)
    assert record["validation_fit_percent"]["P1"] > 99.99
    assert (out_dir / "residuals.png").stat().st_size > 10000
    assert "| load_mass | m | 40 |" in (out_dir / "identification.md").read_text()


def test_an_undetermined_estimate_keeps_its_nominal_value_in_the_parameter_file():
    from axis_offline.identify_report import plant_sections

    data, _ = _recording(2.5, CONSTANT + ["hydraulic_plant/load_mass=40",
                                          "hydraulic_plant/flow_gain=8.3e-8"], sensed=False)
    result = fit(data, resolve().plant, ["load_mass", "flow_gain"], load_drift=None)
    assert plant_sections(result)["hydraulic_plant"]["load_mass"] == pytest.approx(40.0)
    result.warnings.append("load_mass: undetermined by this recording (test)")
    sections = plant_sections(result)
    assert "load_mass" not in sections["hydraulic_plant"]  # the preset's value stays
    assert "load_mass" not in sections["ppc_controller"]
    assert sections["ppc_controller"]["flow_gain"] == pytest.approx(8.3e-8)


def _columns(n: int = 8000, T: float = 5e-4) -> dict[str, np.ndarray]:
    t = np.arange(n) * T
    return {"t": t, "u": np.sin(t), "y": 1e-3 * np.sin(t), "P1": 5e6 + 0 * t, "P2": 5e6 + 0 * t}


@pytest.mark.parametrize("change,message", [
    (lambda c: c["P1"].__setitem__(100, np.nan), "1 samples of P1 are NaN or infinite (the "
     "first at t = 0.05 s)"),
    (lambda c: c.__setitem__("t", np.concatenate([c["t"][:50], c["t"][50:] + 0.01])),
     "a gap: the step at t = 0.0245 s is 0.0105 s"),
    (lambda c: c.__setitem__("t", np.concatenate([c["t"][:4000], c["t"][4000] + np.arange(
        4000) * 1e-3])), "mixed sample times"),
    (lambda c: [c.__setitem__(k, v[:1000]) for k, v in list(c.items())], "0.5 s of samples: "
     "too short"),
    (lambda c: c.__setitem__("u", 0.0 * c["u"]), "no excitation (u is constant)"),
])
def test_bad_signals_are_refused_in_one_line(change, message):
    cols = _columns()
    change(cols)
    with pytest.raises(DataError) as info:
        check_signals(cols, "rec")
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_files_without_a_signal_name_it(tmp_path):
    a = np.zeros(10, dtype=[(f, float) for f in ("t", "u", "y")])
    np.save(tmp_path / "a.npy", a)
    with pytest.raises(DataError, match="no column P1, P2"):
        load_signals(tmp_path / "a.npy")
    (tmp_path / "b.csv").write_text("t,u,y,P1\n0,0,0,0\n")
    with pytest.raises(DataError, match="no column P2 in the header"):
        load_signals(tmp_path / "b.csv")
    (tmp_path / "c.csv").write_text("t,u,y,P1,P2\n0,0,0,0,0\n0.0005,x,0,0,0\n")
    with pytest.raises(DataError, match="line 3 is not a row of numbers"):
        load_signals(tmp_path / "c.csv")
    with pytest.raises(DataError, match="no such file"):
        load_signals(tmp_path / "none.npy")


def test_cli_refuses_bad_options_in_one_line(tmp_path, capsys):
    _save_npy(tmp_path / "r.npy", Signals(5e-4, *(np.zeros(10) for _ in range(4))))
    for argv, message in (
            (["--fix", "mass"], "--fix mass: not a coefficient"),
            (["--set", "load_mass=-1"], "load_mass"),
            (["--segment", "3"], "--segment 3: at least 10"),
            (["--train-share", "1"], "--train-share 1: between 0.2 and 0.95")):
        assert main(["fit", str(tmp_path / "r.npy"), "--out", str(tmp_path / "o"), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and err.count("\n") == 0, err
    assert not (tmp_path / "o").exists()


def test_tuning_for_the_axis_covers_its_intervals_widened_to_the_checked_accuracy(fitted):
    from axis_offline.plant_tune import axis_runs, score

    runs = axis_runs(fitted[0] / "plant.yaml")
    assert len(runs) == 18 and runs[0][0] == "step centre" and runs[9][0] == "sine centre"
    masses = sorted({float(s.split("=")[1]) for _, sets in runs for s in sets
                     if s.startswith("hydraulic_plant/load_mass=")})
    # noise-free data: the 95 % interval is far inside 5 %, so the corners are at +-5 %
    assert masses == pytest.approx([38.0, 40.0, 42.0], rel=1e-5)
    ok = {"status": "ok", "bound_violations": 0, "fault_time": None,
          "metrics": {"bounds_held": True, "max_abs_z1": 4e-6}}
    bad = {"status": "controller_fault", "bound_violations": 0, "fault_time": 5.0,
           "metrics": {"bounds_held": None, "max_abs_z1": None}}
    assert score([ok, ok], 1e-5, 20.0)["objective"] == pytest.approx(0.4)
    later = score([ok, dict(bad, fault_time=15.0)], 1e-5, 20.0)
    assert later["failed"] == 1 and later["objective"] < score([ok, bad], 1e-5, 20.0)["objective"]


@pytest.mark.parametrize("method", ["cma", "random"])
def test_tuning_for_the_axis_writes_a_preset_with_the_asked_accuracy(tmp_path, method, capsys,
                                                                    fitted):
    from axis_offline.plant_tune import main as tune

    status = tune(["--plant", str(fitted[0] / "plant.yaml"), "--accuracy", "100e-6",
                   "--method", method, "--budget", "3", "--duration", "0.5",
                   "--out", str(tmp_path / "tuned.yaml")])
    out = capsys.readouterr().out
    assert status == 0 and f"{method}, 3 candidates" in out, out
    preset = resolve(params_file=tmp_path / "tuned.yaml")
    assert preset.controller["phi1_final"] == 100e-6
    assert preset.controller["phi1_initial"] >= 200e-6
    assert preset.plant["load_mass"] == pytest.approx(40.0, rel=1e-6)  # the identified axis
    assert tune(["--plant", str(tmp_path / "none.yaml")]) == 2
    assert "--plant" in capsys.readouterr().err


def test_a_servo_valve_s_bandwidth_is_fitted_where_the_nominal_valve_is_not_ideal():
    data, _ = _recording(2.5, CONSTANT + ["hydraulic_plant/valve.natural_frequency=100"],
                         sensed=False)
    nominal = resolve(sets=["hydraulic_plant/valve.natural_frequency=150"]).plant
    result = fit(data, nominal, ["load_mass", "flow_gain", "valve.natural_frequency"],
                 load_drift=None, max_nfev=20)
    assert result.estimate["valve.natural_frequency"] == pytest.approx(100.0, rel=1e-3)
    assert result.estimate["load_mass"] == pytest.approx(30.0, rel=1e-3)
    with pytest.raises(ValueError, match="need a nominal valve"):
        fit(data, resolve().plant, ["valve.natural_frequency"])


def test_check_identifies_an_axis_of_the_envelope_with_its_values_hidden():
    from axis_offline.identify_check import axis_points, check_axis

    points = axis_points("config/studies/envelope.yaml", 1, 0)
    assert [label for label, _ in points] == ["draw 1"]
    label, sets = points[0]
    truth = resolve(sets=sets).plant
    assert truth["load_mass"] != resolve().plant["load_mass"]  # not Table 1's axis
    row = check_axis(label, sets, "lockstep", 3.0, control_duration=4.0)
    for name, entry in row["parameters"].items():
        assert entry["true"] == truth[name]
        assert entry["error"] == pytest.approx((entry["estimate"] - entry["true"])
                                               / max(abs(entry["true"]), 1e-30), rel=1e-6) \
            or name == "load_force.offset"
    assert abs(row["parameters"]["bulk_modulus"]["error"]) < 0.03, row["parameters"]
    assert set(row["control"]) == {"step", "sine"}
    assert all(c["nominal"] > 0 and c["identified"] > 0 for c in row["control"].values())


def test_an_experiment_the_reference_would_refuse_is_refused_before_anything_starts(tmp_path,
                                                                                  capsys):
    status = main(["experiment", "--out", str(tmp_path / "exp"), "--levels", "0:0.05"])
    err = capsys.readouterr().err.strip()  # 50 mm: past the 40 mm soft stroke limit
    assert status == 2 and err.count("\n") == 0 and "stroke" in err, err
    assert not (tmp_path / "exp").exists()
