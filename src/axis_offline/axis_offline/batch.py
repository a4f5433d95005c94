"""Batch engine: N closed-loop runs advanced together by the compiled loop, one lane each.

Main entry: :func:`run_batch` (one :class:`~axis_runtime.config.RunConfig` per lane; the lanes of
one law in one :func:`axis_offline.closed_loop.run_lanes` call; a faulting lane stops alone).
Each lane is bit for bit its ``simulate.sh`` trajectory; its metrics are accumulated, not
stored: docs/OFFLINE.md, "Offline runs". No rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numba
import numpy as np

from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from hydraulic_plant.sensors import new_lag_states
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator
from ppc_controller.law import FAULT_SIZE, fault_from_record
from ppc_controller.registry import make_law
from ppc_controller.valve_compensation import pack as pack_valve
from ppc_controller.velocity import pack_source
from .closed_loop import (ACC, CONTROLLER_FAULT, OK, PLANT_FAULT, lane_layout, new_accumulator,
                          new_ring, run_lanes, steady_start)
from axis_runtime.config import RunConfig
from ppc_controller.law_dispatch import kernel_code
from .metrics import METRIC_KEYS

__all__ = ["Lane", "prepare", "run_batch", "STATUS_NAMES"]

#: loop status -> the per-run table's ``status``
STATUS_NAMES = {OK: "ok", PLANT_FAULT: "plant_fault", CONTROLLER_FAULT: "controller_fault"}
_I = {name: i for i, name in enumerate(ACC)}


@dataclass
class Lane:
    """One configured run: its core objects (vectors, initial states, fault messages)."""

    config: RunConfig
    plant: HydraulicPlant
    law: object
    reference: ReferenceGenerator
    delay: int

    @property
    def law_class(self) -> type:
        return type(self.law)


def prepare(config: RunConfig) -> Lane:
    """The core objects of one configuration (validated; raises ``ParamError``)."""
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    law = make_law(config.controller)
    reference = ReferenceGenerator(REFERENCE.select(config.reference))
    return Lane(config, plant, law, reference, int(config.plant.get("command_delay", 0)))


def run_batch(configs: Iterable[RunConfig], duration: float, steady_window: float = 10.0,
              threads: int | None = None) -> list[dict]:
    """Run every configuration for ``duration`` [s]; one result dict per configuration, in order.

    Each dict holds ``status`` (``ok``, ``plant_fault``, ``controller_fault``), ``fault_time``
    [s] and ``fault_cause`` (None when ok), ``samples`` computed, ``metrics`` (the keys of
    :data:`axis_offline.metrics.METRIC_KEYS`, as ``simulate.sh`` writes them) and
    ``bound_violations`` (samples with a clamped chi_i; 0 for a law without). ``threads``:
    lanes computed at once (default: numba's, the number of cores).
    """
    lanes = [prepare(c) for c in configs]
    results: list[dict | None] = [None] * len(lanes)
    by_law: dict[type, list[int]] = {}
    for i, lane in enumerate(lanes):
        by_law.setdefault(lane.law_class, []).append(i)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        for law_cls, members in by_law.items():
            group = [lanes[i] for i in members]
            for i, result in zip(members, _run_group(law_cls, group, duration, steady_window)):
                results[i] = result
    finally:
        numba.set_num_threads(previous)
    return results  # type: ignore[return-value]


def _run_group(law_cls: type, lanes: list[Lane], duration: float,
               steady_window: float) -> list[dict]:
    """The lanes of one law in one compiled call."""
    n = len(lanes)
    T = np.array([lane.plant.sample_time for lane in lanes])
    samples = np.array([int(round(duration / t)) for t in T], dtype=np.int64)
    steady = np.array([steady_start(duration, steady_window, t) for t in T], dtype=np.int64)
    PV = np.stack([lane.plant.vector for lane in lanes])
    RV = np.stack([lane.reference.vector for lane in lanes])
    GV = np.stack([lane.law.vector for lane in lanes])
    LS = np.stack([lane.law.state_vector for lane in lanes])
    X = np.stack([lane.plant.axis_state for lane in lanes])  # axis_common.physics.AXIS_STATE
    RING = new_ring([lane.delay for lane in lanes])
    acc, status = new_accumulator(n), np.zeros((n, 4))
    fault = np.zeros((n, FAULT_SIZE))
    PRED = np.stack([lane.law.predictor_vector() for lane in lanes])
    SV = np.stack([lane.plant.sensor_vector for lane in lanes])
    SS = new_lag_states(SV)  # the sensors' lag states, before sample 0
    VS = np.stack([pack_source(lane.config.controller) for lane in lanes])
    CV = np.stack([pack_valve(lane.config.controller) for lane in lanes])
    chi_index, viol_index = lane_layout(law_cls)
    run_lanes(kernel_code(law_cls), PV, SV, RV, GV, LS, X, SS, RING, PRED, VS, CV, samples, T,
              steady, acc, status, fault, chi_index, viol_index, len(law_cls.DIAGNOSTICS))
    return [_result(lanes[i], acc[i], status[i], fault[i], X[i], duration, steady_window,
                    chi_index.size) for i in range(n)]


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _result(lane: Lane, acc, status, fault_record, x, duration: float, window: float,
            ratios: int) -> dict:
    code = int(status[1])
    fault = None
    if code == PLANT_FAULT:
        fault = lane.plant.fault_of(int(status[2]), float(status[3]), tuple(x), math.nan)
    elif code == CONTROLLER_FAULT:
        fault = fault_from_record(lane.law_class, float(status[3]), fault_record)
    text = "ok" if fault is None else str(fault)
    return {"status": STATUS_NAMES[code], "fault_time": None if fault is None else fault.time,
            "fault_cause": None if fault is None else fault.cause,
            "samples": int(status[0]), "bound_violations": int(acc[_I["bound_violations"]]),
            "limit_samples": int(acc[_I["limit_samples"]]),
            "metrics": _metrics(acc, text, None if fault is None else fault.time, duration,
                                window, ratios)}


def _metrics(acc, status: str, fault_time, duration: float, window: float,
             ratios: int) -> dict:
    """The dict of :func:`axis_offline.metrics.compute_metrics` from an accumulator."""
    a = {name: float(acc[i]) for i, name in enumerate(ACC)}
    t0 = max(0.0, duration - window)
    out: dict = {"status": status, "fault_time": fault_time, "samples": int(a["samples"]),
                 "duration": float(duration), "steady_state_window": [t0, float(duration)]}
    ns = a["steady_samples"]
    if ns and status == "ok":
        mu = a["sum_abs_z1"] / ns
        var = a["running_m2_abs_z1"] / ns  # mean((|e| - mu)^2), Welford
        out.update(max_abs_z1=_num(a["max_abs_z1"]), mean_abs_z1=_num(mu),
                   std_abs_z1=_num(math.sqrt(var)), rms_z1=_num(math.sqrt(a["sum_z1_sq"] / ns)),
                   max_abs_u_steady=_num(a["max_abs_u_steady"]),
                   max_abs_du_steady=_num(a["max_abs_du_steady"]) if ns > 1 else 0.0)
    else:
        out.update(max_abs_z1=None, mean_abs_z1=None, std_abs_z1=None, rms_z1=None,
                   max_abs_u_steady=None, max_abs_du_steady=None)
    chi = [a[f"max_abs_chi{i + 1}"] for i in range(ratios)]
    if a["samples"]:
        out["max_abs_u"] = _num(a["max_abs_u"])
        out["u_range"] = _num(a["u_max"] - a["u_min"])
        out["max_abs_chi"] = [_num(c) for c in chi]
        exit_time = a["first_phi1_exit_time"]
        bounded = ratios > 0
        out["bounds_held"] = bool(status == "ok" and all(c < 1.0 for c in chi)) if bounded \
            else None
        out["z1_left_phi1"] = (not math.isnan(exit_time)) if bounded else None
        out["first_phi1_exit_time"] = _num(exit_time) if bounded else None
    else:
        out.update(max_abs_u=None, u_range=None, max_abs_chi=[None] * ratios,
                   bounds_held=False if ratios else None,
                   z1_left_phi1=False if ratios else None, first_phi1_exit_time=None)
    rng, du = out.get("u_range"), out.get("max_abs_du_steady")
    out["du_to_range_steady"] = _num(du / rng) if (rng and du is not None) else None
    return {k: out[k] for k in METRIC_KEYS}
