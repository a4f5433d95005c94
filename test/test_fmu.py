"""The plant as an FMU (scripts/export_fmu.sh, docs/FMU.md): built with pythonfmu, simulated
with FMPy in a process that cannot import this project (only what the FMU carries), and
compared with the in-process plant under the same command and load; bad input refused with
the reason, at export and in the importing tool."""
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from axis_offline.fmu_export import plant_values
from hydraulic_plant.model import HydraulicPlant

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
RUNNER = Path(__file__).resolve().parent / "fmu" / "run_fmu.py"
EXPORT = ["--set", "hydraulic_plant/load_mass=45.0",
          "--set", "hydraulic_plant/sensor.position_resolution=1e-6",
          "--set", "hydraulic_plant/sensor.pressure_noise_std=2000.0"]
T = 0.0005


def export(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(ROOT / "scripts" / "export_fmu.sh"), *args],
                          capture_output=True, text=True, timeout=120)


def run_fmu(tmp: Path, fmu_dir: Path, command, load, start_values=None, step=T,
            reasons=False) -> dict:
    """The FMU under FMPy in a process without the workspace on its path; ``reasons``: with
    FMPy's debug logging, which pythonfmu needs to pass any message (test/fmu/run_fmu.py)."""
    case = tmp / "case.json"
    case.write_text(json.dumps({"fmu": str(fmu_dir), "out": str(tmp / "rows.npy"),
                                "step": step, "start_values": start_values or {},
                                "command": list(command), "load": list(load),
                                "reasons": reasons}))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(RUNNER), str(case)], capture_output=True,
                          text=True, timeout=300, env=env, cwd=tmp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    """The exported FMU, extracted once (numba caches its kernels in the extracted copy)."""
    from fmpy import extract

    tmp = tmp_path_factory.mktemp("fmu")
    proc = export("--out", str(tmp / "axis.fmu"), *EXPORT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(tmp / "axis.fmu")
    return tmp / "axis.fmu", Path(extract(str(tmp / "axis.fmu"), unzipdir=str(tmp / "x")))


def test_the_fmu_carries_its_parameters_and_only_the_packages_it_imports(fmu):
    path, _ = fmu
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        values = json.loads(archive.read("resources/plant_values.json"))
        description = archive.read("modelDescription.xml").decode()
    tops = {n.split("/")[1] for n in names if n.startswith("resources/") and n.count("/") > 1}
    assert tops == {"axis_common", "hydraulic_plant", "pythonfmu"}, tops
    assert not [n for n in names if "__pycache__" in n or n.endswith((".nbi", ".nbc"))]
    assert values == plant_values(sets=EXPORT[1::2]) and values["load_mass"] == 45.0
    for name in ("u", "F_L", "y", "v", "P1", "P2", "y_measured", "P2_measured", "load_mass",
                 "valve.natural_frequency"):
        assert f'name="{name}"' in description, name


def test_the_fmu_equals_the_in_process_plant_over_10_s(fmu, tmp_path):
    _, fmu_dir = fmu
    n = 20000  # 10 s
    t = np.arange(n) * T
    # open loop: a small bias keeps the piston inside the stroke (0-12 mm here)
    command = -0.01 + 0.1 * np.sin(2 * math.pi * 2.0 * t) + 0.05 * np.sin(2 * math.pi * 9.0 * t)
    load = 400.0 * np.sin(2 * math.pi * 0.7 * t)
    bulk = 6.5e8  # set by the importing tool, not at export
    result = run_fmu(tmp_path, fmu_dir, command, load, {"bulk_modulus": bulk})
    assert result["ok"], result
    assert result["modules"] == [], result  # no rclpy, none of the project's other packages
    rows = np.load(tmp_path / "rows.npy")
    assert rows.shape == (n + 1, 9)
    np.testing.assert_allclose(rows[:, 0], np.arange(n + 1) * T, rtol=0, atol=1e-9)

    values = {**plant_values(sets=EXPORT[1::2]), "bulk_modulus": bulk}
    plant, base = HydraulicPlant(values), values["load_force.offset"]
    expected = [(*plant.state, *plant.measured())]
    for k in range(n):  # the load through a validated parameter change, not the FMU's path
        plant.update_params({"load_force.offset": base + float(load[k])})
        plant.step(float(command[k]))
        expected.append((*plant.state, *plant.measured()))
    expected = np.array(expected)
    assert np.ptp(expected[:, 0]) > 1e-3  # the piston moved (mm), the pressures swung
    measured, true = expected[1:, [4, 6, 7]], expected[1:, [0, 2, 3]]  # y, P1, P2 sensed
    assert np.all(np.mean(measured != true, axis=0) > 0.5)  # the sensors are on
    scale = np.max(np.abs(expected), axis=0)
    error = np.max(np.abs(rows[:, 1:] - expected), axis=0) / scale
    print("largest relative difference (y, v, P1, P2, then as measured):", error)
    assert np.all(error <= 1e-9), error


def test_bad_export_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "a.fmu"
    proc = export("--out", str(out), "--set", "hydraulic_plant/bulk_modulus=-1")
    assert proc.returncode == 2 and not out.exists()
    assert proc.stderr.count("\n") == 1 and "bulk_modulus" in proc.stderr, proc.stderr
    proc = export("--out", str(tmp_path / "a.zip"))
    assert proc.returncode == 2 and "ends in .fmu" in proc.stderr, proc.stderr
    out.write_text("taken")
    proc = export("--out", str(out))
    assert proc.returncode == 2 and "--overwrite" in proc.stderr and out.read_text() == "taken"
    proc = export("--out", str(tmp_path / "b.fmu"), "--set", "hydraulic_plant/no_such=1")
    assert proc.returncode == 2 and "no_such" in proc.stderr, proc.stderr


def test_the_importing_tool_gets_the_reason_for_a_bad_parameter_or_step(fmu, tmp_path):
    _, fmu_dir = fmu
    result = run_fmu(tmp_path, fmu_dir, [0.1] * 4, [0.0] * 4, {"bulk_modulus": -1.0},
                     reasons=True)
    assert not result["ok"]
    assert any("parameters refused" in m and "bulk_modulus" in m for m in result["log"]), result
    result = run_fmu(tmp_path, fmu_dir, [0.1] * 4, [0.0] * 4, step=0.0007, reasons=True)
    assert not result["ok"] and "DoStep" in result["error"], result
    assert any("not a whole number of samples" in m for m in result["log"]), result
    result = run_fmu(tmp_path, fmu_dir, [0.1] * 4, [0.0] * 4, step=2 * T)  # whole samples
    assert result["ok"], result
    rows = np.load(tmp_path / "rows.npy")
    plant = HydraulicPlant(plant_values(sets=EXPORT[1::2]))
    for _ in range(2):
        plant.step(0.1)
    # two samples in one step: the bits of two plant steps, measured at the second
    np.testing.assert_array_equal(rows[1, 1:], (*plant.state, *plant.measured()))
