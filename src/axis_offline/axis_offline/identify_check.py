"""Does identification find an axis it does not know? ``identify.sh check`` draws axes from a
study spec's plant quantities (config/studies/envelope.yaml by default), records the
experiment of each in process (the same core objects as the graph: lockstep timing, or the
realtime timing's command applied one sample late) with a real axis's sensors, fits it with
the drawn values hidden, and compares:

    scripts/identify.sh check [--spec config/studies/envelope.yaml] [--axes 6] [--corners 2]
                              [--timing lockstep|realtime] [--duration 60] [--json FILE]

Main entries: :func:`record`, :func:`check_axis`, :data:`GOALS`. docs/IDENTIFICATION.md,
"Axes it was not told". No rclpy.
"""
from __future__ import annotations

import json
import os
import sys
import time
from typing import Sequence

import numpy as np

from axis_runtime.config import resolve
from .identify_fit import Signals, fit
from .identify_model import FIT_PARAMETERS
from axis_runtime.cli import Parser, real, whole

__all__ = ["SENSORS", "GOALS", "record", "check_axis", "axis_points", "main"]

#: a real axis's sensors: a 1 um encoder, 20 kPa pressure noise, an estimated velocity
SENSORS = ("hydraulic_plant/sensor.position_resolution=1e-6",
           "hydraulic_plant/sensor.pressure_noise_std=2e4",
           "ppc_controller/velocity_source=estimated")
#: largest relative error of an estimate; None: within 20 % or flagged as undetermined
GOALS = {"bulk_modulus": 0.03, "flow_gain": 0.03, "load_mass": 0.05}
LOOSE = 0.20
FIT_GOALS = {"y": 95.0, "P1": 90.0, "P2": 90.0}


def record(config, duration: float) -> Signals:
    """The experiment of ``config`` in process, as the sensors measured it (noise and
    quantisation, a pure function of the sample: what the plant node publishes), with the
    command as the plant applied it (``command_delay`` samples late)."""
    from hydraulic_plant import sensors
    from .simulation import simulate

    run = simulate(config, duration)
    if not run.ok:
        raise RuntimeError(f"the experiment faulted: {run.status}")
    sv = sensors.pack(config.plant)
    n = len(run["t"])
    measure = sensors.measure
    m = np.array([measure(sv, k, run["y"][k], run["v"][k], run["P1"][k], run["P2"][k])
                  for k in range(n)])
    d = int(config.plant.get("command_delay", 0))
    u = np.concatenate([np.zeros(d), run["u"][:n - d]]) if d else run["u"]
    return Signals(float(config.plant["sample_time"]), u, m[:, 0], m[:, 2], m[:, 3],
                   "in-process experiment")


def axis_points(spec_path: str, axes: int, corners: int) -> list[tuple[str, list[str]]]:
    """``(label, plant sets)`` of ``corners`` corners and ``axes`` draws of the spec's global
    quantities that set the plant (the spec's seed)."""
    from .study_spec import load_spec

    spec = load_spec(spec_path)
    scenario = next(iter(spec.scenarios))
    quantities = {q.label: q for q in spec.uncertain.values()
                  if all(node == "hydraulic_plant" for node, _ in q.params)}
    out, seen = [], {"corner": 0, "draw": 0}
    for kind, values in spec.points(scenario):
        want = corners if kind == "corner" else axes if kind == "draw" else 0
        if seen.get(kind, 0) >= want:
            continue
        seen[kind] = seen.get(kind, 0) + 1
        sets = [s for label, x in values.items() if label in quantities
                for s in quantities[label].sets(x)]
        out.append((f"{kind} {seen[kind]}", sets))
    return out


def check_axis(label: str, plant_sets: Sequence[str], timing: str, duration: float,
               seed: int = 1, control_duration: float = 40.0) -> dict:
    """Record, fit (from Table 1, the drawn values hidden) and compare one axis."""
    from .identify_cli import experiment_sets

    sets = list(SENSORS) + [f"hydraulic_plant/sensor.seed={seed}"] + list(plant_sets)
    if timing == "realtime":  # as launch.sh --mode realtime runs it: the law compensates
        sets += ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1"]
    config = resolve(scenario="excitation", controller="pid",
                     sets=experiment_sets("pid", sets))
    data = record(config, duration)
    start = time.perf_counter()
    result = fit(data, resolve().plant)
    seconds = time.perf_counter() - start
    rows = {}
    for q in FIT_PARAMETERS:
        if q.plant not in result.free:
            continue
        true, est = float(config.plant[q.plant]), result.estimate[q.plant]
        err = (est - true) / max(abs(true), 0.1 * q.scale)  # a zero load: against 100 N
        undetermined = q.plant in result.flagged
        goal = GOALS.get(q.plant, LOOSE)
        ok = abs(err) <= goal or (q.plant not in GOALS and undetermined)
        rows[q.plant] = {"true": true, "estimate": est, "error": err, "ok": bool(ok),
                         "undetermined": undetermined,
                         "covered": bool(result.interval[q.plant][0] <= true
                                         <= result.interval[q.plant][1])}
    fit_ok = all(result.validation_fit[c] >= g for c, g in FIT_GOALS.items())
    return {"axis": label, "timing": timing, "sets": list(plant_sets), "seconds": seconds,
            "parameters": rows, "validation_fit": result.validation_fit, "fit_ok": fit_ok,
            "ok": fit_ok and all(r["ok"] for r in rows.values()), "warnings": result.warnings,
            "control": control_gain(result, plant_sets, timing, control_duration)}


def control_gain(result, plant_sets: Sequence[str], timing: str,
                 duration: float = 40.0) -> dict:
    """The paper's two cases on the true axis with AAPPC's nominal model from Table 1 and from
    the identification (its ppc_controller section): steady M_e of each and their ratio."""
    from .batch import run_batch
    from .identify_report import plant_sections

    model = [f"ppc_controller/{n}={v!r}"
             for n, v in plant_sections(result)["ppc_controller"].items()]
    late = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1"] \
        if timing == "realtime" else []
    configs = [resolve(scenario=s, controller="aappc", sets=list(plant_sets) + late + extra)
               for s in ("step", "sine") for extra in ([], model)]
    runs = run_batch(configs, duration)
    out = {}
    for i, s in enumerate(("step", "sine")):
        nominal, identified = runs[2 * i], runs[2 * i + 1]
        m_n, m_i = nominal["metrics"]["max_abs_z1"], identified["metrics"]["max_abs_z1"]
        out[s] = {"nominal": m_n, "identified": m_i, "status": [nominal["status"],
                                                             identified["status"]],
                  "ratio": (m_i / m_n) if m_n and m_i is not None else None}
    return out


def _line(r: dict) -> str:
    cells = " ".join(f"{100 * p['error']:+6.1f}{'?' if p['undetermined'] else ' '}"
                     for p in r["parameters"].values())
    f = r["validation_fit"]
    ratios = " ".join("n/a" if c["ratio"] is None else f"{c['ratio']:.2f}"
                      for c in r["control"].values())
    return (f"{r['axis']:>9} {r['timing']:>8} {cells}  {f['y']:5.1f} {f['P1']:5.1f} "
            f"{f['P2']:5.1f} {r['seconds']:5.1f} {ratios:>9} {'ok' if r['ok'] else 'MISSED'}")


def main(argv=None) -> int:
    import argparse

    parser = Parser(prog="identify.sh check", description=__doc__.split(
        "\n\n")[0])
    parser.add_argument("--spec", default="config/studies/envelope.yaml")
    parser.add_argument("--axes", type=whole, default=6)
    parser.add_argument("--corners", type=whole, default=2)
    parser.add_argument("--timing", choices=("lockstep", "realtime"), action="append")
    parser.add_argument("--duration", type=real, default=60.0)
    parser.add_argument("--json", default=None, metavar="FILE")
    args = parser.parse_args(argv)
    head = " ".join(f"{q.symbol:>7}" for q in FIT_PARAMETERS[:9])
    print(f"{'axis':>9} {'timing':>8} {head}  fit y    P1    P2  fit s  M_e ratio (errors "
          f"in %, ? = flagged; M_e ratio: identified / nominal model, step and sine)", flush=True)
    results = []
    for timing in args.timing or ["lockstep"]:
        for i, (label, sets) in enumerate(axis_points(args.spec, args.axes, args.corners)):
            try:
                r = check_axis(label, sets, timing, args.duration, seed=i + 1)
            except RuntimeError as exc:  # the experiment itself faulted: a row that says so
                results.append({"axis": label, "timing": timing, "sets": list(sets),
                                "ok": False, "error": str(exc), "seconds": 0.0})
                print(f"{label:>9} {timing:>8} {exc}", flush=True)
                _save(args.json, results)
                continue
            results.append(r)
            print(_line(r), flush=True)
            _save(args.json, results)  # after every axis: an interrupted check keeps its rows
    missed = [r for r in results if not r["ok"]]
    print(f"{len(results) - len(missed)} of {len(results)} axes meet every goal; longest fit "
          f"{max(r['seconds'] for r in results):.1f} s", flush=True)
    _save(args.json, results)
    return 0


def _save(path: str | None, results: list[dict]) -> None:
    if path:
        with open(path + ".tmp", "w") as f:
            json.dump(results, f, indent=1)
        os.replace(path + ".tmp", path)


if __name__ == "__main__":
    sys.exit(main())
