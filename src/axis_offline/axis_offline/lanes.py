"""The batch engine's lanes: blocks of runs advanced together, the plant and the law in SIMD code.

Main entries: :func:`lane_runs` (which runs go in blocks), :func:`lane_diagnostics`,
:func:`blocks_of`, :func:`advance_blocks` (every block of lanes a given number of samples
further). Per sample: each lane's reference, lane after lane (the scalar kernel); the law
across the lanes (:func:`ppc_controller.aappc_lanes.aappc_lanes`); each lane's fault check,
accumulators and safety guard (the scalar kernels); the plants across the lanes
(:func:`axis_common.physics_lanes.plant_lanes`): the order of
:func:`axis_offline.closed_loop.closed_loop`, so each lane equals its single run bit for bit
(test/test_lanes.py). A run goes in a block when its axis is the paper's ideal one, its law is
AAPPC or AAC and it sees its state as it is and sends the law's command as it is; the batch
engine runs any other one at a time. docs/ARCHITECTURE.md, "Lanes". No rclpy.
"""
from __future__ import annotations

import numpy as np
from numba import prange

from axis_common import jit
from axis_common.physics import GUARD, LIMIT_BASE, PLANT_VECTOR, REAL
from axis_common.physics_lanes import (LANES, PARKED, STATE_ROWS, load_lane, plant_lanes,
                                       store_lane)
from axis_common.stroke import GUARD_VECTOR, guard
from hydraulic_plant.sensors import lag_on, noise_on
from ppc_controller.aappc_kernel import aappc_step
from ppc_controller.aappc_lanes import DIAG_KEPT, aappc_lanes, law_block, load_law, store_law
from ppc_controller.valve_compensation import compensating
from ppc_controller.velocity import estimating
from reference_gen.kernel import reference_eval
from .closed_loop import ACC, CONTROLLER_FAULT, OK, PLANT_FAULT, RING_APPLIED, accumulate

__all__ = ["lane_runs", "lane_diagnostics", "advance_blocks", "blocks_of"]

_NP = len(PLANT_VECTOR)
_GUARD_END = GUARD + len(GUARD_VECTOR)
_HOLD = GUARD + GUARD_VECTOR.index("stroke.limit_action")
_VIOL, _LIMITS = ACC.index("bound_violations"), ACC.index("limit_samples")


def lane_diagnostics(law_cls: type) -> np.ndarray:
    """The positions in ``law_cls.DIAGNOSTICS`` of the diagnostics the law's lane kernel keeps
    (:data:`ppc_controller.aappc_lanes.DIAG_KEPT`) when its kernel is AAPPC's (AAPPC, AAC);
    None for a law without a lane kernel (its runs go one at a time)."""
    if getattr(law_cls.KERNEL, "py_func", None) is not aappc_step.py_func:
        return None
    names = [name for name, _ in law_cls.DIAGNOSTICS]
    return np.array([names.index(name) for name in DIAG_KEPT], dtype=np.int64)


@jit.njit(cache=True, error_model="numpy")
def lane_runs(PV, SV, RING, PRED, VS, CV):
    """Per run (a row of each packed array, as ``axis_offline.batch`` stacks them): whether it
    can go in a block: the paper's ideal axis (every part of the real axis off), no sensor
    model, no command delay or compensation, no velocity estimate, no valve-lag term."""
    out = np.zeros(PV.shape[0], dtype=np.bool_)
    for i in range(PV.shape[0]):
        out[i] = not (PV[i, REAL] != 0.0 or noise_on(SV[i]) or lag_on(SV[i])
                      or RING[i, 1] != 0.0 or PRED[i, 0] != 0.0 or estimating(VS[i])
                      or compensating(CV[i]))
    return out


def blocks_of(members: list[int]) -> np.ndarray:
    """``(blocks, LANES)`` lane indices, ``members`` in order, the last block padded with -1."""
    n = -(-len(members) // LANES)
    slots = np.full(n * LANES, -1, dtype=np.int64)
    slots[:len(members)] = members
    return slots.reshape(n, LANES)


@jit.njit(cache=True, error_model="numpy", parallel=True)
def advance_blocks(SLOTS, block, K, PV, RV, GV, LS, X, RING, DIAG, samples, sample_time,
                   steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index, kept):
    """Every block of run indices in ``SLOTS`` (-1: an empty lane; every run one of
    :func:`lane_runs`, its law AAPPC or AAC), each from its sample ``K[i]`` on, at most
    ``block`` samples; the arguments as ``axis_offline.batch``'s scalar advance takes them,
    ``STATUS[i] = (k_done, status, plant_code, fault_time)``; ``kept``:
    :func:`lane_diagnostics`."""
    for b in prange(SLOTS.shape[0]):
        _advance_plain(SLOTS[b], block, K, PV, RV, GV, LS, X, RING, DIAG, samples, sample_time,
                       steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index, kept)


@jit.njit(cache=True, error_model="numpy")
def _advance_plain(slots, block, K, PV, RV, GV, LS, X, RING, DIAG, samples, sample_time,
                   steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index, kept):
    """One block of :func:`advance_blocks`; its state in and out of the blocks of lanes."""
    P, XB = np.zeros(_NP * LANES), np.zeros(STATE_ROWS * LANES)
    G, S, D, F = law_block()
    CODE, U, TK, TF = np.full(LANES, PARKED), np.zeros(LANES), np.zeros(LANES), np.zeros(LANES)
    R, RD = np.zeros(LANES), np.zeros(LANES)
    LIVE = np.zeros(LANES, dtype=np.bool_)
    loaded = np.zeros(LANES, dtype=np.bool_)
    for l in range(LANES):
        i = slots[l]
        if i >= 0 and K[i] < samples[i] and STATUS[i, 1] == OK:
            load_lane(P, XB, l, PV[i], X[i, 0], X[i, 1], X[i, 2], X[i, 3])
            load_law(G, S, l, GV[i], LS[i])
            CODE[l], loaded[l] = 0.0, True
    shared = _one_reference(slots, loaded, K, RV, sample_time)
    for s in range(block):
        if _references(slots, K, RV, samples, sample_time, STATUS, CODE, LIVE, TK, R, RD,
                       shared) == 0:
            break
        aappc_lanes(G, S, D, F, LIVE, TK, XB, R, RD, U)
        for l in range(LANES):
            if LIVE[l]:
                _commanded(l, slots[l], K, PV, RING, DIAG, ACC_, STATUS, chi_index, viol_index,
                           kept, steady_k0, CODE, XB, D, F, U, TK, R)
        plant_lanes(P, XB, U, TK, CODE, TF)
        _stepped(slots, K, STATUS, CODE, TF)
    for l in range(LANES):
        if loaded[l]:
            i = slots[l]
            store_lane(XB, l, X[i])
            store_law(S, F, l, LS[i], FAULT[i])


@jit.njit(cache=True, error_model="numpy")
def _one_reference(slots, loaded, K, RV, sample_time):
    """Whether the loaded lanes share one reference: the same vector, sample time and sample
    (then they stay at one sample: a lane only ever parks)."""
    first = -1
    for l in range(LANES):
        if not loaded[l]:
            continue
        i = slots[l]
        if first < 0:
            first = i
        elif (K[i] != K[first] or sample_time[i] != sample_time[first]
              or not np.array_equal(RV[i], RV[first])):
            return False
    return True


@jit.njit(cache=True, error_model="numpy")
def _references(slots, K, RV, samples, sample_time, STATUS, CODE, LIVE, TK, R, RD, shared):
    """Each live lane's sample instant and reference (a lane at its last sample parks,
    finished); computed once for the block when ``shared`` (:func:`_one_reference`: the same
    function of the same arguments); the number of lanes live."""
    live = 0
    done = False
    r = r_dot = 0.0
    for l in range(LANES):
        LIVE[l] = False
        if CODE[l] != 0.0:
            continue
        i = slots[l]
        k = K[i]
        if k >= samples[i]:
            CODE[l] = PARKED
            STATUS[i, 0], STATUS[i, 1] = k, OK
            continue
        TK[l] = k * sample_time[i]
        if not (shared and done):
            r, r_dot, _ = reference_eval(RV[i], TK[l])
            done = True
        R[l], RD[l] = r, r_dot
        LIVE[l] = True
        live += 1
    return live


@jit.njit(cache=True, error_model="numpy", inline="always")
def _commanded(l, i, K, PV, RING, DIAG, ACC_, STATUS, chi_index, viol_index, kept, steady_k0,
               CODE, XB, D, F, U, TK, R):
    """Lane ``l`` (run ``i``) after the law: its fault, or its accumulators and the guard (the
    command ``U[l]`` to step the plant with)."""
    k, t = K[i], TK[l]
    if F[l] != 0.0:
        CODE[l] = PARKED
        STATUS[i, 0], STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = k, CONTROLLER_FAULT, 0, t
        return
    diag, acc, pv = DIAG[i], ACC_[i], PV[i]
    for q in range(kept.size):
        diag[kept[q]] = D[q * LANES + l]
    y, v, u = XB[l], XB[LANES + l], U[l]
    accumulate(acc, k, t, y - R[l], u, diag, chi_index, steady_k0[i])
    if viol_index >= 0:
        acc[_VIOL] = diag[viol_index]
    u, limit = guard(pv[GUARD:_GUARD_END], y, v, u)
    RING[i, RING_APPLIED] = 1.0 if limit == 0 else 0.0
    if limit != 0:
        if pv[_HOLD] == 0.0:
            CODE[l] = PARKED
            K[i] = k + 1
            STATUS[i, 0], STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = (
                k + 1, PLANT_FAULT, LIMIT_BASE + limit, t)
            return
        acc[_LIMITS] += 1.0
    U[l] = u


@jit.njit(cache=True, error_model="numpy")
def _stepped(slots, K, STATUS, CODE, TF):
    """After the block's plant step: each stepped lane one sample on, a faulted one parked."""
    for l in range(LANES):
        i = slots[l]
        if i < 0 or CODE[l] == PARKED:
            continue
        K[i] += 1
        STATUS[i, 0] = K[i]
        if CODE[l] != 0.0:
            STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = PLANT_FAULT, CODE[l], TF[l]
            CODE[l] = PARKED
