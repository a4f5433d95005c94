#!/usr/bin/env python3
"""Compile (or load) every compiled kernel once, in this one process, before many processes
start at once: ``scripts/test.sh`` runs it before pytest.

On a fresh checkout numba has no cache yet, and the node processes a test starts would each
compile the same kernels at the same time (a minute of CPU each on the shared cores, and
start-up timeouts). Here each kernel is compiled once and cached beside its source; later
processes load it. Calls what the nodes call at start and per sample (the law kernels, the
plant step and its sensors, the reference, the controller's front end) and one short
in-process run of each law with every front-end option on (the compiled closed loop).
Then the entry kernels called so far (their signatures now known) are compiled ahead of time
into one module the nodes and the single run load without numba (axis_common.aot), unless
it is current. scripts/test.sh and scripts/demo.sh run this first.
"""
from __future__ import annotations

import os
import time


def main() -> int:
    t0 = time.perf_counter()
    os.environ["AXIS_KERNELS"] = "jit"  # every call through its dispatcher: signatures seen
    from axis_offline.batch import run_batch
    from axis_runtime.config import resolve
    from axis_offline.simulation import simulate
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE
    from ppc_controller.predictor import Predictor
    from ppc_controller.registry import LAWS, core_group, make_law
    from ppc_controller.velocity import law_state, pack_source
    from reference_gen.parameters import REFERENCE
    from reference_gen.signals import ReferenceGenerator
    from axis_common import aot
    from axis_common.jit import PACKAGES, compiled
    from ppc_controller.valve_compensation import ValveCompensation

    front = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1",
             "hydraulic_plant/sensor.position_resolution=1e-6",
             "ppc_controller/velocity_source=estimated"]
    values = PLANT_CORE.preset("default")
    values["sensor.position_resolution"] = 1e-6
    for delay in (0, 1):  # the sensors without lag (measure) and with (sense)
        plant = HydraulicPlant(dict(values, **{"sensor.delay": delay}))
        plant.warm_up()
        plant.measured()
        plant.guarded(0.0)
    reference = ReferenceGenerator(REFERENCE.preset("default"))
    reference.warm_up()
    reference.block(0, 4)
    for name in LAWS:
        law_values = core_group(name).preset("default")
        make_law(law_values).warm_up()
        law_values.update(delay_compensation=1, velocity_source="estimated")
        Predictor(law_values).predict(0.0, 0.0, 0.0, 5e6, 5e6, 1.0)
        compiled(law_state)(pack_source(law_values), 0.0, 0.0, 5e6, 5e6)
        law_values["valve_compensation.natural_frequency"] = 100.0
        ValveCompensation(law_values)(0.1)
        for sets in ([], front):
            simulate(resolve(controller=name, sets=sets), 0.01)
    run_batch([resolve(sets=front)], 0.01)  # one at a time
    run_batch([resolve()], 0.01)  # in SIMD lanes (axis_offline.lanes)
    print(f"warm_kernels: every kernel compiled or loaded in {time.perf_counter() - t0:.1f} s",
          flush=True)
    # every entry kernel of the nodes and of the single run has been called once: their
    # signatures are known, the ahead-of-time module can be built (axis_common.aot)
    print(f"warm_kernels: {aot.build(PACKAGES)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
