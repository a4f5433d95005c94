"""AAPPC and AAC across lanes: :func:`ppc_controller.aappc_kernel.aappc_step` for
:data:`axis_common.physics_lanes.LANES` runs at once, on structure-of-arrays blocks.

Main entries: :func:`law_block` (the blocks of a lane set), :func:`load_law` /
:func:`store_law` (one run's vectors in and out), :func:`aappc_lanes` (one sample of every
live lane). The same scalar helpers as the scalar kernel (:func:`transformed`,
:func:`command_filter`, :func:`robust_term`), the same operations in the same order, every
branch a select: each lane's command, diagnostics and fault record equal the scalar kernel's bit
for bit (test/test_lanes.py); of the diagnostics only :data:`DIAG_KEPT`. After a fault the
lane's state is left as it stands (the run has ended; the scalar kernel's partial updates
before its early return are not reproduced).
docs/ARCHITECTURE.md, "Lanes". No rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from axis_common.jit import njit
from axis_common.physics_lanes import LANES
from axis_common.vmath import vexp, vtanh
from .aappc_kernel import (AAPPC_TABLE, FAULT_SIZE, GAINS, KERNEL_ENTRIES, STATE, THETA_MAX_AT,
                           THETA_MIN_AT, command_filter, robust_term, transformed)

__all__ = ["law_block", "load_law", "store_law", "aappc_lanes", "DIAG_KEPT"]

#: the diagnostics a lane keeps (the batch engine's accumulators need no others): the scalar
#: kernel's chi1, chi2, chi3 and bound_violations
DIAG_KEPT = ("chi1", "chi2", "chi3", "bound_violations")
DIAG_SIZE = len(DIAG_KEPT)
_NG, _NS = len(GAINS), len(STATE)
(_PRESCRIBED, _SCALE_Z, _USE_EPS, _CLAMP, _MINUS_C, _TH4_STATE, _IMPLICIT, _D1, _D2, _D3, _F1,
 _F2, _F3, _CD1, _CD2, _CD3, _WK1, _WK2, _WK3, _HN, _HO, _M, _AREA, _FG1, _FR1, _FG2, _FR2,
 _C1, _C2, _C3, _RG2, _RG3, _V01, _V02, _BA2, _BETA, _PS, _PR, _KABM, _LIM, _LEAK, _TG1, _TG2,
 _TG3, _TG4, _TG5, _TG6, _TS) = AAPPC_TABLE.index(*KERNEL_ENTRIES)
_TMIN, _TMAX = THETA_MIN_AT, THETA_MAX_AT
_A1F, _A2F, _E1P, _E2P, _STARTED, _VIOL, _COUNTED = (STATE.index(n) for n in (
    "alpha1f", "alpha2f", "eps1_prev", "eps2_prev", "started", "bound_violations",
    "counted_at"))


@njit(cache=True, error_model="numpy")
def law_block():
    """``(G, S, D, F)``: gains, state, diagnostics and fault blocks of :data:`LANES` lanes."""
    return (np.zeros(_NG * LANES), np.zeros(_NS * LANES), np.zeros(DIAG_SIZE * LANES),
            np.zeros(FAULT_SIZE * LANES))


@njit(cache=True, error_model="numpy")
def load_law(G, S, lane, g, s):
    """Lane ``lane`` gets the gains vector ``g`` and the state ``s``."""
    for i in range(_NG):
        G[i * LANES + lane] = g[i]
    for i in range(_NS):
        S[i * LANES + lane] = s[i]


@njit(cache=True, error_model="numpy")
def store_law(S, F, lane, s, fault):
    """Lane ``lane``'s state and fault record into ``s`` and ``fault``."""
    for i in range(_NS):
        s[i] = S[i * LANES + lane]
    for i in range(FAULT_SIZE):
        fault[i] = F[i * LANES + lane]


@njit(cache=True, error_model="numpy", inline="always")
def _first(fault_so_far, status):
    """A bound's status 1 or 2 is a fault unless an earlier stage faulted already."""
    return (not fault_so_far) & ((status == 1) | (status == 2))


@njit(cache=True, error_model="numpy")
def aappc_lanes(G, S, D, F, LIVE, T, X, R, RD, U):
    """Valve commands ``U`` [V] of every lane with ``LIVE`` at its time ``T`` [s], state rows
    ``X`` (y, v, P1, P2: the first rows of the plant's state block) and reference ``R``, ``RD``
    (the kernel does not use r''): as :func:`~ppc_controller.aappc_kernel.aappc_step`, the
    diagnostics :data:`DIAG_KEPT` in ``D``; a fault: ``U`` NaN and the lane's record in ``F``
    (``F[l] != 0``)."""
    L = LANES
    for l in range(L):
        live = LIVE[l]
        t, y, v, p1, p2 = T[l], X[l], X[L + l], X[2 * L + l], X[3 * L + l]
        r, r_dot = R[l], RD[l]
        m = G[_M * L + l]
        scale_z, use_eps = G[_SCALE_Z * L + l] != 0.0, G[_USE_EPS * L + l] != 0.0
        started = S[_STARTED * L + l] != 0.0
        prescribed, clamp = G[_PRESCRIBED * L + l] != 0.0, G[_CLAMP * L + l] != 0.0
        implicit, ts = G[_IMPLICIT * L + l] != 0.0, G[_TS * L + l]
        e = vexp(G[_MINUS_C * L + l] * t)
        phi1 = G[_D1 * L + l] * e + G[_F1 * L + l]
        phi2 = G[_D2 * L + l] * e + G[_F2 * L + l]
        phi3 = G[_D3 * L + l] * e + G[_F3 * L + l]
        h = G[_HN * L + l] / (t * t + G[_HO * L + l])
        area = G[_AREA * L + l]
        zeta3 = area * (p1 - p2) / m
        z1 = y - r
        x1, b1, bound1, bound1_dot, st1 = transformed(prescribed, clamp, z1, phi1,
                                                      G[_CD1 * L + l] * e)
        scale1 = bound1 if scale_z else 1.0
        alpha1 = r_dot + x1 * bound1_dot - G[_WK1 * L + l] * b1 * x1 * scale1
        alpha1, eps1, da1f, a1f = command_filter(
            implicit, ts, alpha1, S[_E1P * L + l] if use_eps else 0.0, started,
            S[_A1F * L + l], G[_FG1 * L + l], G[_FR1 * L + l], h)
        z2 = v - a1f
        x2, b2, bound2, bound2_dot, st2 = transformed(prescribed, clamp, z2, phi2,
                                                      G[_CD2 * L + l] * e)
        h11 = v / m
        h12 = vtanh(G[_C1 * L + l] * v) / m
        h13 = (vtanh(G[_C2 * L + l] * v) - vtanh(G[_C3 * L + l] * v)) / m
        th1, th2, th3 = S[l], S[L + l], S[2 * L + l]
        th4_start = min(max(zeta3 - (th1 * h11 + th2 * h12 + th3 * h13),
                            G[(_TMIN + 3) * L + l]), G[(_TMAX + 3) * L + l])
        first = (not started) & (G[_TH4_STATE * L + l] != 0.0)
        th4 = th4_start if first else S[3 * L + l]
        th5, th6 = S[4 * L + l], S[5 * L + l]
        th_h1 = th1 * h11 + th2 * h12 + th3 * h13 + th4
        alpha2s = robust_term(x2, G[_RG2 * L + l], bound2, b2, h)
        scale2 = bound2 if scale_z else 1.0
        alpha2 = (th_h1 + da1f + x2 * bound2_dot - G[_WK2 * L + l] * b2 * x2 * scale2
                  - bound2 * bound2 * x1 * b2 / (bound1 * b1) + alpha2s)
        alpha2, eps2, da2f, a2f = command_filter(
            implicit, ts, alpha2, S[_E2P * L + l] if use_eps else 0.0, started,
            S[_A2F * L + l], G[_FG2 * L + l], G[_FR2 * L + l], h)
        z3 = zeta3 - a2f
        x3, b3, bound3, bound3_dot, st3 = transformed(prescribed, clamp, z3, phi3,
                                                      G[_CD3 * L + l] * e)
        vol1 = G[_V01 * L + l] + area * y
        vol2 = G[_V02 * L + l] - area * y
        inv_v = 1.0 / vol1 + 1.0 / vol2
        g2 = G[_BA2 * L + l] * inv_v * v / m
        g3 = G[_BETA * L + l] * inv_v * zeta3
        th_h2 = th5 * g3 + th6
        u_s = robust_term(x3, G[_RG3 * L + l], bound3, b3, h)
        scale3 = bound3 if scale_z else 1.0
        num = (g2 + th_h2 + da2f + x3 * bound3_dot - G[_WK3 * L + l] * b3 * x3 * scale3 + u_s
               - bound3 * bound3 * x2 * b3 / (bound2 * b2))
        Ps, Pr = G[_PS * L + l], G[_PR * L + l]
        pos = num >= 0.0
        S1 = math.sqrt(abs(Ps - p1) if pos else abs(p1 - Pr))
        S2 = math.sqrt(abs(p2 - Pr) if pos else abs(Ps - p2))
        g1 = G[_KABM * L + l] * (S1 / vol1 + S2 / vol2)
        u = num / g1
        lim = G[_LIM * L + l]
        u_applied = lim if u > lim else (-lim if u < -lim else u)
        # the scalar kernel's early returns, in its order: the first bound fault, then a
        # non-finite command
        f1 = _first(False, st1)
        f2 = _first(f1, st2)
        f3 = _first(f1 | f2, st3)
        bounded = f1 | f2 | f3
        nonfinite = (not bounded) & (not (math.isfinite(u) & math.isfinite(alpha2)
                                          & math.isfinite(da2f)))
        fault = bounded | nonfinite
        index = 1.0 if f1 else (2.0 if f2 else 3.0)
        status = float(st1 if f1 else (st2 if f2 else st3))
        chi = x1 if f1 else (x2 if f2 else x3)
        zf = z1 if f1 else (z2 if f2 else z3)
        phif = phi1 if f1 else (phi2 if f2 else phi3)
        F[l] = (status if bounded else 2.0) if (live & fault) else (0.0 if live else F[l])
        F[L + l] = (index if bounded else 0.0) if (live & fault) else F[L + l]
        F[2 * L + l] = (chi if bounded else u) if (live & fault) else F[2 * L + l]
        F[3 * L + l] = (zf if bounded else alpha2) if (live & fault) else F[3 * L + l]
        F[4 * L + l] = (phif if bounded else g1) if (live & fault) else F[4 * L + l]
        U[l] = math.nan if fault else u_applied
        # a clamped chi_i of a stage reached, counted once per instant
        clamped = (st1 == 3) | ((not f1) & (st2 == 3)) | ((not (f1 | f2)) & (st3 == 3))
        count = live & clamped & (S[_COUNTED * L + l] != t)
        S[_COUNTED * L + l] = t if count else S[_COUNTED * L + l]
        viol = S[_VIOL * L + l] + 1.0 if count else S[_VIOL * L + l]
        S[_VIOL * L + l] = viol
        ok = live & (not fault)
        D[l] = z1 / phi1 if ok else D[l]
        D[L + l] = z2 / phi2 if ok else D[L + l]
        D[2 * L + l] = z3 / phi3 if ok else D[2 * L + l]
        D[3 * L + l] = viol if ok else D[3 * L + l]
        w2 = x2 / (bound2 * b2)
        w3 = x3 / (bound3 * b3)
        leak = G[_LEAK * L + l] * h
        n1 = min(max(th1 - G[_TG1 * L + l] * (h11 * w2 + leak * th1), G[_TMIN * L + l]),
                 G[_TMAX * L + l])
        n2 = min(max(th2 - G[_TG2 * L + l] * (h12 * w2 + leak * th2),
                     G[(_TMIN + 1) * L + l]), G[(_TMAX + 1) * L + l])
        n3 = min(max(th3 - G[_TG3 * L + l] * (h13 * w2 + leak * th3),
                     G[(_TMIN + 2) * L + l]), G[(_TMAX + 2) * L + l])
        n4 = min(max(th4 - G[_TG4 * L + l] * (w2 + leak * th4), G[(_TMIN + 3) * L + l]),
                 G[(_TMAX + 3) * L + l])
        n5 = min(max(th5 - G[_TG5 * L + l] * (g3 * w3 + leak * th5),
                     G[(_TMIN + 4) * L + l]), G[(_TMAX + 4) * L + l])
        n6 = min(max(th6 - G[_TG6 * L + l] * (w3 + leak * th6), G[(_TMIN + 5) * L + l]),
                 G[(_TMAX + 5) * L + l])
        S[l] = n1 if ok else th1
        S[L + l] = n2 if ok else th2
        S[2 * L + l] = n3 if ok else th3
        S[3 * L + l] = n4 if ok else S[3 * L + l]
        S[4 * L + l] = n5 if ok else th5
        S[5 * L + l] = n6 if ok else th6
        S[_A1F * L + l] = ((a1f if implicit else a1f + ts * da1f) if ok
                           else S[_A1F * L + l])
        S[_A2F * L + l] = ((a2f if implicit else a2f + ts * da2f) if ok
                           else S[_A2F * L + l])
        S[_E1P * L + l] = eps1 if ok else S[_E1P * L + l]
        S[_E2P * L + l] = eps2 if ok else S[_E2P * L + l]
        S[_STARTED * L + l] = 1.0 if ok else S[_STARTED * L + l]
