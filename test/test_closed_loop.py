"""Closed loop in process: agreement with the straightforward loop, and the targets on short runs."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hydraulic_plant.parameters import PLANT_CORE
from axis_runtime.config import resolve
from ppc_controller.parameters import CONTROLLER_CORE
from ppc_controller.registry import LAWS
from axis_offline.simulation import csv_columns, simulate, write_outputs
from reference_loop import straightforward_run

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("controller", tuple(LAWS))
def test_simulator_equals_straightforward_loop(controller):
    config = resolve(controller=controller, scenario="step")
    result = simulate(config, 1.5)
    y, u = straightforward_run(PLANT_CORE.select(config.plant), CONTROLLER_CORE.select(config.controller), 3000)
    assert result.ok and len(y) == 3000
    # different operation order only: agreement to rounding, far below 1 nm / 1 uV
    np.testing.assert_allclose(result["y"], y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["u"], u, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def short_runs():
    """12 s of Case 1: the first rise, hold, fall and the start of the next rise."""
    return {c: simulate(resolve(controller=c, scenario="step"), 12.0) for c in ("aappc", "aac")}


def test_aappc_keeps_every_bound_and_small_input(short_runs):
    m = short_runs["aappc"].metrics
    assert short_runs["aappc"].ok and m["bounds_held"]
    assert max(m["max_abs_chi"]) < 1.0
    assert m["max_abs_u"] <= 0.25


def test_aappc_at_most_half_of_aac_once_adapted():
    """The 50 % claim on the third transition (8-12 s) with the preset tuned for the paper's
    cases (the tuning on the paper cases, docs/records/tuning/paper_cases.json); the robust default trades it away
    (docs/REPRODUCTION.md, Tuning); the 40 s figures are in the report."""
    root = Path(__file__).resolve().parent.parent
    first = json.loads((root / "docs" / "records" / "tuning" / "paper_cases.json").read_text())["winner"]
    sets = [f"ppc_controller/{k}={v!r}" for k, v in first.items()] + [
        # the command filters of that tuning, and AAC's Gamma_44 shared with AAPPC's as then
        f"ppc_controller/aac_adaptation_rate_4={first['adaptation_rate_4']!r}",
        "ppc_controller/command_filter_discretization=forward_euler",
        "ppc_controller/filter_gain_1=2000.0", "ppc_controller/filter_gain_2=2000.0"]
    runs = {c: simulate(resolve(controller=c, scenario="step", sets=sets), 12.0)
            for c in ("aappc", "aac")}
    window = lambda r: np.abs(r["z1"][r["t"] >= 8.0]).max()  # noqa: E731
    assert window(runs["aappc"]) <= 0.5 * window(runs["aac"])


def test_input_has_no_chatter_in_steady_state(short_runs):
    r = short_runs["aappc"]
    u = r["u"][r["t"] >= 2.0]
    assert np.abs(np.diff(u)).max() <= 0.01 * (r["u"].max() - r["u"].min())


def test_faulted_run_keeps_what_it_has_and_says_why():
    config = resolve(preset="paper")
    result = simulate(config, 1.0)
    assert not result.ok and "chi_" in result.status
    assert result.fault_time is not None and result.fault_time < 1.0
    assert 0 < len(result["t"]) < 2000
    assert result.metrics["status"] == result.status and result.metrics["bounds_held"] is False


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "axis_offline.simulate_cli", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.graph
def test_cli_npy_and_csv_hold_the_same_numbers(tmp_path):
    args = ("--scenario", "step", "--controller", "pid", "--duration", "0.3")
    npy, csv = _cli(*args, "--out", str(tmp_path / "n")), _cli(*args, "--format", "csv", "--out",
                                                                str(tmp_path / "c"))
    assert npy.returncode == 0 and csv.returncode == 0, npy.stderr + csv.stderr
    table = np.load(tmp_path / "n" / "timeseries.npy")
    assert table.dtype.names == csv_columns("pid") and table.shape == (600,)
    rows = np.loadtxt(tmp_path / "c" / "timeseries.csv", delimiter=",", skiprows=1)
    for i, name in enumerate(table.dtype.names):  # %.17g round-trips every double exactly
        np.testing.assert_array_equal(table[name], rows[:, i], err_msg=name)
    assert not (tmp_path / "n" / "timeseries.csv").exists()


@pytest.mark.graph
def test_cli_writes_the_three_outputs(tmp_path):
    proc = _cli("--scenario", "sine", "--controller", "aac", "--duration", "0.5", "--out", str(tmp_path),
                "--set", "k1=600", "--format", "csv")
    assert proc.returncode == 0, proc.stderr
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == csv_columns("aac")
    assert header[:8] == ["t", "r", "r_dot", "r_ddot", "y", "v", "P1", "P2"]
    assert header[-6:] == [f"true_theta{i}" for i in range(1, 7)]
    rows = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert rows.shape == (1000, len(csv_columns("aac")))
    assert rows[1, 0] == 0.0005
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("status", "fault_time", "steady_state_window", "max_abs_z1", "mean_abs_z1", "std_abs_z1",
                "rms_z1", "max_abs_u", "max_abs_chi", "bounds_held"):
        assert key in metrics
    assert metrics["status"] == "ok" and len(metrics["max_abs_chi"]) == 3
    params = (tmp_path / "params.yaml").read_text()
    assert "k1: 600.0" in params and "controller_type: aac" in params and "scenario: sine" in params
    # the written params reproduce the run
    again = resolve(params_file=tmp_path / "params.yaml")
    assert again.controller["k1"] == 600.0 and again.reference["scenario"] == "sine"


@pytest.mark.graph
def test_cli_fault_exits_1_and_still_writes(tmp_path):
    proc = _cli("--preset", "paper", "--duration", "1", "--out", str(tmp_path))
    assert proc.returncode == 1
    assert "FAULT" in proc.stderr and "chi_" in proc.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["fault_time"] is not None


@pytest.mark.parametrize("args,needle", [
    (["--scenario", "ramp"], "ramp"),
    (["--controller", "lqr"], "lqr"),
    (["--preset", "fast"], "fast"),
    (["--set", "no_such_gain=1"], "no_such_gain"),
    (["--set", "k1=-5"], "k1"),
    (["--set", "k1=fast"], "k1"),
    (["--set", "integrator_substeps=2.5"], "integrator_substeps"),
    (["--set", "phi2_final=0.9"], "phi2_final"),
    (["--set", "scenario=ramp"], "scenario"),
    (["--set", "k1"], "NAME=VALUE"),
    (["--set", "nonode/k1=1"], "nonode"),
    (["--duration", "-1"], "duration"),
    (["--params", "/nonexistent.yaml"], "/nonexistent.yaml"),
])
@pytest.mark.graph
def test_cli_bad_input_exits_2_naming_it(tmp_path, args, needle):
    proc = _cli(*args, "--out", str(tmp_path / "o"))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.graph
def test_params_file_with_unknown_parameter_is_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("ppc_controller:\n  ros__parameters:\n    k9: 1.0\n")
    proc = _cli("--params", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "k9" in proc.stderr


def test_written_outputs_of_a_result(tmp_path):
    result = simulate(resolve(), 0.05)
    write_outputs(result, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "params.yaml", "timeseries.csv"]
