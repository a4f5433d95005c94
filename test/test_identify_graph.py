"""identify.sh experiment over ROS: the node graph with the excitation and a real axis's
sensors records a bag, identify.sh fit reads it and gives the drawn axis back.

The bag holds what the sensors measured (plant_log's first columns, the rebuilt /axis/state)
and the truth beside it; the fit must read the measured columns (with the true ones the noise
level it finds would be zero, and the check on it fails).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from axis_runtime import mcap_reader
from axis_runtime.config import resolve
from axis_offline.identify_cli import main as identify

pytestmark = pytest.mark.graph

SENSORS = ["hydraulic_plant/sensor.position_resolution=1e-6",
           "hydraulic_plant/sensor.pressure_noise_std=2e4",
           "ppc_controller/velocity_source=estimated"]
AXIS = ["hydraulic_plant/load_mass=38", "hydraulic_plant/bulk_modulus=6.3e8",
        "hydraulic_plant/flow_gain=8.1e-8"]


def _experiment(out, domain_id: int, extra: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    argv = [sys.executable, "-m", "axis_offline.identify_cli", "experiment", "--out", str(out),
            "--duration", "4", *extra]
    for s in SENSORS + AXIS + ["reference_gen/excitation.band_acceleration=3"]:
        argv += ["--set", s]
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)


def test_a_recorded_experiment_is_identified_from_what_the_sensors_measured(tmp_path,
                                                                           ros_domain_id,
                                                                           capsys):
    done = _experiment(tmp_path / "exp", ros_domain_id, [])
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"identify.sh fit {tmp_path / 'exp' / 'run'}" in done.stdout
    bag = tmp_path / "exp" / "run"
    arrays = mcap_reader.read_arrays(mcap_reader.resolve_input(bag)[0])
    log = arrays["/axis/plant_log"]
    y, y_true = (log.data[:, log.fields.index(n)] for n in ("y", "y_true"))
    assert np.any(y != y_true) and np.max(np.abs(y - y_true)) < 2e-6  # the encoder's rounding
    assert identify(["fit", str(bag), "--out", str(tmp_path / "fit")]) == 0
    record = json.loads((tmp_path / "fit" / "identification.json").read_text())
    truth = resolve(sets=AXIS).plant
    for name, tolerance in (("bulk_modulus", 0.03), ("flow_gain", 0.03), ("load_mass", 0.05)):
        estimate = record["estimates"][name]["value"]
        assert abs(estimate / truth[name] - 1.0) < tolerance, (name, estimate, truth[name])
    # what the sensors measured: at least the 1 um encoder's rounding noise (0.29 um)
    assert record["noise"]["y"] > 2.5e-7 and record["noise"]["P1"] > 1.5e4, record["noise"]
    out = capsys.readouterr().out
    assert "validation fit y" in out
