"""Batch engine: N closed-loop runs advanced together by the compiled loop, one lane each.

Main entry: :func:`run_batch` (one :class:`~axis_runtime.config.RunConfig` per lane; the lanes of
one law advanced together, a few at a time, in blocks of samples; a faulting lane stops alone).
Each lane is bit for bit its ``simulate.sh`` trajectory; its metrics are accumulated, not
stored: docs/OFFLINE.md, "Offline runs". Between two blocks (about :data:`BLOCK_S` of wall time)
a Ctrl-C is noticed: :class:`BatchInterrupted` then carries the lanes that finished. No rclpy.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterable

import numba
import numpy as np
from numba import prange

from axis_common import jit

from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from hydraulic_plant.sensors import new_lag_states
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator
from ppc_controller.law import FAULT_SIZE, fault_from_record
from ppc_controller.registry import make_law
from ppc_controller.valve_compensation import pack as pack_valve
from ppc_controller.velocity import pack_source
from .closed_loop import (ACC, CONTROLLER_FAULT, OK, PLANT_FAULT, closed_loop, lane_layout,
                          new_accumulator, new_ring, steady_start)
from axis_runtime.config import RunConfig
from ppc_controller.law_dispatch import kernel_code
from axis_common.physics_lanes import LANES
from .lanes import advance_blocks, blocks_of, lane_law, lane_runs
from .metrics import METRIC_KEYS

__all__ = ["ENGINES", "Lane", "prepare", "run_batch", "STATUS_NAMES", "BatchInterrupted", "BLOCK_S",
           "LANES_PER_THREAD"]

#: loop status -> the per-run table's ``status``
STATUS_NAMES = {OK: "ok", PLANT_FAULT: "plant_fault", CONTROLLER_FAULT: "controller_fault"}
#: the engines of :func:`run_batch`
ENGINES = ("lanes", "scalar")
#: wall time [s] one block of samples aims at: how soon a Ctrl-C is noticed
BLOCK_S = 0.1
#: lanes advanced at once per thread (a lane that finishes makes room for the next)
LANES_PER_THREAD = 2
_FIRST_BLOCK = 2000  # samples per lane in the first block, then sized to BLOCK_S
_I = {name: i for i, name in enumerate(ACC)}


class BatchInterrupted(KeyboardInterrupt):
    """A Ctrl-C (or another stop) during :func:`run_batch`: ``results`` maps the index of every
    configuration whose lane had finished to its result dict."""

    def __init__(self, results: dict[int, dict]) -> None:
        super().__init__(f"{len(results)} lanes finished")
        self.results = results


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


def prepare(config: RunConfig, shared: dict | None = None) -> Lane:
    """The core objects of one configuration (validated; raises ``ParamError``). With
    ``shared`` (a dict kept across calls) a plant, law or reference generator of the same
    values as an earlier configuration's is that object again, not a new one: the batch
    engine only reads them (it copies their vectors and states), and a tuning batch has many
    runs with one axis or one candidate's law."""
    cache = {} if shared is None else shared
    plant = _once(cache, "plant", config.plant,
                  lambda: HydraulicPlant(PLANT_CORE.select(config.plant)))
    law = _once(cache, "controller", config.controller, lambda: make_law(config.controller))
    reference = _once(cache, "reference", config.reference,
                      lambda: ReferenceGenerator(REFERENCE.select(config.reference)))
    return Lane(config, plant, law, reference, int(config.plant.get("command_delay", 0)))


def _once(cache: dict, section: str, values: dict, make):
    """``make()``, or the object it made for the same ``values`` before (their repr: exact for
    floats, and 0.0 and -0.0 differ)."""
    key = (section, repr(sorted(values.items())))
    if key not in cache:
        cache[key] = make()
    return cache[key]


def run_batch(configs: Iterable[RunConfig], duration: float, steady_window: float = 10.0,
              threads: int | None = None, engine: str = "lanes") -> list[dict]:
    """Run every configuration for ``duration`` [s]; one result dict per configuration, in order.

    Each dict holds ``status`` (``ok``, ``plant_fault``, ``controller_fault``), ``fault_time``
    [s] and ``fault_cause`` (None when ok), ``samples`` computed, ``metrics`` (the keys of
    :data:`axis_offline.metrics.METRIC_KEYS`, as ``simulate.sh`` writes them) and
    ``bound_violations`` (samples with a clamped chi_i; 0 for a law without). ``threads``:
    lanes computed at once (default: numba's, the number of cores). ``engine``: ``lanes``
    (the runs :mod:`axis_offline.lanes` takes in SIMD blocks, the others one at a time) or
    ``scalar`` (every run one at a time); the same results bit for bit. A KeyboardInterrupt
    between two blocks becomes :class:`BatchInterrupted` with the finished lanes' results.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, not {engine!r}")
    shared: dict = {}
    lanes = [prepare(c, shared) for c in configs]
    results: dict[int, dict] = {}
    by_law: dict[type, list[int]] = {}
    for i, lane in enumerate(lanes):
        by_law.setdefault(lane.law_class, []).append(i)
    previous = numba.get_num_threads()
    try:
        if threads is not None:
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        width = LANES_PER_THREAD * numba.get_num_threads()
        for law_cls, members in by_law.items():
            group = _Group(law_cls, [lanes[i] for i in members], duration, steady_window)
            try:
                group.run(width, engine)
            finally:
                results.update({members[j]: r for j, r in group.finished().items()})
    except KeyboardInterrupt as exc:
        raise BatchInterrupted(results) from exc
    finally:
        numba.set_num_threads(previous)
    return [results[i] for i in range(len(lanes))]


@jit.njit(cache=True, error_model="numpy", parallel=True)
def _advance(law_code, active, block, K, PV, SV, RV, GV, LS, X, SS, RING, PRED, VS, CV, DIAG,
             samples, sample_time, steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index):
    """Lanes ``active``: each from its sample ``K[i]`` on, at most ``block`` samples
    (:func:`~axis_offline.closed_loop.closed_loop`, nothing recorded); ``K`` advanced.
    ``STATUS[i] = (k_done, status, plant_code, fault_time)``."""
    for j in prange(active.size):
        i = active[j]
        k0 = K[i]
        k1 = min(k0 + block, samples[i])
        rows = np.zeros((0, 8 + DIAG.shape[1]))
        done, status, code, tf = closed_loop(
            law_code, PV[i], SV[i], RV[i], GV[i], LS[i], X[i], SS[i], RING[i], PRED[i], VS[i],
            CV[i], k0, k1, sample_time[i], rows, DIAG[i], FAULT[i], ACC_[i], chi_index,
            viol_index, steady_k0[i])
        K[i] = k0 + done
        STATUS[i, 0], STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = k0 + done, status, code, tf


class _Group:
    """The lanes of one law: their packed vectors and states, advanced block by block."""

    def __init__(self, law_cls: type, lanes: list[Lane], duration: float,
                 steady_window: float) -> None:
        self.law_cls, self.lanes = law_cls, lanes
        self.duration, self.window = duration, steady_window
        n = len(lanes)
        T = np.array([lane.plant.sample_time for lane in lanes])
        self.T = T
        self.samples = np.array([int(round(duration / t)) for t in T], dtype=np.int64)
        self.steady = np.array([steady_start(duration, steady_window, t) for t in T],
                               dtype=np.int64)
        self.PV = np.stack([lane.plant.vector for lane in lanes])
        self.RV = np.stack([lane.reference.vector for lane in lanes])
        self.GV = np.stack([lane.law.vector for lane in lanes])
        self.LS = np.stack([lane.law.state_vector for lane in lanes])
        self.X = np.stack([lane.plant.axis_state for lane in lanes])  # physics.AXIS_STATE
        self.RING = new_ring([lane.delay for lane in lanes])
        self.acc, self.status = new_accumulator(n), np.zeros((n, 4))
        self.fault = np.zeros((n, FAULT_SIZE))
        self.PRED = _per_law(lanes, lambda lane: lane.law.predictor_vector())
        self.SV = np.stack([lane.plant.sensor_vector for lane in lanes])
        self.SS = new_lag_states(self.SV)  # the sensors' lag states, before sample 0
        self.VS = _per_law(lanes, lambda lane: pack_source(lane.config.controller))
        self.CV = _per_law(lanes, lambda lane: pack_valve(lane.config.controller))
        self.DIAG = np.zeros((n, len(law_cls.DIAGNOSTICS)))
        self.K = np.zeros(n, dtype=np.int64)
        self.layout = lane_layout(law_cls)
        self.code = kernel_code(law_cls)
        self.lane_law = lane_law(law_cls)

    def done(self, i: int) -> bool:
        return self.K[i] >= self.samples[i] or int(self.status[i, 1]) != OK

    def run(self, width: int, engine: str = "lanes") -> None:
        """Advance every lane to its end: with ``engine`` ``lanes`` the runs of
        :func:`~axis_offline.lanes.lane_runs` (a law with a lane kernel) in blocks of SIMD
        lanes, the others ``width`` at a time."""
        simd = []
        if engine == "lanes" and self.lane_law:
            ok = lane_runs(self.PV, self.SV, self.RING, self.PRED, self.VS, self.CV)
            simd = [i for i in range(len(self.lanes)) if ok[i]]
        self._run_blocks(simd, numba.get_num_threads())
        chosen = set(simd)
        self._run_scalar([i for i in range(len(self.lanes)) if i not in chosen], width)

    def _run_blocks(self, members: list[int], blocks: int) -> None:
        """``members`` in SIMD blocks, ``blocks`` at a time (one per thread), a lane that
        finishes making room for the next run (so runs finish a block at a time, not all at
        the end; a Ctrl-C keeps them)."""
        block = _FIRST_BLOCK // 10
        chi_index, viol_index = self.layout
        # side by side: the runs that predict (a block with one does it for every lane) and
        # those of one reference (the lanes share its evaluation)
        members = sorted(members, key=lambda i: (self.PRED[i, 0], self.T[i],
                                                 self.RV[i].tobytes()))
        waiting = [i for i in members if not self.done(i)][::-1]
        active: list[int] = []
        while waiting or active:
            while waiting and len(active) < blocks * LANES:
                active.append(waiting.pop())
            start = time.perf_counter()
            advance_blocks(blocks_of(active), block, self.K, self.PV, self.RV, self.GV, self.LS,
                           self.X, self.RING, self.PRED, self.samples, self.T, self.steady,
                           self.acc, self.status, self.fault, chi_index, viol_index)
            spent = time.perf_counter() - start
            block = int(min(max(block * BLOCK_S / max(spent, 1e-6), 10), 4 * block, 10**7))
            active = [i for i in active if not self.done(i)]

    def _run_scalar(self, members: list[int], width: int) -> None:
        waiting = [i for i in members if not self.done(i)][::-1]
        active: list[int] = []
        block = _FIRST_BLOCK
        chi_index, viol_index = self.layout
        while waiting or active:
            while waiting and len(active) < width:
                active.append(waiting.pop())
            start = time.perf_counter()
            _advance(self.code, np.array(active, dtype=np.int64), block, self.K, self.PV,
                     self.SV, self.RV, self.GV, self.LS, self.X, self.SS, self.RING, self.PRED,
                     self.VS, self.CV, self.DIAG, self.samples, self.T, self.steady, self.acc,
                     self.status, self.fault, chi_index, viol_index)
            spent = time.perf_counter() - start
            block = int(min(max(block * BLOCK_S / max(spent, 1e-6), 100), 4 * block, 10**7))
            active = [i for i in active if not self.done(i)]

    def finished(self) -> dict[int, dict]:
        """Result dict of every lane that has finished, by its index in the group."""
        ratios = self.layout[0].size
        return {i: _result(self.lanes[i], self.acc[i], self.status[i], self.fault[i], self.X[i],
                           self.duration, self.window, ratios)
                for i in range(len(self.lanes)) if self.done(i)}


def _per_law(lanes: list[Lane], vector) -> np.ndarray:
    """``vector(lane)`` of every lane stacked (a copy per lane), computed once per law object
    (lanes of equal controller values share one: :func:`prepare`)."""
    made: dict[int, np.ndarray] = {}
    for lane in lanes:
        if id(lane.law) not in made:
            made[id(lane.law)] = vector(lane)
    return np.stack([made[id(lane.law)] for lane in lanes])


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
