"""Simulate the plant's FMU with FMPy, as a tool outside this project would: run in a
process that cannot import the project's packages (test_fmu.py starts it without the
workspace on PYTHONPATH).

    python run_fmu.py CASE.json

CASE: ``{"fmu": dir, "out": file.npy, "step": s, "start_values": {...}, "command": [...],
"load": [...], "reasons": bool}``; the command and the load per communication step. Prints
one JSON line: ``{"ok": bool, "error": str, "log": [...], "modules": [...]}``; writes the
outputs (time, then :data:`OUTPUTS`) to ``out`` when the run ends.

``reasons``: FMPy's debug logging on, without which pythonfmu 0.7.0 passes no message (a
refusal's reason included). This process can abort at its exit (glibc: a corrupted heap
found by an exit handler, after the results were out; docs/FMU.md), so it ends with
``os._exit`` once its line is printed and the outputs are written.
"""
import json
import os
import sys

import numpy as np
from fmpy import simulate_fmu

OUTPUTS = ("y", "v", "P1", "P2", "y_measured", "v_measured", "P1_measured", "P2_measured")
case = json.loads(open(sys.argv[1]).read())
log = []


def logger(env, instance, status, category, message):
    log.append(f"{int(status)} {message.decode() if isinstance(message, bytes) else message}")


step = case["step"]
times = np.arange(len(case["command"])) * step
signal = np.array(list(zip(times, case["command"], case["load"])),
                  dtype=[("time", float), ("u", float), ("F_L", float)])
result = {"ok": True, "error": "", "log": log}
try:
    rows = simulate_fmu(case["fmu"], start_time=0.0, stop_time=len(times) * step,
                        step_size=step, output_interval=step, input=signal,
                        output=list(OUTPUTS), start_values=case["start_values"],
                        logger=logger, debug_logging=bool(case.get("reasons")))
    np.save(case["out"], np.column_stack([rows[n] for n in ("time", *OUTPUTS)]))
except Exception as exc:  # noqa: BLE001 - the error is what the test checks
    result.update(ok=False, error=f"{type(exc).__name__}: {exc}")
result["modules"] = sorted(m for m in ("rclpy", "axis_runtime", "axis_offline", "ppc_controller")
                           if m in sys.modules)
print(json.dumps(result), flush=True)
os._exit(0)
