"""The plant step across lanes: :func:`axis_common.physics.plant_step` for :data:`LANES` runs at
once, in structure-of-arrays blocks that LLVM turns into SIMD code.

Main entries: :data:`LANES`, :func:`new_block` / :func:`load_lane` / :func:`store_lane` (the
block's arrays and the move of one run's state in and out), :func:`plant_lanes` (one sample of
every live lane). A lane equals ``plant_step`` of its run bit for bit: the same right-hand side
(:func:`axis_common.physics.rates`), the same branch-free elementary functions
(:mod:`axis_common.vmath`), the same operations in the same order; every branch of the scalar
step is a select here, and a faulted or parked lane is frozen. Only the paper's ideal axis
(every part of the real axis off); the batch engine runs the others one at a time.
docs/ARCHITECTURE.md, "Lanes". No rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from axis_common.jit import njit
from axis_common.physics import (BAD_INPUT, END_STOP_1, END_STOP_2, NON_FINITE, PLANT_VECTOR,
                                 PROFILE_ORDER, rates)
from axis_common.vmath import vsincos

__all__ = ["LANES", "PARKED", "STATE_ROWS", "new_block", "load_lane", "store_lane",
           "plant_lanes"]

#: lanes per block: a compile-time constant (LLVM then groups the run-time overlap checks of
#: the parameter rows and vectorises the loop; with a run-time width it does not)
LANES = 64
#: a lane's code while it holds no run or has finished (the step leaves it alone)
PARKED = -1.0
#: rows of the state block: y, v, P1, P2; the sine and the cosine of each profile's phase; each
#: profile's values at the start, middle and end of the substep being computed
STATE_ROWS = 4 + 5 * len(PROFILE_ORDER)

_I = {name: i for i, name in enumerate(PLANT_VECTOR)}
(_SUBSTEPS, _H, _KQ, _A, _V01, _V02, _VMIN, _INV_M, _BETA, _PS, _PR, _C1, _C2, _C3) = (
    _I[n] for n in ("integrator_substeps", "substep", "flow_gain", "piston_area",
                    "chamber1_volume", "chamber2_volume", "minimum_chamber_volume",
                    "inverse_mass", "bulk_modulus", "supply_pressure", "return_pressure",
                    "friction_shape_c1", "friction_shape_c2", "friction_shape_c3"))
_P0 = _I[PROFILE_ORDER[0] + ".offset"]
_R0 = _I[PROFILE_ORDER[0] + ".half_substep_cos"]
_NPROF = len(PROFILE_ORDER)
_S0, _C0, _V0 = 4, 4 + _NPROF, 4 + 2 * _NPROF  # rows of the sines, cosines, profile values
_NP = len(PLANT_VECTOR)


def new_block() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P, X, CODE)``: a parameter block ``(len(PLANT_VECTOR) * LANES)``, a state block
    ``(STATE_ROWS * LANES)`` and the lanes' codes, every lane :data:`PARKED`."""
    return (np.zeros(_NP * LANES), np.zeros(STATE_ROWS * LANES),
            np.full(LANES, PARKED))


@njit(cache=True, error_model="numpy")
def load_lane(P, X, lane, pv, y, v, P1, P2):
    """Lane ``lane`` of the blocks gets the packed plant vector ``pv`` and the state."""
    for i in range(_NP):
        P[i * LANES + lane] = pv[i]
    X[lane], X[LANES + lane], X[2 * LANES + lane], X[3 * LANES + lane] = y, v, P1, P2


@njit(cache=True, error_model="numpy")
def store_lane(X, lane, x):
    """The state ``y, v, P1, P2`` of lane ``lane`` into ``x[0:4]``."""
    x[0], x[1], x[2], x[3] = X[lane], X[LANES + lane], X[2 * LANES + lane], X[3 * LANES + lane]


@njit(cache=True, error_model="numpy", inline="always")
def _value(offset, amplitude, s):
    """A profile's value of its phase sine ``s`` (as the scalar step: the offset alone for a
    zero amplitude)."""
    return offset if amplitude == 0.0 else offset + amplitude * s


@njit(cache=True, error_model="numpy", inline="always")
def _turn(s, c, C, S):
    """The phase ``(s, c)`` advanced by the angle whose cosine and sine are ``C``, ``S``."""
    return s * C + c * S, c * C - s * S


@njit(cache=True, error_model="numpy")
def plant_lanes(P, X, U, TK, CODE, TF):
    """One sample ``t_k -> t_k + T`` of every lane with ``CODE == 0``, ``U`` [V] held from
    ``TK`` [s]: the state block ``X`` advanced in place. A lane that faults gets ``CODE`` (as
    :func:`~axis_common.physics.plant_step` returns it) and ``TF`` (the instant), its state
    that of the faulted substep; the others keep ``CODE`` 0. Each loop over the lanes has a
    body of scalars only (an array passed to a function inside it would stop the vectoriser)."""
    L = LANES
    most = 0
    for l in range(L):  # a bad input: the lane stops at t_k, its state untouched
        bad = (CODE[l] == 0.0) & (not math.isfinite(U[l]))
        TF[l] = TK[l] if bad else TF[l]
        CODE[l] = BAD_INPUT if bad else CODE[l]
        most = max(most, int(P[_SUBSTEPS * L + l]) if CODE[l] == 0.0 else 0)
    for i in range(_NPROF):  # the phases at t_k (a zero amplitude: (0, 1), as the scalar step)
        b, s_row, c_row = (_P0 + 4 * i) * L, (_S0 + i) * L, (_C0 + i) * L
        for l in range(L):
            s, c = vsincos(P[b + 2 * L + l] * TK[l] + P[b + 3 * L + l])
            on = P[b + L + l] != 0.0
            X[s_row + l] = s if on else 0.0
            X[c_row + l] = c if on else 1.0
    for j in range(most):
        _profiles(P, X)
        _substep(P, X, U, TK, CODE, TF, j)


@njit(cache=True, error_model="numpy")
def _profiles(P, X):
    """Each profile's values at the start, middle and end of the next substep; its phase
    advanced to the end (by half a substep twice, as the scalar step)."""
    L = LANES
    for i in range(_NPROF):
        b, r, s_row, c_row = (_P0 + 4 * i) * L, (_R0 + 2 * i) * L, (_S0 + i) * L, (_C0 + i) * L
        v_row = (_V0 + 3 * i) * L
        for l in range(L):
            offset, amplitude, C, S = P[b + l], P[b + L + l], P[r + l], P[r + L + l]
            s0, c0 = X[s_row + l], X[c_row + l]
            sm, cm = _turn(s0, c0, C, S)
            s1, c1 = _turn(sm, cm, C, S)
            X[v_row + l] = _value(offset, amplitude, s0)
            X[v_row + L + l] = _value(offset, amplitude, sm)
            X[v_row + 2 * L + l] = _value(offset, amplitude, s1)
            X[s_row + l], X[c_row + l] = s1, c1


@njit(cache=True, error_model="numpy")
def _substep(P, X, U, TK, CODE, TF, j):
    """Substep ``j`` (classic RK4, as the scalar step) of every live lane that has it."""
    L = LANES
    V = _V0 * L
    for l in range(L):
        live = (CODE[l] == 0.0) & (j < P[_SUBSTEPS * L + l])
        h = P[_H * L + l]
        half, sixth = 0.5 * h, h / 6.0
        u = U[l]
        kq_u, pos = P[_KQ * L + l] * u, u >= 0.0
        A, beta, Ps, Pr = P[_A * L + l], P[_BETA * L + l], P[_PS * L + l], P[_PR * L + l]
        c1, c2, c3 = P[_C1 * L + l], P[_C2 * L + l], P[_C3 * L + l]
        im, V01, V02 = P[_INV_M * L + l], P[_V01 * L + l], P[_V02 * L + l]
        y, v, P1, P2 = X[l], X[L + l], X[2 * L + l], X[3 * L + l]
        # profile values (a1, a2, a3, f, Ct, D1, D2) at the start (0), middle (1), end (2)
        a10, a11, a12 = X[V + l], X[V + L + l], X[V + 2 * L + l]
        a20, a21, a22 = X[V + 3 * L + l], X[V + 4 * L + l], X[V + 5 * L + l]
        a30, a31, a32 = X[V + 6 * L + l], X[V + 7 * L + l], X[V + 8 * L + l]
        f0, f1, f2 = X[V + 9 * L + l], X[V + 10 * L + l], X[V + 11 * L + l]
        ct0, ct1, ct2 = X[V + 12 * L + l], X[V + 13 * L + l], X[V + 14 * L + l]
        d10, d11, d12 = X[V + 15 * L + l], X[V + 16 * L + l], X[V + 17 * L + l]
        d20, d21, d22 = X[V + 18 * L + l], X[V + 19 * L + l], X[V + 20 * L + l]
        k1y, k1v, k1a, k1b = rates(A, beta, Ps, Pr, c1, c2, c3, im, V01, V02, y, v, P1, P2,
                                   kq_u, pos, a10, a20, a30, f0, ct0, d10, d20)
        k2y, k2v, k2a, k2b = rates(A, beta, Ps, Pr, c1, c2, c3, im, V01, V02, y + half * k1y,
                                   v + half * k1v, P1 + half * k1a, P2 + half * k1b, kq_u, pos,
                                   a11, a21, a31, f1, ct1, d11, d21)
        k3y, k3v, k3a, k3b = rates(A, beta, Ps, Pr, c1, c2, c3, im, V01, V02, y + half * k2y,
                                   v + half * k2v, P1 + half * k2a, P2 + half * k2b, kq_u, pos,
                                   a11, a21, a31, f1, ct1, d11, d21)
        k4y, k4v, k4a, k4b = rates(A, beta, Ps, Pr, c1, c2, c3, im, V01, V02, y + h * k3y,
                                   v + h * k3v, P1 + h * k3a, P2 + h * k3b, kq_u, pos,
                                   a12, a22, a32, f2, ct2, d12, d22)
        ny = y + sixth * (k1y + 2.0 * (k2y + k3y) + k4y)
        nv = v + sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
        n1 = P1 + sixth * (k1a + 2.0 * (k2a + k3a) + k4a)
        n2 = P2 + sixth * (k1b + 2.0 * (k2b + k3b) + k4b)
        # the scalar step's checks, in its order; NaN compares false, hence "not >"
        vmin = P[_VMIN * L + l]
        finite = (math.isfinite(ny) & math.isfinite(nv) & math.isfinite(n1)
                  & math.isfinite(n2))
        code = (0.0 if V02 - A * ny > vmin else float(END_STOP_2))
        code = code if V01 + A * ny > vmin else float(END_STOP_1)
        code = code if finite else float(NON_FINITE)
        X[l] = ny if live else y
        X[L + l] = nv if live else v
        X[2 * L + l] = n1 if live else P1
        X[3 * L + l] = n2 if live else P2
        stop = live & (code != 0.0)
        CODE[l] = code if stop else CODE[l]
        TF[l] = TK[l] + (j + 1) * h if stop else TF[l]
