#!/usr/bin/env python3
"""Compile (or load) every compiled kernel once, in this one process, before many processes
start at once: ``scripts/test.sh`` runs it before pytest.

On a fresh checkout numba has no cache yet, and the node processes a test starts would each
compile the same kernels at the same time (a minute of CPU each on the shared cores, and
start-up timeouts). Here each kernel is compiled once and cached beside its source; later
processes load it. Calls what the nodes call at start and per sample (the law kernels, the
plant step and its sensors, the reference, the controller's front end) and one short
in-process run of each law with every front-end option on (the compiled closed loop).
"""
from __future__ import annotations

import time


def main() -> int:
    t0 = time.perf_counter()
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
    from axis_common.jit import compiled

    front = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1",
             "hydraulic_plant/sensor.position_resolution=1e-6",
             "ppc_controller/velocity_source=estimated"]
    values = PLANT_CORE.preset("default")
    values["sensor.position_resolution"] = 1e-6
    plant = HydraulicPlant(values)
    plant.warm_up()
    plant.measured()
    ReferenceGenerator(REFERENCE.preset("default")).warm_up()
    for name in LAWS:
        law_values = core_group(name).preset("default")
        make_law(law_values).warm_up()
        law_values.update(delay_compensation=1, velocity_source="estimated")
        Predictor(law_values).predict(0.0, 0.0, 0.0, 5e6, 5e6, 1.0)
        compiled(law_state)(pack_source(law_values), 0.0, 0.0, 5e6, 5e6)
        for sets in ([], front):
            simulate(resolve(controller=name, sets=sets), 0.01)
    run_batch([resolve(sets=front)], 0.01)
    print(f"warm_kernels: every kernel compiled or loaded in {time.perf_counter() - t0:.1f} s",
          flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
