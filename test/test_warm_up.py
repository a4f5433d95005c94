"""Every kernel a node's loop calls is loaded by the node's warm-up, before the first sample.

A kernel first called inside the loop loads there (from numba's cache: milliseconds; with a
cold cache it compiles: hundreds of milliseconds), and in a realtime run the valve goes
without commands meanwhile: measured with a cold cache, a composed AAPPC sine run stalled
354 ms at its first samples (the safety guard compiled at the first step, the reference block
and the predictor loaded), the plant applied the safe command and chi_3 left its bound at
0.14 s. Here, in a fresh process through numba's dispatchers (AXIS_KERNELS=jit): the parts
each node builds, their warm-ups only, then the calls the loops make per sample, with every
front-end option on; no dispatcher may gain a signature after the warm-ups.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.unit

SCRIPT = r"""
import json, sys
import numpy as np
from axis_common.jit import PACKAGES, compile_all
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.law import ControllerFault
from ppc_controller.predictor import Predictor
from ppc_controller.registry import core_group, make_law
from ppc_controller.valve_compensation import ValveCompensation
from ppc_controller.velocity import law_state, pack_source, warm_up as warm_up_source
from axis_common.jit import compiled
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator

law_name, delay = sys.argv[1], int(sys.argv[2])
compile_all()

def signatures():
    seen = {}
    for name, module in list(sys.modules.items()):
        if module is None or name.split(".")[0] not in PACKAGES:
            continue
        for key, value in vars(module).items():
            if hasattr(value, "signatures") and hasattr(value, "py_func"):
                seen[f"{value.py_func.__module__}.{value.py_func.__qualname__}"] = [
                    str(s) for s in value.signatures]
    return seen

values = PLANT_CORE.preset("default")
values.update({"sensor.delay": delay, "sensor.position_resolution": 1e-6})
plant = HydraulicPlant(values)
reference = ReferenceGenerator(REFERENCE.preset("default"))
law_values = core_group(law_name).preset("default")
law_values.update({"delay_compensation": 1, "velocity_source": "estimated",
                   "valve_compensation.natural_frequency": 100.0})
law = make_law(law_values)
predictor, valve = Predictor(law_values), ValveCompensation(law_values)
source, bound_state = pack_source(law_values), compiled(law_state)
# the warm-ups the nodes make (plant_node, reference_node, controller_node)
plant.warm_up(); reference.warm_up(); law.warm_up()
warm_up_source(source, bound_state); predictor.warm_up(); valve.warm_up()
before = signatures()
# the loops' per-sample calls (realtime_loop / the lockstep step, the reference block, the
# controller's front end and law)
rows = reference.block(0, 50)
for k in range(20):
    y, v, p1, p2 = plant.measured()
    y, v, p1, p2 = bound_state(source, np.float64(y), np.float64(v), np.float64(p1),
                               np.float64(p2))
    y, v, p1, p2 = predictor.predict(k * 5e-4, y, v, p1, p2, np.float64(1.0))
    try:  # the loop here is no closed loop of the node's timing: a bound may break
        u = valve(law.compute((k + 1) * 5e-4, y, v, p1, p2, *rows[k + 1]))
    except ControllerFault:
        u = valve(0.0)
    predictor.sent(u)
    plant.advance(plant.guarded(u))
after = signatures()
print("RESULT " + json.dumps({name: sigs for name, sigs in after.items()
                              if sigs != before.get(name)}))
"""


@pytest.mark.parametrize("law", ["aappc", "aac", "pid", "backstepping"])
@pytest.mark.parametrize("delay", [0, 1])
def test_the_warm_ups_load_every_kernel_the_loops_call(law, delay):
    env = dict(os.environ, AXIS_KERNELS="jit")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, law, str(delay)], env=env,
                          capture_output=True, text=True, timeout=300)
    result = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and result, proc.stderr[-2000:]
    loaded_in_loop = json.loads(result[0][7:])
    assert loaded_in_loop == {}, f"kernels first loaded inside the loop: {loaded_in_loop}"
