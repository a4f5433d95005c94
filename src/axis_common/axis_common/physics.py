"""The compiled step of the plant: Eqs. (1)-(4) with RK4, on a packed parameter vector.

Main entries: :func:`pack` (:data:`PLANT_VECTOR` of a validated value set), :func:`plant_step`
(one sample of the paper's ideal axis: a status code such as :data:`OK`, the instant and the
state) and :func:`axis_step` (one sample of the axis on the state array :data:`AXIS_STATE`,
in place: ``plant_step`` itself while every part of the real axis is off, else the real
kernel: spool dynamics, end-stop contacts, supply, cavitation and air, oil temperature). The
one implementation of the plant's arithmetic, shared by the plant and the controller's
predictor: docs/ARCHITECTURE.md, "The physics kernel"; the model: docs/MODEL.md, "The real
axis" for the parts (declared in :mod:`axis_common.physics_real`). No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit
from axis_common import physics_real, stroke
from axis_common.vmath import exp_of, sin_of, sincos_of, tanh_of, vtanh
from axis_common.physics_params import initial_pressures

__all__ = ["GUARD", "PLANT_VECTOR", "PROFILE_ORDER", "pack", "plant_step", "profile_values", "derivatives",
           "true_theta", "true_theta_rows", "rates", "OK", "LIMIT_BASE", "BAD_INPUT", "END_STOP_1", "END_STOP_2", "NON_FINITE",
           "REAL_VECTOR", "REAL", "AXIS_STATE", "initial_state", "axis_step", "axis_rates",
           "valve_flows", "contact_force", "bulk_modulus_at", "supply_capacity", "stiffest_rate"]

#: Order of the profile values inside the plant: a1, a2, a3, f, Ct, Delta1, Delta2.
PROFILE_ORDER = ("viscous_friction", "coulomb_friction", "stribeck_friction", "load_force",
                 "internal_leakage", "flow_disturbance_1", "flow_disturbance_2")
_PROFILE_FIELDS = ("offset", "amplitude", "angular_frequency", "phase")
#: derived per profile: the cosine and sine of its phase advance over half a substep,
#: ``omega h / 2`` (:func:`plant_step` turns the phase by it instead of a new sine)
_TURN_FIELDS = ("half_substep_cos", "half_substep_sin")

#: The real axis's block (:func:`axis_common.physics_real.real_entries`): the flag (1.0 when
#: any part is on), then the parts' values; derived: omega_n = 2 pi f_n, the contact
#: positions, 1/n and the oil's temperature factors.
REAL_VECTOR = ("real_axis", "valve.angular_frequency", "valve.damping_ratio",
               "valve.position_limit", "valve.rate_limit", "valve.overlap", "end_stop.stiffness",
               "end_stop.damping", "end_stop.position_low", "end_stop.position_high",
               "supply.pump_flow", "supply.relief_pressure", "supply.relief_gain",
               "supply.line_volume", "supply.accumulator_volume",
               "supply.accumulator_precharge", "supply.inverse_exponent", "oil.cavitation",
               "oil.vapour_pressure", "oil.air_fraction", "oil.viscosity_factor",
               "oil.bulk_modulus_factor")
#: The packed parameter vector: scalar parameters, then 4 values per profile of
#: :data:`PROFILE_ORDER`, 2 derived per profile (:data:`_TURN_FIELDS`), the real axis
#: (:data:`REAL_VECTOR`), the guard (last). ``inverse_mass`` and ``substep`` are derived (1/m,
#: T/substeps).
PLANT_VECTOR = ("sample_time", "integrator_substeps", "substep", "flow_gain", "piston_area",
                "chamber1_volume", "chamber2_volume", "minimum_chamber_volume", "inverse_mass",
                "load_mass", "bulk_modulus", "supply_pressure", "return_pressure",
                "friction_shape_c1", "friction_shape_c2", "friction_shape_c3") + tuple(
    f"{name}.{field}" for name in PROFILE_ORDER for field in _PROFILE_FIELDS) + tuple(
    f"{name}.{turn}" for name in PROFILE_ORDER for turn in _TURN_FIELDS) + REAL_VECTOR + tuple(
    f"guard.{name}" for name in stroke.GUARD_VECTOR)
# positions in the vector (module constants: compiled in as literals)
_T, _SUBSTEPS, _H, _KQ, _A, _V01, _V02, _VMIN, _INV_M, _M, _BETA, _PS, _PR, _C1, _C2, _C3 = (
    PLANT_VECTOR.index(n) for n in PLANT_VECTOR[:16])
_P0 = PLANT_VECTOR.index("viscous_friction.offset")  # first profile entry
_R0 = PLANT_VECTOR.index("viscous_friction.half_substep_cos")  # first turn entry
#: where the safety guard's vector (axis_common.stroke.GUARD_VECTOR) starts in the plant vector
GUARD = PLANT_VECTOR.index("guard." + stroke.GUARD_VECTOR[0])
#: where the real axis's block starts (its flag)
REAL = PLANT_VECTOR.index("real_axis")
(_REAL, _WN, _ZETA, _XLIM, _RATE, _LAP, _KC, _CC, _YLO, _YHI, _QP, _PCR, _KR, _VL, _VA, _PA0,
 _INV_N, _CAV, _PV, _AIR, _FNU, _FBETA) = range(REAL, REAL + len(REAL_VECTOR))
#: the pressure the free air fraction oil.air_fraction is given at [Pa]
ATMOSPHERE = _ATM = 1.01325e5
#: the real kernel's largest |lambda| h per RK4 step (axis_common.physics_real.STEP_BOUND), the
#: smallest orifice drop its stiffness estimate resolves [Pa] and the most steps per substep
_BOUND, _DP_FLOOR, _SPLIT_MAX = 0.5, 1e5, 256
#: how much finer than _BOUND the steps are near an end-stop contact
_CONTACT = 10.0

#: The state array of :func:`axis_step` [SI; spool in V, V/s]: the paper's four, the spool
#: position and velocity, the supply pressure, the cavity volume of each chamber, the pumped,
#: relieved and valve-drawn supply volumes since t = 0 (integrals of the flows), and the
#: end-stop contact force at the sample instant (+ pushes y up). All but the last are
#: integrated (:data:`_NZ`).
AXIS_STATE = ("y", "v", "P1", "P2", "spool_position", "spool_velocity", "supply_pressure",
              "cavity_volume_1", "cavity_volume_2", "pump_volume", "relief_volume",
              "valve_supply_volume", "contact_force")
_XS, _VS, _PSS, _VC1, _VC2, _QPV, _QRV, _QSV, _FC = range(4, len(AXIS_STATE))
_NZ = len(AXIS_STATE) - 1

OK, BAD_INPUT, END_STOP_1, END_STOP_2, NON_FINITE = 0, 1, 2, 3, 4
#: a soft limit stopped the run (axis_common.stroke: LIMIT_BASE + POSITION_MIN ...)
LIMIT_BASE = 4


def pack(params: Mapping[str, object]) -> np.ndarray:
    """The :data:`PLANT_VECTOR` of a validated plant value set."""
    derived = {"substep": float(params["sample_time"]) / int(params["integrator_substeps"]),
               "inverse_mass": 1.0 / float(params["load_mass"])}
    derived.update(physics_real.real_entries(params))
    for name in PROFILE_ORDER:
        half_turn = float(params[f"{name}.angular_frequency"]) * 0.5 * derived["substep"]
        derived[f"{name}.half_substep_cos"] = math.cos(half_turn)
        derived[f"{name}.half_substep_sin"] = math.sin(half_turn)
    head = [derived[n] if n in derived else float(params[n]) for n in PLANT_VECTOR[:GUARD]]
    return np.concatenate([np.array(head, dtype=np.float64), stroke.pack(params)])


def initial_state(params: Mapping[str, object], p: np.ndarray) -> np.ndarray:
    """The :data:`AXIS_STATE` at ``t = 0`` of a validated value set and its vector ``p``:
    ``y(0), v(0), P1(0), P2(0)``, the spool centred at rest, ``P_s = supply_pressure``, no
    cavity, no volume moved, the contact force at ``(y(0), v(0))``."""
    x = np.zeros(len(AXIS_STATE))
    x[0], x[1] = float(params["initial_position"]), float(params["initial_velocity"])  # type: ignore[arg-type]
    x[2], x[3] = initial_pressures(params)
    x[_PSS] = float(params["supply_pressure"])  # type: ignore[arg-type]
    x[_FC] = contact_force.py_func(p, x[0], x[1])  # no compiler needed here
    return x


@njit(cache=True, error_model="numpy", inline="always")
def _sine(p, i, t, j, s_j):
    """``sin(w t + phase)`` of the profile at ``p[i:i+4]``; if the profile at ``j`` has the
    same ``w`` and phase and computed its sine ``s_j`` (non-zero amplitude), that value (the
    same arguments of the same function)."""
    if p[j + 1] != 0.0 and p[i + 2] == p[j + 2] and p[i + 3] == p[j + 3]:
        return s_j
    return sin_of(p[i + 2] * t + p[i + 3])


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
    s1 = sin_of(p[i1 + 2] * t + p[i1 + 3]) if p[i1 + 1] != 0.0 else 0.0
    s2 = _sine(p, i2, t, i1, s1) if p[i2 + 1] != 0.0 else 0.0
    s3 = _sine(p, i3, t, i2, s2) if p[i3 + 1] != 0.0 else 0.0
    s4 = _sine(p, i4, t, i3, s3) if p[i4 + 1] != 0.0 else 0.0
    s5 = _sine(p, i5, t, i1, s1) if p[i5 + 1] != 0.0 else 0.0
    s6 = _sine(p, i6, t, i5, s5) if p[i6 + 1] != 0.0 else 0.0
    s7 = _sine(p, i7, t, i6, s6) if p[i7 + 1] != 0.0 else 0.0
    return (_value(p, i1, s1), _value(p, i2, s2), _value(p, i3, s3), _value(p, i4, s4),
            _value(p, i5, s5), _value(p, i6, s6), _value(p, i7, s7))


@njit(cache=True, error_model="numpy", inline="always")
def _phase(p, i, t, j, s_j, c_j):
    """``(sin, cos)`` of the phase ``w t + phase`` of the profile at ``p[i:i+4]``: ``(0, 1)``
    for a zero amplitude (never used), the pair ``(s_j, c_j)`` of the profile at ``j`` when it
    has the same ``w`` and phase and a non-zero amplitude (the same arguments)."""
    if p[i + 1] == 0.0:
        return 0.0, 1.0
    if p[j + 1] != 0.0 and p[i + 2] == p[j + 2] and p[i + 3] == p[j + 3]:
        return s_j, c_j
    return sincos_of(p[i + 2] * t + p[i + 3])


@njit(cache=True, error_model="numpy", inline="always")
def _phases(p, t):
    """The phases of the seven profiles at ``t``: ``(sines, cosines)``, two 7-tuples."""
    i1, i2, i3, i4, i5, i6, i7 = _P0, _P0 + 4, _P0 + 8, _P0 + 12, _P0 + 16, _P0 + 20, _P0 + 24
    x1 = p[i1 + 2] * t + p[i1 + 3]
    s1, c1 = sincos_of(x1) if p[i1 + 1] != 0.0 else (0.0, 1.0)
    s2, c2 = _phase(p, i2, t, i1, s1, c1)
    s3, c3 = _phase(p, i3, t, i2, s2, c2)
    s4, c4 = _phase(p, i4, t, i3, s3, c3)
    s5, c5 = _phase(p, i5, t, i1, s1, c1)
    s6, c6 = _phase(p, i6, t, i5, s5, c5)
    s7, c7 = _phase(p, i7, t, i6, s6, c6)
    return (s1, s2, s3, s4, s5, s6, s7), (c1, c2, c3, c4, c5, c6, c7)


@njit(cache=True, error_model="numpy", inline="always")
def _turn(p, i, s, c):
    """The phase ``(s, c)`` of profile ``i`` (0..6) advanced by half a substep."""
    C, S = p[_R0 + 2 * i], p[_R0 + 2 * i + 1]
    return s * C + c * S, c * C - s * S


@njit(cache=True, error_model="numpy", inline="always")
def _turned(p, sines, cosines):
    """:func:`_phases` advanced by half a substep (the angle-sum formula)."""
    s1, c1 = _turn(p, 0, sines[0], cosines[0])
    s2, c2 = _turn(p, 1, sines[1], cosines[1])
    s3, c3 = _turn(p, 2, sines[2], cosines[2])
    s4, c4 = _turn(p, 3, sines[3], cosines[3])
    s5, c5 = _turn(p, 4, sines[4], cosines[4])
    s6, c6 = _turn(p, 5, sines[5], cosines[5])
    s7, c7 = _turn(p, 6, sines[6], cosines[6])
    return (s1, s2, s3, s4, s5, s6, s7), (c1, c2, c3, c4, c5, c6, c7)


@njit(cache=True, error_model="numpy", inline="always")
def _profiles_of(p, sines):
    """The seven profile values (as :func:`profile_values`) of the phases' sines."""
    i1, i2, i3, i4, i5, i6, i7 = _P0, _P0 + 4, _P0 + 8, _P0 + 12, _P0 + 16, _P0 + 20, _P0 + 24
    return (_value(p, i1, sines[0]), _value(p, i2, sines[1]), _value(p, i3, sines[2]),
            _value(p, i4, sines[3]), _value(p, i5, sines[4]), _value(p, i6, sines[5]),
            _value(p, i7, sines[6]))


@njit(cache=True, error_model="numpy", inline="always")
def rates(A, beta, Ps, Pr, c1, c2, c3, inv_m, V01, V02, y, v, P1, P2, kq_u, u_nonneg, a1, a2,
          a3, f, Ct, D1, D2):
    """``(y', v', P1', P2')`` of Eqs. (1)-(3) from scalars only (the plant's parameters, the
    state, ``kq_u = k_q u``, ``u_nonneg = u >= 0``, the profile values): the one implementation
    of the ideal axis's right-hand side, in :func:`plant_step` and across lanes
    (:mod:`axis_common.physics_lanes`); selects, no branches."""
    dP = P1 - P2
    # Eq. (1): load dynamics
    dv = (A * dP - a1 * v - a2 * vtanh(c1 * v)
          - a3 * (vtanh(c2 * v) - vtanh(c3 * v)) + f) * inv_m
    # Eqs. (3)-(4): valve flows, branch fixed by sg(u) over the sample
    q1 = kq_u * math.sqrt(abs(Ps - P1) if u_nonneg else abs(P1 - Pr))
    q2 = kq_u * math.sqrt(abs(P2 - Pr) if u_nonneg else abs(Ps - P2))
    # Eq. (2): chamber pressures; -Ct (P2 - P1) == +Ct (P1 - P2) exactly in IEEE arithmetic
    Av = A * v
    leak = Ct * dP
    dP1 = beta * (-Av - leak + D1 + q1) / (V01 + A * y)
    dP2 = beta * (Av + leak + D2 - q2) / (V02 - A * y)
    return v, dv, dP1, dP2


@njit(cache=True, error_model="numpy")
def _rates_of(A, beta, Ps, Pr, c1, c2, c3, inv_m, V01, V02, y, v, P1, P2, kq_u, u_nonneg, a1,
              a2, a3, f, Ct, D1, D2):
    """:func:`rates`, not inlined: the scalar step calls it eight times a substep, and numba's
    inlining of each (with its three tanh) made a cold compile about 4x slower."""
    return rates(A, beta, Ps, Pr, c1, c2, c3, inv_m, V01, V02, y, v, P1, P2, kq_u, u_nonneg, a1,
                 a2, a3, f, Ct, D1, D2)


@njit(cache=True, error_model="numpy", inline="always")
def _rhs(p, y, v, P1, P2, kq_u, u_nonneg, prof):
    """:func:`rates` with the parameters of the packed vector ``p`` and the profile values
    ``prof``."""
    a1, a2, a3, f, Ct, D1, D2 = prof
    return _rates_of(p[_A], p[_BETA], p[_PS], p[_PR], p[_C1], p[_C2], p[_C3], p[_INV_M],
                     p[_V01], p[_V02], y, v, P1, P2, kq_u, u_nonneg, a1, a2, a3, f, Ct, D1, D2)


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
    # the profiles' sines at t_k, then turned by half a substep for each later stage instant
    # (the angle-sum formula: two products and a sum instead of a sine)
    sines, cosines = _phases(p, tk)
    p0 = _profiles_of(p, sines)
    for j in range(int(p[_SUBSTEPS])):
        sines, cosines = _turned(p, sines, cosines)
        pm = _profiles_of(p, sines)
        sines, cosines = _turned(p, sines, cosines)
        p1 = _profiles_of(p, sines)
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


# -- the real axis (docs/MODEL.md, "The real axis") ------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _root(dp):
    """``sign(dp) sqrt|dp|``: an orifice's flow follows its pressure drop."""
    return math.sqrt(dp) if dp >= 0.0 else -math.sqrt(-dp)


@njit(cache=True, error_model="numpy")
def valve_flows(p, xs, P1, P2, Ps):
    """``(q1, q2, qs)`` [m^3/s] of the four metering edges at spool position ``xs`` [V]: into
    chamber 1, out of chamber 2 (the signs of Eq. 2) and from the supply at ``Ps``. Edge
    openings ``xs - overlap`` (P->A, B->T) and ``-xs - overlap`` (A->T, P->B), each
    ``>= 0``; with ``overlap = 0`` and the drops of Eq. (3) positive these are Eq. (3)."""
    kq, Pr, lap = p[_KQ], p[_PR], p[_LAP]
    a = xs - lap
    b = -xs - lap
    a = a if a > 0.0 else 0.0
    b = b if b > 0.0 else 0.0
    q_pa = kq * a * _root(Ps - P1)
    q_bt = kq * a * _root(P2 - Pr)
    q_at = kq * b * _root(P1 - Pr)
    q_pb = kq * b * _root(Ps - P2)
    return q_pa - q_at, q_bt - q_pb, q_pa + q_pb


@njit(cache=True, error_model="numpy")
def contact_force(p, y, v):
    """End-stop force [N] on the piston at ``(y, v)``: ``k_c d + c_c d'`` at a penetration
    ``d > 0`` past a stop, pushing out, never pulling; 0 with ``end_stop.stiffness = 0``."""
    k = p[_KC]
    if k == 0.0:
        return 0.0
    d = p[_YLO] - y
    if d > 0.0:
        f = k * d - p[_CC] * v
        return f if f > 0.0 else 0.0
    d = y - p[_YHI]
    if d > 0.0:
        f = k * d + p[_CC] * v
        return -f if f > 0.0 else 0.0
    return 0.0


@njit(cache=True, error_model="numpy")
def bulk_modulus_at(p, P):
    """Effective bulk modulus [Pa] at pressure ``P`` [Pa]: ``beta_e`` at the oil temperature,
    with entrained air the isothermal air-oil mix ``beta (1 + x) / (1 + x beta / P)``, ``x``
    the air's volume per oil volume at ``P``: ``air_fraction (P_atm / P) exp((P - P_atm) /
    beta)`` (``P`` floored at the vapour pressure)."""
    beta = p[_BETA] * p[_FBETA]
    if p[_AIR] == 0.0:
        return beta
    P = P if P > p[_PV] else p[_PV]
    x = p[_AIR] * _ATM / P * exp_of((P - _ATM) / beta)
    return beta * (1.0 + x) / (1.0 + x * beta / P)


@njit(cache=True, error_model="numpy")
def supply_capacity(p, Ps):
    """``dV/dP_s`` [m^3/Pa] of the supply: the line's oil ``V_l / beta(P_s)`` and, above the
    precharge, the accumulator's ``V_g / (n P_s)`` with ``V_g = V_a (p_0 / P_s)^(1/n)``."""
    c = p[_VL] / bulk_modulus_at(p, Ps)
    if p[_VA] > 0.0 and Ps > p[_PA0]:
        c += p[_VA] * (p[_PA0] / Ps) ** p[_INV_N] * p[_INV_N] / Ps
    return c


@njit(cache=True, error_model="numpy", inline="always")
def _chamber(p, z, i, j, net, V, dz):
    """``P_i'`` and the cavity's ``V_c'`` of a chamber of volume ``V`` with net inflow
    ``net``: a cavity (``z[j] > 0``) holds the pressure and takes the flow."""
    if p[_CAV] != 0.0 and z[j] > 0.0:
        dz[i] = 0.0
        dz[j] = -net
    else:
        dz[i] = bulk_modulus_at(p, z[i]) * net / V
        dz[j] = 0.0


@njit(cache=True, error_model="numpy")
def _real_rhs(p, z, u, prof, dz):
    """``dz`` = the time derivative of the integrated :data:`AXIS_STATE` entries ``z``."""
    a1, a2, a3, f, Ct, D1, D2 = prof
    a1 = a1 * p[_FNU]
    Ct = Ct / p[_FNU]
    y, v, P1, P2 = z[0], z[1], z[2], z[3]
    wn = p[_WN]
    if wn != 0.0:  # second-order spool on the command limited to the travel
        xs, vs, rate, lim = z[_XS], z[_VS], p[_RATE], p[_XLIM]
        dz[_XS] = vs if rate == 0.0 else min(max(vs, -rate), rate)
        dz[_VS] = wn * (wn * (min(max(u, -lim), lim) - xs) - 2.0 * p[_ZETA] * vs)
    else:
        xs = u
        dz[_XS] = 0.0
        dz[_VS] = 0.0
    pumped = p[_QP] != 0.0
    Ps = z[_PSS] if pumped else p[_PS]
    q1, q2, qs = valve_flows(p, xs, P1, P2, Ps)
    A = p[_A]
    dP = P1 - P2
    dz[0] = v
    dz[1] = (A * dP - a1 * v - a2 * tanh_of(p[_C1] * v)
             - a3 * (tanh_of(p[_C2] * v) - tanh_of(p[_C3] * v)) + f
             + contact_force(p, y, v)) * p[_INV_M]
    Av, leak = A * v, Ct * dP
    _chamber(p, z, 2, _VC1, -Av - leak + D1 + q1, p[_V01] + A * y, dz)
    _chamber(p, z, 3, _VC2, Av + leak + D2 - q2, p[_V02] - A * y, dz)
    if pumped:
        qr = p[_KR] * (Ps - p[_PCR]) if Ps > p[_PCR] else 0.0
        dz[_PSS] = (p[_QP] - qr - qs) / supply_capacity(p, Ps)
        dz[_QPV], dz[_QRV] = p[_QP], qr
    else:
        dz[_PSS], dz[_QPV], dz[_QRV] = 0.0, 0.0, 0.0
    dz[_QSV] = qs


@njit(cache=True, error_model="numpy", inline="always")
def _floor(p, z, i, j, V):
    """Cavitation after a substep: a cavity over-refilled (``z[j] < 0``) compresses the oil by
    the rest; a pressure below the floor is raised to it, the volume that takes kept as
    cavity (``dV = dP V / beta``)."""
    if z[j] < 0.0:
        z[i] += -z[j] * bulk_modulus_at(p, z[i]) / V
        z[j] = 0.0
    if z[i] < p[_PV]:
        z[j] += (p[_PV] - z[i]) * V / bulk_modulus_at(p, p[_PV])
        z[i] = p[_PV]


@njit(cache=True, error_model="numpy", inline="always")
def _limit(p, z):
    """The spool's rate and travel limits and the cavitation floor, after each substep."""
    if p[_WN] != 0.0:
        rate, lim = p[_RATE], p[_XLIM]
        if rate != 0.0:
            z[_VS] = min(max(z[_VS], -rate), rate)
        if z[_XS] > lim:
            z[_XS], z[_VS] = lim, min(z[_VS], 0.0)
        elif z[_XS] < -lim:
            z[_XS], z[_VS] = -lim, max(z[_VS], 0.0)
    if p[_CAV] != 0.0:
        A = p[_A]
        _floor(p, z, 2, _VC1, p[_V01] + A * z[0])
        _floor(p, z, 3, _VC2, p[_V02] - A * z[0])


@njit(cache=True, error_model="numpy", inline="always")
def _conductance(p, a, b, Pa, Pb):
    """``dq/dP`` [m^3/(s Pa)] of a chamber's two edges (openings ``a``, ``b`` [V]) at the
    drops ``Pa``, ``Pb``, each floored at :data:`_DP_FLOOR` (the orifice's is unbounded at 0)."""
    Pa = abs(Pa) if abs(Pa) > _DP_FLOOR else _DP_FLOOR
    Pb = abs(Pb) if abs(Pb) > _DP_FLOOR else _DP_FLOOR
    return 0.5 * p[_KQ] * (a / math.sqrt(Pa) + b / math.sqrt(Pb))


@njit(cache=True, error_model="numpy")
def stiffest_rate(p, x, u):
    """The fastest rate [1/s] of the real axis at the state ``x``: each chamber's pressure
    through its open edges ``beta g / V``, the supply's, and the piston on the oil columns
    ``sqrt(beta A^2 (1/V1 + 1/V2) / m)``; near a stop (touching it or reaching it within the
    substep) the piston with the contact, ``sqrt((k_c + beta A^2 (1/V1 + 1/V2)) / m)``, times
    :data:`_CONTACT` (the contact's onset, a jump of ``c_c v`` in the force, is not located
    in the step: finer steps keep its error small)."""
    xs = x[_XS] if p[_WN] != 0.0 else u
    a, b = xs - p[_LAP], -xs - p[_LAP]
    a = a if a > 0.0 else 0.0
    b = b if b > 0.0 else 0.0
    A, Ps, Pr = p[_A], (x[_PSS] if p[_QP] != 0.0 else p[_PS]), p[_PR]
    V1, V2 = p[_V01] + A * x[0], p[_V02] - A * x[0]
    b1, b2 = bulk_modulus_at(p, x[2]), bulk_modulus_at(p, x[3])
    rate = max(b1 * _conductance(p, a, b, Ps - x[2], x[2] - Pr) / V1,
               b2 * _conductance(p, a, b, x[3] - Pr, Ps - x[3]) / V2)
    if p[_QP] != 0.0:
        rate = max(rate, (p[_KR] + _conductance(p, a, b, Ps - x[2], Ps - x[3]))
                   / supply_capacity(p, Ps))
    piston = math.sqrt(A * A * (b1 / V1 + b2 / V2) * p[_INV_M])
    if p[_KC] != 0.0:  # touching a stop, or reaching one within the substep
        reach = abs(x[1]) * p[_H]
        if x[0] < p[_YLO] + reach or x[0] > p[_YHI] - reach:
            piston = _CONTACT * math.sqrt((A * A * (b1 / V1 + b2 / V2) + p[_KC]) * p[_INV_M])
    return max(rate, piston)


@njit(cache=True, error_model="numpy", inline="always")
def _rk4(p, x, u, h, pa, pm, pb, k, z):
    """One classic RK4 step of length ``h`` on the integrated entries of ``x``, in place
    (profiles ``pa``, ``pm``, ``pb`` at its start, middle and end); False if not finite."""
    half, sixth = 0.5 * h, h / 6.0
    _real_rhs(p, x, u, pa, k[0])
    for i in range(_NZ):
        z[i] = x[i] + half * k[0, i]
    _real_rhs(p, z, u, pm, k[1])
    for i in range(_NZ):
        z[i] = x[i] + half * k[1, i]
    _real_rhs(p, z, u, pm, k[2])
    for i in range(_NZ):
        z[i] = x[i] + h * k[2, i]
    _real_rhs(p, z, u, pb, k[3])
    finite = True
    for i in range(_NZ):
        x[i] += sixth * (k[0, i] + 2.0 * (k[1, i] + k[2, i]) + k[3, i])
        finite = finite and math.isfinite(x[i])
    return finite


@njit(cache=True, error_model="numpy")
def _real_step(p, x, u, tk):
    """:func:`axis_step` of the real axis: RK4 on the integrated entries of ``x`` with the
    substep instants of :func:`plant_step`, the limits after each step. A substep whose
    :func:`stiffest_rate` times ``h`` exceeds :data:`_BOUND` (a drained dead volume at a
    stop, a wide-open valve on a small chamber) is cut into equal RK4 steps that keep it
    (at most :data:`_SPLIT_MAX`)."""
    h = p[_H]
    k = np.empty((4, _NZ))
    z = np.empty(_NZ)
    if p[_QP] == 0.0:
        x[_PSS] = p[_PS]
    A, V01, V02, vmin = p[_A], p[_V01], p[_V02], p[_VMIN]
    p0 = profile_values(p, tk)
    for j in range(int(p[_SUBSTEPS])):
        t0, t_end = tk + j * h, tk + (j + 1) * h
        p1 = profile_values(p, t_end)
        r = stiffest_rate(p, x, u) * h / _BOUND  # NaN and inf kept out of int()
        split = 1 if not r > 1.0 else (int(math.ceil(r)) if r < _SPLIT_MAX else _SPLIT_MAX)
        if split == 1:
            finite = _rk4(p, x, u, h, p0, profile_values(p, tk + (j + 0.5) * h), p1, k, z)
        else:
            hs, pa, finite = h / split, p0, True
            for i in range(split):
                pb = p1 if i == split - 1 else profile_values(p, t0 + (i + 1) * hs)
                finite = finite and _rk4(p, x, u, hs, pa, profile_values(
                    p, t0 + (i + 0.5) * hs), pb, k, z)
                if i < split - 1:
                    _limit(p, x)
                pa = pb
        if not finite:
            return NON_FINITE, t_end
        _limit(p, x)
        if not V01 + A * x[0] > vmin:
            return END_STOP_1, t_end
        if not V02 - A * x[0] > vmin:
            return END_STOP_2, t_end
        p0 = p1
    x[_FC] = contact_force(p, x[0], x[1])
    return OK, tk + p[_SUBSTEPS] * h


@njit(cache=True, error_model="numpy", inline="always")
def axis_step(p, x, u, tk):
    """One sample ``t_k -> t_k + T`` with ``u`` [V] held, on the :data:`AXIS_STATE` array
    ``x`` in place: ``(code, t)`` as :func:`plant_step` (on a fault ``x`` holds the state of
    the substep where it was detected). With every part of the real axis off (its flag 0) this
    is :func:`plant_step` on ``x[0:4]``, bit for bit; the other entries are not touched."""
    if p[_REAL] == 0.0:
        code, t, y, v, P1, P2 = plant_step(p, x[0], x[1], x[2], x[3], u, tk)
        x[0], x[1], x[2], x[3] = y, v, P1, P2
        return code, t
    if not math.isfinite(u):
        return BAD_INPUT, tk
    return _real_step(p, x, u, tk)


@njit(cache=True, error_model="numpy")
def axis_rates(p, t, x, u):
    """The time derivative of the integrated :data:`AXIS_STATE` entries of the real axis at
    ``t``, ``x``, ``u`` (what the real kernel's RK4 stages use; the flows are
    :func:`valve_flows`)."""
    dz = np.empty(_NZ)
    _real_rhs(p, x, u, profile_values(p, t), dz)
    return dz
