"""The ahead-of-time kernels (axis_common.aot): built by scripts/dev/warm_kernels.py (which
scripts/test.sh runs first), used without numba by the nodes' core objects and the single run,
bit for bit what the JIT-compiled kernels give, and left alone when they are not current."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.graph

#: a node's per-sample work through its core objects, and a single run of each law with every
#: front-end option on; prints the status line, whether numba was imported, and the results
WORK = """
import sys
import numpy as np
from axis_common import aot
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.registry import LAWS, core_group, make_law
from ppc_controller.valve_compensation import ValveCompensation
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator

out = []
for delay in (0, 2):  # the sensors without and with a lag
    values = dict(PLANT_CORE.preset(), **{"sensor.delay": delay, "sensor.position_noise_std": 1e-6,
                                          "sensor.position_resolution": 1e-6})
    plant = HydraulicPlant(values)
    for k in range(400):
        plant.step(plant.guarded(2.0 * np.sin(k * 0.01)))
        out += list(plant.state) + list(plant.measured())
reference = ReferenceGenerator(dict(REFERENCE.preset(), scenario="sine"))
out += list(reference.block(3, 40).ravel()) + list(reference.evaluate(0.37))
for name in LAWS:
    values = dict(core_group(name).preset(), **{"valve_compensation.natural_frequency": 80.0})
    law = make_law(values)
    compensation = ValveCompensation(values)
    out += [compensation(law.compute(k * 5e-4, 1e-5 * k, 0.0, 5e6, 4e6, 1e-5 * k + 1e-5,
                                             0.0, 0.0))
            for k in range(50)]
    front = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1",
             "ppc_controller/velocity_source=estimated", "hydraulic_plant/sensor.delay=1"]
    result = simulate(resolve(controller=name, sets=front, scenario="sine"), 0.5)
    out += [float(v) for key in sorted(result.columns) for v in result.columns[key]]
np.save(sys.argv[1], np.array(out))
print(aot.status())
print("numba" in sys.modules)
"""


def _run(tmp_path, mode: str):
    path = tmp_path / f"{mode}.npy"
    proc = subprocess.run([sys.executable, "-c", WORK, str(path)], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, AXIS_KERNELS=mode))
    assert proc.returncode == 0, proc.stderr
    status, numba_loaded = proc.stdout.splitlines()
    return status, numba_loaded == "True", np.load(path)


def test_the_nodes_work_and_the_single_run_go_without_numba_and_equal_the_jit_bit_for_bit(
        tmp_path):
    status, numba_loaded, ahead = _run(tmp_path, "aot")
    assert status.startswith("ahead-of-time kernels:") and "in use" in status, status
    assert not numba_loaded
    status, numba_loaded, jitted = _run(tmp_path, "jit")
    assert status == "ahead-of-time kernels: not in use (AXIS_KERNELS=jit)" and numba_loaded
    assert ahead.size == jitted.size > 10000
    assert np.array_equal(ahead, jitted, equal_nan=True)  # bit for bit, NaN where NaN
    assert np.isfinite(ahead).mean() > 0.9  # results, not NaN everywhere


STALE = """
import pathlib, sys
from axis_common import aot
aot.directory = lambda: pathlib.Path(sys.argv[1])
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
HydraulicPlant(PLANT_CORE.preset()).step(0.1)
print(aot.status())
print("numba" in sys.modules)
"""


@pytest.mark.parametrize("change", ["source", "constants", "environment", "missing",
                                    "layout"])
def test_a_module_that_is_not_current_is_not_used(tmp_path, change):
    from axis_common import aot

    copy = tmp_path / "aot"
    shutil.copytree(aot.directory(), copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    if change == "source":
        manifest["sources"]["axis_common.physics"][1] = "0" * 64
        want = "built from another axis_common.physics"
    elif change == "constants":  # a module without kernels: the real axis's layout
        manifest["sources"]["axis_common.physics_real"][1] = "0" * 64
        want = "built from another axis_common.physics_real"
    elif change == "environment":
        manifest["environment"]["numba"] = "0.1"
        want = "built for another numba, llvmlite, Python or CPU"
    elif change == "missing":
        (copy / manifest["file"]).unlink()
        want = "cannot be loaded"
    else:  # a manifest written by an earlier layout (digests without their files)
        manifest["sources"] = {name: digest for name, (_, digest) in
                               manifest["sources"].items()}
        want = "its manifest cannot be read"
    (copy / "manifest.json").write_text(json.dumps(manifest))
    proc = subprocess.run([sys.executable, "-c", STALE, str(copy)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    status, numba_loaded = proc.stdout.splitlines()
    assert status.startswith("ahead-of-time kernels: not in use (" + want), status
    assert numba_loaded == "True"  # the JIT took over
