"""Two graphs in two namespaces on one ROS_DOMAIN_ID at once: no cross-talk, each bit for bit
equal to its own in-process run.

Both are real ``scripts/launch.sh`` runs (recorder, reference generator, controller, plant),
started together on the same domain; the second plant leaves the global /clock to the first
(``--no-clock``). Different scenarios and laws make a mixed-up message visible in y and u.
"""
from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

from ros_helpers import REPO_ROOT

pytest.importorskip("rclpy")

from axis_runtime.config import resolve  # noqa: E402
from axis_runtime.mcap_reader import read_arrays, read_metadata  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402
from test_nodes_lockstep import unique_rows  # noqa: E402

pytestmark = pytest.mark.graph

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
DURATION = 2.0
GRAPHS = (("/axis", ["--scenario", "step", "--controller", "aappc"]),
          ("/axis2", ["--scenario", "sine", "--controller", "aac", "--no-clock"]))


def _env() -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    return env


def test_two_namespaced_graphs_run_at_once_and_each_equals_its_simulation(tmp_path,
                                                                        ros_domain_id):
    procs = {}
    for ns, args in GRAPHS:
        out = tmp_path / ns.strip("/")
        procs[ns] = (out, subprocess.Popen(
            ["bash", LAUNCH, "--namespace", ns, "--duration", str(DURATION), "--out", str(out),
             "--domain-id", str(ros_domain_id), *args], env=_env(), stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL))
    logs = {}
    for ns, (out, proc) in procs.items():
        try:
            logs[ns] = proc.communicate(timeout=180)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            logs[ns] = proc.communicate()[0]
    for ns, (out, proc) in procs.items():
        assert proc.returncode == 0, f"{ns}:\n{logs[ns]}"
    n = int(round(DURATION / 5e-4))
    for ns, (out, _proc) in procs.items():
        path = out / "run"
        meta = read_metadata(path)["run"]
        assert meta["namespace"] == ns
        arrays = read_arrays(path)
        topics = set(arrays)
        assert topics == {f"{ns}/{name}" for name in ("state", "reference", "plant_log",
                                                       "controller_diagnostics",
                                                       "plant_status")}, topics
        config = resolve("default", out / "params.yaml")  # the file reproduces the run
        ref = simulate(config, DURATION)
        assert ref.ok and len(ref["t"]) == n
        state = arrays[f"{ns}/state"]
        states = unique_rows(state.data)
        command = arrays[f"{ns}/plant_log"]  # the commands the plant applied
        np.testing.assert_array_equal(states[:, 0], np.arange(n + 1))
        np.testing.assert_array_equal(command.data[:, 0], np.arange(n + 1))  # and the last state
        assert np.array_equal(states[:n, state.fields.index("y")], ref["y"]), f"{ns}: y differs"
        assert np.array_equal(command.data[:n, command.fields.index("u")], ref["u"]), \
            f"{ns}: u differs"
        plant_log = (out / "hydraulic_plant.log").read_text()
        assert "two time masters" not in plant_log, plant_log
    # the two runs are different runs (a graph that read the other's topics would not be)
    a, b = (read_arrays(out / "run") for out, _ in procs.values())
    assert not np.array_equal(a["/axis/state"].data[:50, 2], b["/axis2/state"].data[:50, 2])
