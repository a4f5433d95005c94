"""The compiled step of AAPPC and AAC (Eqs. 12-33): the one implementation of their arithmetic.

:class:`ppc_controller.aappc.AAPPC` (controller node, in-process simulator) calls
:func:`aappc_step` once per sample; the batch engine calls it inside its compiled loop. The
interpretations (one code path for both laws, gain scaling, the sampled algebraic loop, the
valve branch, forward Euler, the theta_4/theta_6 signs, and the two additions that are not in
the paper: the projection of (33) onto ``[theta_min_j, theta_max_j]`` and the load estimate's
start from the first state) are documented in :mod:`ppc_controller.aappc` and
docs/CONTROLLER.md; the expressions here are those, in the same order. Compiled with
numba (cached, IEEE arithmetic, ``error_model="numpy"``).

Calling convention shared by every law kernel (``ppc_controller.law``)::

    u = step(gains, state, diag, fault, t, y, v, p1, p2, r, r_dot, r_ddot)

``gains`` is the packed vector of :data:`GAINS` (:func:`pack`), ``state`` the law's running
state (:data:`STATE`, updated in place), ``diag`` receives the values of the law's
``DIAGNOSTICS``; ``fault`` (length :data:`FAULT_SIZE`) receives ``[code, index, a, b, c]``:
code 0 ok, 1 bound violated (``a, b, c`` = chi_i, z_i, Phi_i), 2 non-finite value (bound
index > 0: ``b`` = z_i; index 0: ``a, b, c`` = u, alpha_2, G_1). After a fault the returned
``u`` is NaN and the state is undefined (reset before reuse). No rclpy.
"""
from __future__ import annotations

import math

import numpy as np
from axis_common.jit import njit

__all__ = ["GAINS", "STATE", "FAULT_SIZE", "CHI_CLAMP", "pack", "aappc_step"]

#: |chi_i| a violated bound is clamped to with bound_policy = clamp
CHI_CLAMP = 1.0 - 1e-6
#: length of the fault record
FAULT_SIZE = 5

#: The packed gains vector: flags (1.0 / 0.0), then values and products of values named after
#: the paper's symbols (see ``aappc._Coefficients``).
GAINS = ("prescribed", "scale_z", "use_eps", "clamp", "minus_c", "theta4_from_state", "implicit",
         "phi_delta_1", "phi_delta_2", "phi_delta_3", "phi1_final", "phi2_final", "phi3_final",
         "minus_c_phi_delta_1", "minus_c_phi_delta_2", "minus_c_phi_delta_3",
         "omega_k_1", "omega_k_2", "omega_k_3", "h_numerator", "h_offset", "load_mass",
         "piston_area", "filter_gain_1", "filter_robust_gain_1", "filter_gain_2",
         "filter_robust_gain_2", "friction_shape_c1", "friction_shape_c2", "friction_shape_c3",
         "robust_gain_2", "robust_gain_3", "chamber1_volume", "chamber2_volume", "beta_A2",
         "bulk_modulus", "supply_pressure", "return_pressure", "kq_A_beta_over_m",
         "valve_command_limit", "adaptation_leakage", "T_Gamma_1", "T_Gamma_2", "T_Gamma_3",
         "T_Gamma_4", "T_Gamma_5", "T_Gamma_6", "sample_time",
         "theta_min_1", "theta_min_2", "theta_min_3", "theta_min_4", "theta_min_5", "theta_min_6",
         "theta_max_1", "theta_max_2", "theta_max_3", "theta_max_4", "theta_max_5", "theta_max_6")
#: The running state: theta_hat (33), alpha_if (13), eps_i of the previous sample, whether
#: sample 0 was computed, samples computed with a clamped chi_i, time of the last one counted.
STATE = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "alpha1f", "alpha2f",
         "eps1_prev", "eps2_prev", "started", "bound_violations", "counted_at")

(_PRESCRIBED, _SCALE_Z, _USE_EPS, _CLAMP, _MINUS_C, _TH4_STATE, _IMPLICIT, _D1, _D2, _D3, _F1, _F2, _F3,
 _CD1, _CD2, _CD3, _WK1, _WK2, _WK3, _HN, _HO, _M, _AREA, _FG1, _FR1, _FG2, _FR2, _C1, _C2, _C3, _RG2, _RG3,
 _V01, _V02, _BA2, _BETA, _PS, _PR, _KABM, _LIM, _LEAK, _TG1, _TG2, _TG3, _TG4, _TG5, _TG6,
 _TS) = range(len(GAINS) - 12)
_TMIN, _TMAX = len(GAINS) - 12, len(GAINS) - 6
_TH, _A1F, _A2F, _E1P, _E2P, _STARTED, _VIOL, _COUNTED = 0, 6, 7, 8, 9, 10, 11, 12


def pack(values: dict) -> np.ndarray:
    """The :data:`GAINS` vector from ``{name: value}`` (every name of :data:`GAINS`)."""
    return np.array([float(values[name]) for name in GAINS], dtype=np.float64)


@njit(cache=True, error_model="numpy", inline="always")
def _transformed(g, s, fault, t, index, z, phi, dphi):
    """x_i, b_i, B_i, B_i' of the module docstring of ``aappc`` for one error; a violated bound
    is a fault (``fault[0]`` set, NaNs returned) or, with clamp, chi_i clamped and counted."""
    chi = z / phi
    if g[_PRESCRIBED] == 0.0:
        return z, 1.0, 1.0, 0.0
    if not -1.0 < chi < 1.0:
        if g[_CLAMP] == 0.0 or not math.isfinite(chi):
            fault[0] = 1.0 if math.isfinite(chi) else 2.0
            fault[1], fault[2], fault[3], fault[4] = index, chi, z, phi
            return math.nan, math.nan, math.nan, math.nan
        if s[_COUNTED] != t:
            s[_COUNTED] = t
            s[_VIOL] += 1.0
        chi = math.copysign(CHI_CLAMP, chi)
    return chi, 1.0 - chi * chi, phi, dphi


@njit(cache=True, error_model="numpy", inline="always")
def _robust(x, delta, bound, b, h):
    """``-x delta^2 / (x delta tanh(x/h) + B b h)``: Eqs. (24), (30); with ``B b = 1`` the
    robust term of filter (13)."""
    return -x * delta * delta / (x * delta * math.tanh(x / h) + bound * b * h)


@njit(cache=True, error_model="numpy", inline="always")
def _filter(g, s, alpha, use_eps, started, prev, out, gain, robust_gain, h):
    """Command filter (13) of stage i: ``(alpha_i, eps_i, alpha_if')``, alpha_i less the
    previous sample's eps_i with ``previous_sample``; alpha_if(0) = alpha_i(0) at sample 0.
    Backward Euler (``implicit``): alpha_if of this sample is updated from this sample's
    alpha_i first, ``(alpha_if + T (omega_i alpha_i + robust)) / (1 + T omega_i)`` with the
    robust term of the previous sample's eps_i (explicit), so alpha_if' is its increment
    over the sample just ended; forward Euler updates it after the sample (end of the step)."""
    if use_eps:
        alpha -= s[prev]
    if not started:
        s[out] = alpha
    elif g[_IMPLICIT] != 0.0:
        ts, w = g[_TS], g[gain]
        robust = _robust(s[out] - alpha, g[robust_gain], 1.0, 1.0, h)
        s[out] = (s[out] + ts * (w * alpha + robust)) / (1.0 + ts * w)
    eps = s[out] - alpha
    return alpha, eps, -g[gain] * eps + _robust(eps, g[robust_gain], 1.0, 1.0, h)


@njit(cache=True, error_model="numpy")
def aappc_step(g, s, d, fault, t, y, v, p1, p2, r, r_dot, r_ddot):
    """Valve command [V] of AAPPC / AAC at sample time ``t``; see the module docstring."""
    fault[0] = 0.0
    m = g[_M]
    scale_z, use_eps, started = g[_SCALE_Z] != 0.0, g[_USE_EPS] != 0.0, s[_STARTED] != 0.0
    # Eq. (15) prescribed performance functions and h(t)
    e = math.exp(g[_MINUS_C] * t)
    phi1 = g[_D1] * e + g[_F1]
    phi2 = g[_D2] * e + g[_F2]
    phi3 = g[_D3] * e + g[_F3]
    h = g[_HN] / (t * t + g[_HO])
    zeta3 = g[_AREA] * (p1 - p2) / m
    # Eq. (12), (16): z_1; x_i, b_i, bound B_i and B_i'
    z1 = y - r
    x1, b1, bound1, bound1_dot = _transformed(g, s, fault, t, 1.0, z1, phi1, g[_CD1] * e)
    if fault[0] != 0.0:
        return math.nan
    scale1 = bound1 if scale_z else 1.0  # gain_scaling
    # Eq. (19): alpha_1
    alpha1 = r_dot + x1 * bound1_dot - g[_WK1] * b1 * x1 * scale1
    alpha1, eps1, da1f = _filter(g, s, alpha1, use_eps, started, _E1P, _A1F, _FG1, _FR1, h)
    # Eq. (12), (16): z_2
    z2 = v - s[_A1F]
    x2, b2, bound2, bound2_dot = _transformed(g, s, fault, t, 2.0, z2, phi2, g[_CD2] * e)
    if fault[0] != 0.0:
        return math.nan
    # Eq. (11): H_1 (regressor of theta_1..theta_4)
    h11 = v / m
    h12 = math.tanh(g[_C1] * v) / m
    h13 = (math.tanh(g[_C2] * v) - math.tanh(g[_C3] * v)) / m
    if not started and g[_TH4_STATE] != 0.0:  # load_estimate_start = first_state
        s[3] = min(max(zeta3 - (s[0] * h11 + s[1] * h12 + s[2] * h13), g[_TMIN + 3]), g[_TMAX + 3])
    th1, th2, th3, th4, th5, th6 = s[0], s[1], s[2], s[3], s[4], s[5]
    th_h1 = th1 * h11 + th2 * h12 + th3 * h13 + th4
    alpha2s = _robust(x2, g[_RG2], bound2, b2, h)  # Eq. (24)
    scale2 = bound2 if scale_z else 1.0
    # Eq. (23): alpha_2
    alpha2 = (th_h1 + da1f + x2 * bound2_dot - g[_WK2] * b2 * x2 * scale2
              - bound2 * bound2 * x1 * b2 / (bound1 * b1) + alpha2s)
    alpha2, eps2, da2f = _filter(g, s, alpha2, use_eps, started, _E2P, _A2F, _FG2, _FR2, h)
    # z_3
    z3 = zeta3 - s[_A2F]
    x3, b3, bound3, bound3_dot = _transformed(g, s, fault, t, 3.0, z3, phi3, g[_CD3] * e)
    if fault[0] != 0.0:
        return math.nan
    # Eq. (9): G_2, G_3 with the controller's model volumes V_1, V_2
    area = g[_AREA]
    vol1 = g[_V01] + area * y
    vol2 = g[_V02] - area * y
    inv_v = 1.0 / vol1 + 1.0 / vol2
    g2 = g[_BA2] * inv_v * v / m
    g3 = g[_BETA] * inv_v * zeta3
    th_h2 = th5 * g3 + th6  # H_2 = [0,0,0,0,G_3,1], Eq. (11)
    u_s = _robust(x3, g[_RG3], bound3, b3, h)  # Eq. (30)
    scale3 = bound3 if scale_z else 1.0
    # Eq. (29): numerator; u = numerator / G_1
    num = (g2 + th_h2 + da2f + x3 * bound3_dot - g[_WK3] * b3 * x3 * scale3 + u_s
           - bound3 * bound3 * x2 * b3 / (bound2 * b2))
    if num >= 0.0:  # sg(u) = 1: S_1, S_2 of Eq. (7)
        S1 = math.sqrt(abs(g[_PS] - p1))
        S2 = math.sqrt(abs(p2 - g[_PR]))
    else:
        S1 = math.sqrt(abs(p1 - g[_PR]))
        S2 = math.sqrt(abs(g[_PS] - p2))
    g1 = g[_KABM] * (S1 / vol1 + S2 / vol2)  # G_1, Eq. (9)
    u = num / g1
    lim = g[_LIM]
    u_applied = lim if u > lim else (-lim if u < -lim else u)
    if not (math.isfinite(u) and math.isfinite(alpha2) and math.isfinite(da2f)):
        fault[0], fault[1], fault[2], fault[3], fault[4] = 2.0, 0.0, u, alpha2, g1
        return math.nan
    # chi_i as measured (z_i / Phi_i, also when the law went on with a clamped one)
    d[0], d[1], d[2], d[3], d[4] = u_applied, u, z1, z2, z3
    d[5], d[6], d[7], d[8], d[9], d[10] = z1 / phi1, z2 / phi2, z3 / phi3, phi1, phi2, phi3
    d[11], d[12], d[13], d[14], d[15], d[16] = th1, th2, th3, th4, th5, th6
    d[17], d[18], d[19], d[20], d[21], d[22] = alpha1, alpha2, s[_A1F], s[_A2F], eps1, eps2
    d[23] = s[_VIOL]
    # Eq. (33): adaptation, forward Euler over one sample (regressors H_1 w_2, H_2 w_3)
    w2 = x2 / (bound2 * b2)
    w3 = x3 / (bound3 * b3)
    leak = g[_LEAK] * h
    s[0] = th1 - g[_TG1] * (h11 * w2 + leak * th1)
    s[1] = th2 - g[_TG2] * (h12 * w2 + leak * th2)
    s[2] = th3 - g[_TG3] * (h13 * w2 + leak * th3)
    s[3] = th4 - g[_TG4] * (w2 + leak * th4)
    s[4] = th5 - g[_TG5] * (g3 * w3 + leak * th5)
    s[5] = th6 - g[_TG6] * (w3 + leak * th6)
    for j in range(6):  # projection onto [theta_min_j, theta_max_j]
        s[j] = min(max(s[j], g[_TMIN + j]), g[_TMAX + j])
    # Eq. (13): filters, forward Euler (backward Euler: updated in _filter)
    if g[_IMPLICIT] == 0.0:
        ts = g[_TS]
        s[_A1F] += ts * da1f
        s[_A2F] += ts * da2f
    s[_E1P], s[_E2P] = eps1, eps2
    s[_STARTED] = 1.0
    return u_applied
