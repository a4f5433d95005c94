"""The batch engine's lanes: blocks of runs advanced together, the plant and the law in SIMD code.

Main entries: :func:`lane_runs` and :func:`lane_law` (which runs go in blocks),
:func:`blocks_of`, :func:`advance_blocks` (every block of lanes a given number of samples
further). Per sample: each lane's reference, lane after lane (the scalar kernel); with the
delay compensation the state predicted for ``t_{k+1}``
(:func:`ppc_controller.predictor_lanes.predict_lanes`) and the reference there; the law
across the lanes (:func:`ppc_controller.aappc_lanes.aappc_lanes`); each lane's fault check;
the metrics accumulators across the lanes (the scalar helpers of
:func:`axis_offline.closed_loop.accumulate`); each lane's command delay; the safety guard
across the lanes (:func:`axis_common.stroke.guard_step`); the plants across the lanes
(:func:`axis_common.physics_lanes.plant_lanes`): the order of
:func:`axis_offline.closed_loop.closed_loop`, so each lane equals its single run bit for bit
(test/test_lanes.py). A run goes in a block when its axis is the paper's ideal one, its law is
AAPPC or AAC, it sees its state as it is, sends the law's command as it is and predicts at
most one sample; the batch engine runs any other one at a time. docs/ARCHITECTURE.md,
"Lanes". No rclpy.
"""
from __future__ import annotations

import numpy as np
from numba import prange

from axis_common import jit
from axis_common.physics import GUARD, LIMIT_BASE, PLANT_VECTOR, REAL
from axis_common.physics_lanes import (LANES, PARKED, STATE_ROWS, load_lane, plant_lanes,
                                       store_lane)
from axis_common.stroke import GUARD_VECTOR, guard_step
from hydraulic_plant.sensors import lag_on, noise_on
from ppc_controller.aappc_kernel import aappc_step
from ppc_controller.aappc_lanes import DIAG_KEPT, aappc_lanes, law_block, load_law, store_law
from ppc_controller.predictor import PREDICTOR_VECTOR, sent
from ppc_controller.predictor_lanes import (lane_prediction, load_model, predict_lanes,
                                            predictor_block)
from ppc_controller.valve_compensation import compensating
from ppc_controller.velocity import estimating
from reference_gen.kernel import reference_eval
from .closed_loop import (ACC, CONTROLLER_FAULT, OK, PLANT_FAULT, RING_APPLIED, RING_FIFO,
                          bound_ratio, every_sample, steady_sample)

__all__ = ["lane_runs", "lane_law", "advance_blocks", "blocks_of"]

_NP = len(PLANT_VECTOR)
# the guard's entries in the plant vector (and rows of the block of plant vectors)
(_YMIN, _YMAX, _VMAX, _ABRAKE, _REARM, _REARM_T, _HOLD, _GT, _LATCHED, _QUIET) = range(
    GUARD, GUARD + len(GUARD_VECTOR))  # in stroke.GUARD_VECTOR's order
(_N, _NS, _MAXE, _SUME, _SUME2, _MAXU, _UMAX, _UMIN, _MAXUS, _MAXDU, _LASTU, _CHI, _CHI2,
 _CHI3, _EXIT, _VIOL, _WMEAN, _WM2, _LIMITS) = (ACC.index(n) for n in (
    "samples", "steady_samples", "max_abs_z1", "sum_abs_z1", "sum_z1_sq", "max_abs_u", "u_max",
    "u_min", "max_abs_u_steady", "max_abs_du_steady", "last_u_steady", "max_abs_chi1",
    "max_abs_chi2", "max_abs_chi3", "first_phi1_exit_time", "bound_violations",
    "running_mean_abs_z1", "running_m2_abs_z1", "limit_samples"))
_NA = len(ACC)
_LEAD = PREDICTOR_VECTOR.index("lead")


def lane_law(law_cls: type) -> bool:
    """Whether ``law_cls`` has a lane kernel: AAPPC's kernel (AAPPC, AAC), its bound ratios the
    first of :data:`ppc_controller.aappc_lanes.DIAG_KEPT` (the lanes read them there); a law
    without one has its runs go one at a time."""
    return (getattr(law_cls.KERNEL, "py_func", None) is aappc_step.py_func
            and tuple(law_cls.BOUND_RATIOS) == DIAG_KEPT[:len(law_cls.BOUND_RATIOS)])


@jit.njit(cache=True, error_model="numpy")
def lane_runs(PV, SV, RING, PRED, VS, CV):
    """Per run (a row of each packed array, as ``axis_offline.batch`` stacks them): whether it
    can go in a block: the paper's ideal axis (every part of the real axis off), no sensor
    model, no velocity estimate, no valve-lag term, a delay compensation of at most one
    sample (:func:`ppc_controller.predictor_lanes.lane_prediction`); any command delay."""
    out = np.zeros(PV.shape[0], dtype=np.bool_)
    for i in range(PV.shape[0]):
        out[i] = not (PV[i, REAL] != 0.0 or noise_on(SV[i]) or lag_on(SV[i])
                      or not lane_prediction(PRED[i]) or estimating(VS[i])
                      or compensating(CV[i]))
    return out


def blocks_of(members: list[int]) -> np.ndarray:
    """``(blocks, LANES)`` lane indices, ``members`` in order, the last block padded with -1."""
    n = -(-len(members) // LANES)
    slots = np.full(n * LANES, -1, dtype=np.int64)
    slots[:len(members)] = members
    return slots.reshape(n, LANES)


@jit.njit(cache=True, error_model="numpy", parallel=True)
def advance_blocks(SLOTS, block, K, PV, RV, GV, LS, X, RING, PRED, samples, sample_time,
                   steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index):
    """Every block of run indices in ``SLOTS`` (-1: an empty lane; every run one of
    :func:`lane_runs`, its law AAPPC or AAC), each from its sample ``K[i]`` on, at most
    ``block`` samples; the arguments as ``axis_offline.batch``'s scalar advance takes them,
    ``STATUS[i] = (k_done, status, plant_code, fault_time)``."""
    for b in prange(SLOTS.shape[0]):
        _advance_block(SLOTS[b], block, K, PV, RV, GV, LS, X, RING, PRED, samples,
                       sample_time, steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index)


@jit.njit(cache=True, error_model="numpy")
def _advance_block(slots, block, K, PV, RV, GV, LS, X, RING, PRED, samples, sample_time,
                   steady_k0, ACC_, STATUS, FAULT, chi_index, viol_index):
    """One block of :func:`advance_blocks`; its state in and out of the blocks of lanes."""
    P, XB = np.zeros(_NP * LANES), np.zeros(STATE_ROWS * LANES)
    G, S, D, F = law_block()
    CODE, U, TK, TF = np.full(LANES, PARKED), np.zeros(LANES), np.zeros(LANES), np.zeros(LANES)
    R, RD = np.zeros(LANES), np.zeros(LANES)
    LIMIT = np.zeros(LANES, dtype=np.int64)
    NEXT = np.full((3, LANES), np.nan)  # a compensating lane's last (t_{k+1}, r, r')
    A = np.zeros(_NA * LANES)
    LIVE, STEADY = np.zeros(LANES, dtype=np.bool_), np.zeros(LANES, dtype=np.bool_)
    loaded = np.zeros(LANES, dtype=np.bool_)
    ON, ONL = np.zeros(LANES, dtype=np.bool_), np.zeros(LANES, dtype=np.bool_)
    predictions = predictor_block()
    APPLIED, TL, RL, RDL = np.zeros(LANES), np.zeros(LANES), np.zeros(LANES), np.zeros(LANES)
    for l in range(LANES):
        i = slots[l]
        if i >= 0 and K[i] < samples[i] and STATUS[i, 1] == OK:
            load_lane(P, XB, l, PV[i], X[i, 0], X[i, 1], X[i, 2], X[i, 3])
            load_law(G, S, l, GV[i], LS[i])
            for q in range(_NA):
                A[q * LANES + l] = ACC_[i, q]
            CODE[l], loaded[l] = 0.0, True
            if PRED[i, 0] != 0.0:
                ON[l] = True
                load_model(predictions[0], l, PRED[i])
    SAME = _same_references(slots, loaded, K, RV, sample_time, PRED)
    compensated = np.any(ON)
    for s in range(block):
        if _references(slots, K, RV, samples, sample_time, steady_k0, STATUS, CODE, LIVE,
                       STEADY, TK, R, RD, SAME, NEXT) == 0:
            break
        if compensated:  # the law at t_{k+1} on the state predicted for it
            _lead(slots, K, RV, sample_time, PRED, RING, LIVE, ON, ONL, TK, R, RD, TL, RL, RDL,
                  APPLIED, SAME, NEXT)
            predict_lanes(PRED, slots, ONL, TK, XB, APPLIED, predictions)
            aappc_lanes(G, S, D, F, LIVE, TL, predictions[1], RL, RDL, U)
            for l in range(LANES):
                if ONL[l]:
                    sent(PRED[slots[l]], U[l])
        else:
            aappc_lanes(G, S, D, F, LIVE, TK, XB, R, RD, U)
        _law_faults(slots, K, STATUS, CODE, LIVE, F, TK)
        _accumulated(A, LIVE, STEADY, TK, XB, R, U, D, chi_index.size, viol_index >= 0)
        _delayed(slots, LIVE, RING, U)
        _guards(P, LIVE, XB, U, LIMIT)
        _limits(slots, K, RING, STATUS, CODE, LIVE, P, LIMIT, TK, A)
        plant_lanes(P, XB, U, TK, CODE, TF)
        _stepped(slots, K, STATUS, CODE, TF)
    for l in range(LANES):
        if loaded[l]:
            i = slots[l]
            store_lane(XB, l, X[i])
            store_law(S, F, l, LS[i], FAULT[i])
            PV[i, _LATCHED], PV[i, _QUIET] = P[_LATCHED * LANES + l], P[_QUIET * LANES + l]
            for q in range(_NA):
                ACC_[i, q] = A[q * LANES + l]


@jit.njit(cache=True, error_model="numpy")
def _same_references(slots, loaded, K, RV, sample_time, PRED):
    """Per lane, whether its reference is the lane before's: both loaded with the same
    reference vector, sample time, sample and lead (then they stay at one sample: a lane only
    ever parks), so the same function of the same instant (``axis_offline.batch`` puts such
    runs side by side)."""
    same = np.zeros(LANES, dtype=np.bool_)
    for l in range(1, LANES):
        i, h = slots[l], slots[l - 1]
        same[l] = (loaded[l] and loaded[l - 1] and K[i] == K[h]
                   and sample_time[i] == sample_time[h] and PRED[i, 0] == PRED[h, 0]
                   and PRED[i, _LEAD] == PRED[h, _LEAD] and np.array_equal(RV[i], RV[h]))
    return same


@jit.njit(cache=True, error_model="numpy")
def _references(slots, K, RV, samples, sample_time, steady_k0, STATUS, CODE, LIVE, STEADY,
                TK, R, RD, SAME, NEXT):
    """Each live lane's sample instant, whether it is in the steady window, and its reference
    (a lane at its last sample parks, finished): the lane before's when ``SAME``
    (:func:`_same_references`) and that lane is live, the one computed a sample ago for the
    law when it was of this instant (:func:`_lead`), else computed; the number of lanes
    live."""
    live = 0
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
        STEADY[l] = k >= steady_k0[i]
        if SAME[l] and LIVE[l - 1]:
            R[l], RD[l] = R[l - 1], RD[l - 1]
        elif NEXT[0, l] == TK[l]:
            R[l], RD[l] = NEXT[1, l], NEXT[2, l]
        else:
            R[l], RD[l], _ = reference_eval(RV[i], TK[l])
        LIVE[l] = True
        live += 1
    return live


@jit.njit(cache=True, error_model="numpy")
def _lead(slots, K, RV, sample_time, PRED, RING, LIVE, ON, ONL, TK, R, RD, TL, RL, RDL,
          APPLIED, SAME, NEXT):
    """For a block with compensating lanes: which live lanes compensate (``ONL``), the instant
    their law computes for, ``(k + lead) T``, and its reference (the lane before's when
    ``SAME`` and it compensates too), and their ``command_applied``; the other lanes' law gets
    ``t_k`` and its reference."""
    for l in range(LANES):
        ONL[l] = LIVE[l] & ON[l]
        TL[l], RL[l], RDL[l], APPLIED[l] = TK[l], R[l], RD[l], 1.0
        if not ONL[l]:
            continue
        i = slots[l]
        TL[l] = (K[i] + PRED[i, _LEAD]) * sample_time[i]
        if SAME[l] and ONL[l - 1]:
            RL[l], RDL[l] = RL[l - 1], RDL[l - 1]
        else:
            RL[l], RDL[l], _ = reference_eval(RV[i], TL[l])
        APPLIED[l] = RING[i, RING_APPLIED]
        NEXT[0, l], NEXT[1, l], NEXT[2, l] = TL[l], RL[l], RDL[l]


@jit.njit(cache=True, error_model="numpy")
def _law_faults(slots, K, STATUS, CODE, LIVE, F, TK):
    """A lane whose law faulted stops at its sample (not counted), as the scalar loop."""
    for l in range(LANES):
        if LIVE[l] and F[l] != 0.0:
            i = slots[l]
            CODE[l], LIVE[l] = PARKED, False
            STATUS[i, 0], STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = (
                K[i], CONTROLLER_FAULT, 0, TK[l])


@jit.njit(cache=True, error_model="numpy")
def _accumulated(A, LIVE, STEADY, TK, XB, R, U, D, ratios, violations):
    """Every live lane's sample into its accumulator (the rows of ``A``, :data:`ACC`), with the
    scalar helpers of :func:`axis_offline.closed_loop.accumulate`: the tracking error, the law's
    command ``U``, the first ``ratios`` bound ratios (``D``'s first rows) and, with
    ``violations``, the law's violation count (its fourth row)."""
    L = LANES
    for l in range(L):
        live, steady, u, t = LIVE[l], LIVE[l] & STEADY[l], U[l], TK[l]
        n, maxu, umax, umin = every_sample(A[_N * L + l], A[_MAXU * L + l], A[_UMAX * L + l],
                                           A[_UMIN * L + l], u)
        A[_N * L + l] = n if live else A[_N * L + l]
        A[_MAXU * L + l] = maxu if live else A[_MAXU * L + l]
        A[_UMAX * L + l] = umax if live else A[_UMAX * L + l]
        A[_UMIN * L + l] = umin if live else A[_UMIN * L + l]
        exit0 = A[_EXIT * L + l]
        c1, exit1 = bound_ratio(A[_CHI * L + l], exit0, abs(D[l]), t, True)
        c2, _e = bound_ratio(A[_CHI2 * L + l], exit1, abs(D[L + l]), t, False)
        c3, _e = bound_ratio(A[_CHI3 * L + l], exit1, abs(D[2 * L + l]), t, False)
        A[_CHI * L + l] = c1 if live & (ratios > 0) else A[_CHI * L + l]
        A[_EXIT * L + l] = exit1 if live & (ratios > 0) else exit0
        A[_CHI2 * L + l] = c2 if live & (ratios > 1) else A[_CHI2 * L + l]
        A[_CHI3 * L + l] = c3 if live & (ratios > 2) else A[_CHI3 * L + l]
        A[_VIOL * L + l] = D[3 * L + l] if live & violations else A[_VIOL * L + l]
        ns, maxe, sume, sume2, wmean, wm2, maxus, maxdu, lastu = steady_sample(
            A[_NS * L + l], A[_MAXE * L + l], A[_SUME * L + l], A[_SUME2 * L + l],
            A[_WMEAN * L + l], A[_WM2 * L + l], A[_MAXUS * L + l], A[_MAXDU * L + l],
            A[_LASTU * L + l], XB[l] - R[l], u)
        A[_NS * L + l] = ns if steady else A[_NS * L + l]
        A[_MAXE * L + l] = maxe if steady else A[_MAXE * L + l]
        A[_SUME * L + l] = sume if steady else A[_SUME * L + l]
        A[_SUME2 * L + l] = sume2 if steady else A[_SUME2 * L + l]
        A[_WMEAN * L + l] = wmean if steady else A[_WMEAN * L + l]
        A[_WM2 * L + l] = wm2 if steady else A[_WM2 * L + l]
        A[_MAXUS * L + l] = maxus if steady else A[_MAXUS * L + l]
        A[_MAXDU * L + l] = maxdu if steady else A[_MAXDU * L + l]
        A[_LASTU * L + l] = lastu if steady else A[_LASTU * L + l]


@jit.njit(cache=True, error_model="numpy")
def _delayed(slots, LIVE, RING, U):
    """Each live lane's command delay (its run's FIFO ``RING[i]``,
    :func:`axis_offline.closed_loop.new_ring`): ``U`` becomes the command of sample ``k - d``."""
    for l in range(LANES):
        if not LIVE[l]:
            continue
        i = slots[l]
        d = int(RING[i, 1])
        if d > 0:
            head = int(RING[i, 0])
            U[l], RING[i, RING_FIFO + head] = RING[i, RING_FIFO + head], U[l]
            RING[i, 0] = (head + 1) % d


@jit.njit(cache=True, error_model="numpy")
def _guards(P, LIVE, XB, U, LIMIT):
    """Every live lane's safety guard (:func:`axis_common.stroke.guard_step` on the guard's
    rows of the plant block ``P``, its running state kept there): ``U`` the command to step
    with, ``LIMIT`` the limit found (0: none)."""
    L = LANES
    for l in range(L):
        u, limit, latched, quiet = guard_step(
            P[_YMIN * L + l], P[_YMAX * L + l], P[_VMAX * L + l], P[_ABRAKE * L + l],
            P[_REARM * L + l], P[_REARM_T * L + l], P[_GT * L + l], P[_LATCHED * L + l],
            P[_QUIET * L + l], XB[l], XB[L + l], U[l])
        live = LIVE[l]
        P[_LATCHED * L + l] = latched if live else P[_LATCHED * L + l]
        P[_QUIET * L + l] = quiet if live else P[_QUIET * L + l]
        U[l] = u if live else U[l]
        LIMIT[l] = limit if live else 0


@jit.njit(cache=True, error_model="numpy")
def _limits(slots, K, RING, STATUS, CODE, LIVE, P, LIMIT, TK, A):
    """After the guard: each live lane's ``command_applied``; a lane at a limit stops its run
    (plant code ``LIMIT_BASE + limit``) or, with ``limit_action = hold``, counts the sample
    in ``limit_samples`` and steps with the safe command."""
    for l in range(LANES):
        if not LIVE[l]:
            continue
        i, limit = slots[l], LIMIT[l]
        RING[i, RING_APPLIED] = 1.0 if limit == 0 else 0.0
        if limit == 0:
            continue
        if P[_HOLD * LANES + l] == 0.0:
            k = K[i]
            CODE[l] = PARKED
            K[i] = k + 1
            STATUS[i, 0], STATUS[i, 1], STATUS[i, 2], STATUS[i, 3] = (
                k + 1, PLANT_FAULT, LIMIT_BASE + limit, TK[l])
        else:
            A[_LIMITS * LANES + l] += 1.0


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
