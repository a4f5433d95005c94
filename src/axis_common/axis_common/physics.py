"""The compiled step of the plant: Eqs. (1)-(4) with RK4, on a packed parameter vector.

Main entries: :func:`pack` (:data:`PLANT_VECTOR` of a validated value set), :func:`plant_step`
(one sample: a status code such as :data:`OK`, the instant and the state). The one implementation
of the plant's arithmetic, shared by the plant and the controller's predictor:
docs/ARCHITECTURE.md, "The physics kernel"; the model: docs/MODEL.md. No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit

__all__ = ["PLANT_VECTOR", "PROFILE_ORDER", "pack", "plant_step", "profile_values", "derivatives",
           "true_theta", "true_theta_rows", "OK", "BAD_INPUT", "END_STOP_1", "END_STOP_2", "NON_FINITE"]

#: Order of the profile values inside the plant: a1, a2, a3, f, Ct, Delta1, Delta2.
PROFILE_ORDER = ("viscous_friction", "coulomb_friction", "stribeck_friction", "load_force",
                 "internal_leakage", "flow_disturbance_1", "flow_disturbance_2")
_PROFILE_FIELDS = ("offset", "amplitude", "angular_frequency", "phase")

#: The packed parameter vector: scalar parameters, then 4 values per profile of
#: :data:`PROFILE_ORDER`. ``inverse_mass`` and ``substep`` are derived (1/m, T/substeps).
PLANT_VECTOR = ("sample_time", "integrator_substeps", "substep", "flow_gain", "piston_area",
                "chamber1_volume", "chamber2_volume", "minimum_chamber_volume", "inverse_mass",
                "load_mass", "bulk_modulus", "supply_pressure", "return_pressure",
                "friction_shape_c1", "friction_shape_c2", "friction_shape_c3") + tuple(
    f"{name}.{field}" for name in PROFILE_ORDER for field in _PROFILE_FIELDS)
# positions in the vector (module constants: compiled in as literals)
_T, _SUBSTEPS, _H, _KQ, _A, _V01, _V02, _VMIN, _INV_M, _M, _BETA, _PS, _PR, _C1, _C2, _C3 = (
    PLANT_VECTOR.index(n) for n in PLANT_VECTOR[:16])
_P0 = PLANT_VECTOR.index("viscous_friction.offset")  # first profile entry

OK, BAD_INPUT, END_STOP_1, END_STOP_2, NON_FINITE = 0, 1, 2, 3, 4


def pack(params: Mapping[str, object]) -> np.ndarray:
    """The :data:`PLANT_VECTOR` of a validated plant value set."""
    derived = {"substep": float(params["sample_time"]) / int(params["integrator_substeps"]),
               "inverse_mass": 1.0 / float(params["load_mass"])}
    return np.array([derived[n] if n in derived else float(params[n]) for n in PLANT_VECTOR],
                    dtype=np.float64)


@njit(cache=True, error_model="numpy", inline="always")
def _sine(p, i, t, j, s_j):
    """``sin(w t + phase)`` of the profile at ``p[i:i+4]``; if the profile at ``j`` has the
    same ``w`` and phase and computed its sine ``s_j`` (non-zero amplitude), that value (the
    same arguments of the same function)."""
    if p[j + 1] != 0.0 and p[i + 2] == p[j + 2] and p[i + 3] == p[j + 3]:
        return s_j
    return math.sin(p[i + 2] * t + p[i + 3])


@njit(cache=True, error_model="numpy", inline="always")
def _value(p, i, s):
    """``offset + amplitude * s``; a zero amplitude gives ``offset`` (exactly the same for a
    finite ``s``), so no sine is needed for a constant profile."""
    amplitude = p[i + 1]
    return p[i] if amplitude == 0.0 else p[i] + amplitude * s


@njit(cache=True, error_model="numpy")
def profile_values(p, t):
    """``(a1, a2, a3, f, Ct, Delta1, Delta2)`` at ``t`` [s]: ``offset + amplitude sin(w t +
    phase)`` each. A sine is computed once per distinct ``(w, phase)`` among neighbours (the
    Table 1 profiles share three frequencies) and not at all for zero amplitudes."""
    i1, i2, i3, i4, i5, i6, i7 = _P0, _P0 + 4, _P0 + 8, _P0 + 12, _P0 + 16, _P0 + 20, _P0 + 24
    s1 = math.sin(p[i1 + 2] * t + p[i1 + 3]) if p[i1 + 1] != 0.0 else 0.0
    s2 = _sine(p, i2, t, i1, s1) if p[i2 + 1] != 0.0 else 0.0
    s3 = _sine(p, i3, t, i2, s2) if p[i3 + 1] != 0.0 else 0.0
    s4 = _sine(p, i4, t, i3, s3) if p[i4 + 1] != 0.0 else 0.0
    s5 = _sine(p, i5, t, i1, s1) if p[i5 + 1] != 0.0 else 0.0
    s6 = _sine(p, i6, t, i5, s5) if p[i6 + 1] != 0.0 else 0.0
    s7 = _sine(p, i7, t, i6, s6) if p[i7 + 1] != 0.0 else 0.0
    return (_value(p, i1, s1), _value(p, i2, s2), _value(p, i3, s3), _value(p, i4, s4),
            _value(p, i5, s5), _value(p, i6, s6), _value(p, i7, s7))


@njit(cache=True, error_model="numpy", inline="always")
def _rhs(p, y, v, P1, P2, kq_u, u_nonneg, prof):
    """``(y', v', P1', P2')`` of Eqs. (1)-(3); ``kq_u = k_q u``, ``u_nonneg = u >= 0``."""
    a1, a2, a3, f, Ct, D1, D2 = prof
    A, beta = p[_A], p[_BETA]
    Ps, Pr = p[_PS], p[_PR]
    dP = P1 - P2
    # Eq. (1): load dynamics
    dv = (A * dP - a1 * v - a2 * math.tanh(p[_C1] * v)
          - a3 * (math.tanh(p[_C2] * v) - math.tanh(p[_C3] * v)) + f) * p[_INV_M]
    # Eqs. (3)-(4): valve flows, branch fixed by sg(u) over the sample
    if u_nonneg:
        q1 = kq_u * math.sqrt(abs(Ps - P1))
        q2 = kq_u * math.sqrt(abs(P2 - Pr))
    else:
        q1 = kq_u * math.sqrt(abs(P1 - Pr))
        q2 = kq_u * math.sqrt(abs(Ps - P2))
    # Eq. (2): chamber pressures; -Ct (P2 - P1) == +Ct (P1 - P2) exactly in IEEE arithmetic
    Av = A * v
    leak = Ct * dP
    dP1 = beta * (-Av - leak + D1 + q1) / (p[_V01] + A * y)
    dP2 = beta * (Av + leak + D2 - q2) / (p[_V02] - A * y)
    return v, dv, dP1, dP2


@njit(cache=True, error_model="numpy")
def plant_step(p, y, v, P1, P2, u, tk):
    """One sample ``t_k -> t_k + T`` with ``u`` [V] held: ``(code, t, y, v, P1, P2)``.

    ``code`` :data:`OK`: the new state at ``t_k + T``. Otherwise the fault, at ``t`` (the
    substep end where it was detected, ``t_k`` for a non-finite ``u``), with the state there.
    """
    if not math.isfinite(u):
        return BAD_INPUT, tk, y, v, P1, P2
    h = p[_H]
    half, sixth = 0.5 * h, h / 6.0
    kq_u, u_nonneg = p[_KQ] * u, u >= 0.0
    A, V01, V02, vmin = p[_A], p[_V01], p[_V02], p[_VMIN]
    p0 = profile_values(p, tk)
    for j in range(int(p[_SUBSTEPS])):
        pm = profile_values(p, tk + (j + 0.5) * h)
        p1 = profile_values(p, tk + (j + 1) * h)
        # classic RK4 stages at t, t + h/2, t + h/2, t + h
        k1y, k1v, k1a, k1b = _rhs(p, y, v, P1, P2, kq_u, u_nonneg, p0)
        k2y, k2v, k2a, k2b = _rhs(p, y + half * k1y, v + half * k1v, P1 + half * k1a,
                                  P2 + half * k1b, kq_u, u_nonneg, pm)
        k3y, k3v, k3a, k3b = _rhs(p, y + half * k2y, v + half * k2v, P1 + half * k2a,
                                  P2 + half * k2b, kq_u, u_nonneg, pm)
        k4y, k4v, k4a, k4b = _rhs(p, y + h * k3y, v + h * k3v, P1 + h * k3a,
                                  P2 + h * k3b, kq_u, u_nonneg, p1)
        y += sixth * (k1y + 2.0 * (k2y + k3y) + k4y)
        v += sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
        P1 += sixth * (k1a + 2.0 * (k2a + k3a) + k4a)
        P2 += sixth * (k1b + 2.0 * (k2b + k3b) + k4b)
        # end-stop (Eq. 2 volumes) and finiteness; NaN compares false, hence "not >"
        t_end = tk + (j + 1) * h
        if not (math.isfinite(y) and math.isfinite(v) and math.isfinite(P1)
                and math.isfinite(P2)):
            return NON_FINITE, t_end, y, v, P1, P2
        if not V01 + A * y > vmin:
            return END_STOP_1, t_end, y, v, P1, P2
        if not V02 - A * y > vmin:
            return END_STOP_2, t_end, y, v, P1, P2
        p0 = p1
    return OK, tk + p[_SUBSTEPS] * h, y, v, P1, P2


@njit(cache=True, error_model="numpy")
def true_theta(p, t, y):
    """The true parameter vector ``(a1, a2, a3, -f/m, Ct, -D2)`` of Eq. (10)/(11) at ``t``, ``y``
    (see :meth:`hydraulic_plant.model.HydraulicPlant.true_theta`)."""
    a1, a2, a3, f, Ct, D1, D2 = profile_values(p, t)
    A, m = p[_A], p[_M]
    V1, V2 = p[_V01] + A * y, p[_V02] - A * y
    d2 = A * p[_BETA] / m * (D1 / V1 - D2 / V2)
    return a1, a2, a3, -f / m, Ct, -d2


@njit(cache=True, error_model="numpy")
def derivatives(p, t, y, v, P1, P2, u):
    """Right-hand side ``(y', v', P1', P2')`` of Eqs. (1)-(3) at ``t`` and input ``u``: the
    function the integrator uses."""
    return _rhs(p, y, v, P1, P2, p[_KQ] * u, u >= 0.0, profile_values(p, t))


@njit(cache=True, error_model="numpy")
def true_theta_rows(p, t, y):
    """:func:`true_theta` of every sample: ``(n, 6)`` for the arrays ``t``, ``y``."""
    out = np.empty((t.size, 6))
    for i in range(t.size):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = true_theta(
            p, t[i], y[i])
    return out
