"""Kernels compile lazily: a process that only declares, records or reports never imports
numba; the first kernel call turns every pending kernel into a numba dispatcher and rebinds
the project's module globals, so compiled callers find compiled callees. Here with the
ahead-of-time module off (AXIS_KERNELS=jit): the JIT path itself (the module: test_aot.py)."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

JIT = dict(os.environ, AXIS_KERNELS="jit")
CHECK = """
import sys
import axis_runtime.config, axis_runtime.recorder_node, axis_offline.report, ppc_controller.registry
assert 'numba' not in sys.modules, 'numba imported by a module that runs no kernel'
from axis_common import physics as kernel
from axis_common.jit import LazyKernel
assert isinstance(kernel.plant_step, LazyKernel)
import numpy as np
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
plant = HydraulicPlant(PLANT_CORE.preset())
y0 = plant.state
plant.step(0.1)  # the first call: numba imported, every kernel a dispatcher
import numba
assert 'numba' in sys.modules
assert isinstance(kernel.plant_step, numba.core.registry.CPUDispatcher), type(kernel.plant_step)
assert isinstance(kernel.profile_values, numba.core.registry.CPUDispatcher)
from ppc_controller import aappc_kernel
assert isinstance(aappc_kernel.aappc_step, numba.core.registry.CPUDispatcher)
print(plant.state != y0)
"""


def test_no_numba_until_a_kernel_runs_then_every_kernel_is_a_dispatcher():
    proc = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                          timeout=300, env=JIT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


LOADED_WITHOUT = """
import sys
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
HydraulicPlant(PLANT_CORE.preset()).step(0.1)  # numba loaded, a cached kernel run
from axis_common.jit import NOT_FOR_NUMBA
print(sorted(n for n in NOT_FOR_NUMBA if n in sys.modules))
import numba, numpy as np
import scipy.linalg, coverage  # afterwards they import as usual
print(float(scipy.linalg.solve(np.array([[2.0]]), np.array([4.0]))[0]))

@numba.njit
def inner(a, b):
    return np.dot(a, b)  # numba's BLAS path still there: it finds scipy when compiled

print(inner(np.arange(3.0), np.arange(3.0)))
"""


def test_numba_loads_without_scipy_linalg_and_coverage_which_still_import_afterwards():
    proc = subprocess.run([sys.executable, "-c", LOADED_WITHOUT], capture_output=True,
                          text=True, timeout=300, env=JIT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[]", "2.0", "5.0"]
