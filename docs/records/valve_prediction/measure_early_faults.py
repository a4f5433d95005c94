"""Lab note: the AAPPC runs of the realtime real-axis study that fault within 20 ms, and what
they need to fault.

Every AAPPC run of config/studies/envelope_real_realtime.yaml is run in process for 25 ms as
the study runs it (command_delay 1, delay_compensation 2, the valve-lag term given the valve's
data); each that faults is run again for 2 s (a) in lockstep (command_delay 0,
delay_compensation 1), (b) under the realtime timing with the paper's ideal valve (the valve
and the valve-lag term off, delay_compensation 1), (c) as in the study with the controller's
nominal mass, bulk modulus, flow gain and supply pressure set to the plant's. Prints each run
and the counts. Not product code; docs/CONTROLLER.md quotes it.

    python docs/records/valve_prediction/measure_early_faults.py     # after: source scripts/env.sh
"""
import numpy as np

from axis_offline.simulation import loop_run
from axis_offline.study_spec import load_spec
from axis_runtime.config import resolve

SPEC = "config/studies/envelope_real_realtime.yaml"
LOCKSTEP = ("hydraulic_plant/command_delay=0", "ppc_controller/delay_compensation=1")
IDEAL_VALVE = ("hydraulic_plant/valve.natural_frequency=0",
               "ppc_controller/valve_compensation.natural_frequency=0",
               "ppc_controller/delay_compensation=1")
EXACT = ("load_mass", "bulk_modulus", "flow_gain", "supply_pressure")


def outcome(preset, sets, seconds):
    """``(fault time [s] or None, the law's last commands [V])``."""
    loop = loop_run(resolve(preset, sets=list(sets)), seconds)
    samples = int(round(seconds / loop.sample_time))
    commands = []
    for k in range(samples):
        rows, fault = loop.advance(k + 1)
        if len(rows):
            commands.append(rows[0][loop.names.index("u")])
        if fault is not None:
            return k * loop.sample_time, commands[-12:]
    return None, commands[-12:]


def sign_changes(u):
    return int(np.sum(np.diff(np.sign(u)) != 0))


def main():
    spec = load_spec(SPEC)
    early = []
    for run in (r for r in spec.runs() if r.controller == "aappc"):
        t, u = outcome(spec.preset, run.sets, 0.025)
        if t is not None and t < 0.02:
            early.append((run, t, u))
    counts = {"lockstep": 0, "ideal valve": 0, "exact nominal": 0}
    for run, t, u in early:
        plant = dict(s.split("=", 1) for s in run.sets)
        exact = tuple(f"ppc_controller/{n}={plant['hydraulic_plant/' + n]}" for n in EXACT)
        held = {}
        for label, extra in (("lockstep", LOCKSTEP), ("ideal valve", IDEAL_VALVE),
                             ("exact nominal", exact)):
            held[label] = outcome(spec.preset, run.sets + extra, 2.0)[0] is None
            counts[label] += held[label]
        v = run.values
        print(f"run {run.run} {run.scenario}: fault at {t * 1e3:.1f} ms, {sign_changes(u)} sign "
              f"changes in the last {len(u)} commands (|u| {abs(u[0]):.2f} -> {abs(u[-1]):.2f} V);"
              f" load {v['load_force']:.0f} N, {v['load_mass']:.0f} kg, valve "
              f"{v['valve_bandwidth']:.0f} Hz; holds 2 s: "
              + ", ".join(f"{k} {'yes' if ok else 'no'}" for k, ok in held.items()))
    print(f"{len(early)} AAPPC runs fault within 20 ms; of them hold 2 s: "
          + ", ".join(f"{k} {n}" for k, n in counts.items()))


if __name__ == "__main__":
    main()
