"""AAPPC and AAC (Eqs. 12-33): their one declaration and their compiled step.

:data:`AAPPC_TABLE` declares every parameter of the two laws with how it is packed for
:func:`aappc_step`, the one implementation of their arithmetic (the node and the in-process
simulator call it through :class:`ppc_controller.aappc.AAPPC`, the batch engine inside its
compiled loop). The table lives beside the kernel: numba checks a cached kernel against this
file only. The interpretations the paper's text forces and the additions not in the paper
(projection of (33), the load estimate's start): docs/CONTROLLER.md; the expressions here are
those, in the same order. Kernel convention: :class:`ppc_controller.law.KernelLaw`; a
non-finite value with index 0 records ``u, alpha_2, G_1``. No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

from axis_common.jit import njit
from axis_common.vmath import vexp, vtanh
from axis_common.paramspec import ParamSpec, less_than
from .law import LawTable, derived, law_input, packed, param

__all__ = ["AAPPC_TABLE", "AAPPC_PARAMS", "AAPPCGains", "DEFAULT_TUNED", "PAPER_THETA_HAT0",
           "PAPER_GAMMA", "THETA_MEANING", "THETA_UNITS", "GAINS", "STATE", "FAULT_SIZE",
           "CHI_CLAMP", "KERNEL_ENTRIES", "THETA_MIN_AT", "THETA_MAX_AT", "aappc_step",
           "transformed", "robust_term", "command_filter"]

BIG = 1e30
#: |chi_i| a violated bound is clamped to with bound_policy = clamp
CHI_CLAMP = 1.0 - 1e-6
#: length of the fault record
FAULT_SIZE = 5

# --------------------------------------------------------------------------- declarations
#: Printed values (Section 4).
PAPER_THETA_HAT0 = (2000.0, 1.0, 1.0, 0.0, 1e-13, 0.0)
PAPER_GAMMA = (4e7, 2e4, 7e5, 70.0, 5e-10, 1e6)
THETA_MEANING = ("a_1 [N s/m]", "a_2 [N]", "a_3 [N]", "-D_1 = -f/m [m/s^2] (sign: Eq. 10/11)",
                 "C_t [m^5/(N s)]", "-D_2 [m/s^3] (sign: Eq. 10/11)")
THETA_UNITS = ("N s/m", "N", "N", "m/s^2", "m^5/(N s)", "m/s^3")

#: Tuned default preset: the point of the adopted robust search (docs/records/tuning/
#: adopted.json, its ``adopted_id`` candidate; scripts/tune.sh --spec
#: config/studies/tune_default.yaml, AAC run as a guard, backward-Euler command filters,
#: theta_5 adapted); control_weight_i stay at the printed 2. The searches before it, from the
#: first tuning on the paper's two cases (docs/records/tuning/paper_cases.json) on:
#: docs/records/README.md; docs/REPRODUCTION.md, "Tuning".
DEFAULT_TUNED = {
    "k1": 313.0,
    "k2": 380.0,
    "k3": 1430.0,
    "control_weight_1": 2.0,
    "control_weight_2": 2.0,
    "control_weight_3": 2.0,
    "filter_gain_1": 1420.0,
    "filter_gain_2": 6530.0,
    "robust_gain_2": 0.0227,
    "robust_gain_3": 42.4,
    "phi1_initial": 0.00114,
    "phi1_final": 0.00057,
    "phi2_initial": 0.152,
    "phi2_final": 0.07238095238095238,
    "phi3_initial": 209.0,
    "phi3_final": 72.82229965156795,
    "adaptation_rate_1": 23600000.0,
    "adaptation_rate_2": 2400.0,
    "adaptation_rate_3": 98900.0,
    "adaptation_rate_4": 3410.0,
    "adaptation_rate_5": 4.74e-25,
    "adaptation_rate_6": 163000.0,
}
#: AAC's own Gamma_44 (``aac_adaptation_rate_4``): 1640, the adaptation_rate_4 of an earlier
#: default (an earlier robust search; docs/records/README.md). A separate parameter
#: so that AAPPC's can be tuned without moving AAC, which the robust searches run as a guard
#: at this value.
AAC_ADAPTATION_RATE_4 = 1640.0
#: Projection of Eq. (33) (not in the paper): the default preset keeps the estimates of the
#: physically non-negative coefficients (a_1, a_2, a_3, C_t) at or above 0; the paper preset
#: does not project (bounds +-BIG are never reached).
PROJECTION_MIN = (0.0, 0.0, 0.0, -BIG, 0.0, -BIG)
#: ... and the Stribeck estimate at or below 5 x the Section 4 amplitude (100 N): without it,
#: at a corner of the envelope the estimate climbs to 2500 N (the plant's a_3: 204 N) and feeds
#: a limit cycle of the piston (docs/CONTROLLER.md)
PROJECTION_MAX = (BIG, BIG, 500.0, BIG, BIG, BIG)


def _gain(name: str, default: float, paper: float, unit: str, description: str,
          note: str = "", allow_zero: bool = False, gap: bool = False) -> ParamSpec:
    return ParamSpec(name, default, unit, description, min=0.0, min_exclusive=not allow_zero,
                     max=BIG, paper=paper, note=note, gap=gap)


def _flag(attribute: str, choice: str):
    """Packs 1.0 if the choice parameter ``attribute`` is ``choice``, else 0.0."""
    return lambda g, _: getattr(g, attribute) == choice


def _omega_k(i: int):
    """omega_i k_i of Eqs. (19), (23), (29)."""
    return lambda g, _: getattr(g, f"control_weight_{i}") * getattr(g, f"k{i}")


def _T_gamma(j: int):
    """T Gamma_jj, the forward-Euler step of (33) with the law's Gamma_jj: AAC uses its own
    Gamma_44 and, with ``aac_gamma_normalization = final_bounds``, Gamma_jj / Phi_2inf^2 (j <= 4)
    and Gamma_jj / Phi_3inf^2 (j = 5, 6), since AAC's (33) is driven by z_i where AAPPC's is
    driven by chi_i / Phi_i = z_i / Phi_i^2."""
    def value(g, law_cls) -> float:
        aac = not law_cls.ENFORCES_BOUNDS
        rate = getattr(g, "aac_adaptation_rate_4" if aac and j == 4 else f"adaptation_rate_{j}")
        if aac and g.aac_gamma_normalization == "final_bounds":
            rate = rate / (g.phi2_final if j <= 4 else g.phi3_final) ** 2
        return g.sample_time * rate
    return value


def _phi_delta(i: int):
    """Phi_i0 - Phi_iinf of Eq. (15)."""
    return lambda g, _: getattr(g, f"phi{i}_initial") - getattr(g, f"phi{i}_final")


def _minus_c_phi_delta(i: int):
    """-c (Phi_i0 - Phi_iinf): Phi_i' = this * exp(-c t), Eq. (15)."""
    return lambda g, _: -g.ppf_decay_rate * _phi_delta(i)(g, _)


_STRUCTURE = (
    derived("prescribed", lambda g, law_cls: law_cls.ENFORCES_BOUNDS),  # AAPPC 1, AAC 0
    packed(ParamSpec(
        "gain_scaling", "z", "",
        "Where k_i acts: 'chi' = literal -omega_i k_i (1-chi_i^2) chi_i; 'z' = the same term times "
        "Phi_i(t), i.e. on z_i (keeps the Lyapunov argument, see docs)",
        choices=("z", "chi"), read_only=True, paper="chi",
        note="the literal chi scaling gives a position gain k1 w1/Phi1 = 1e7 1/s "
             "(docs/CONTROLLER.md)"),
        "scale_z", _flag("gain_scaling", "z")),
    packed(ParamSpec(
        "filter_error_feedback", "none", "",
        "Algebraic loop of Eqs. (19)/(23): previous_sample = use eps_i of sample k-1 in alpha_i; "
        "none = drop the -eps_i term", choices=("previous_sample", "none"), read_only=True,
        paper="previous_sample",
        note="previous_sample is marginally stable at filter_gain * sample_time = 1 (docs)"),
        "use_eps", _flag("filter_error_feedback", "previous_sample")),
    packed(ParamSpec(
        "command_filter_discretization", "backward_euler", "",
        "How the command filters (13) are stepped: forward_euler = alpha_if of sample k+1 "
        "from alpha_i of sample k (alpha_if lags alpha_i by a sample); backward_euler = "
        "alpha_if of sample k from alpha_i of sample k (less than a sample of lag; "
        "docs/CONTROLLER.md)",
        choices=("forward_euler", "backward_euler"), read_only=True, paper="forward_euler",
        note="forward Euler lags alpha_i by a sample and is unstable for filter_gain * "
             "sample_time > 2 (the default filter_gain_2 gives 2.6); docs/CONTROLLER.md"),
        "implicit", _flag("command_filter_discretization", "backward_euler")),
    packed(ParamSpec(
        "bound_policy", "fault", "",
        "AAPPC: what a violated prescribed bound (|chi_i| >= 1) does. fault = stop with a "
        "controller fault (the paper's claim is that it never happens; the reproduction "
        "uses this); clamp = go on with chi_i clamped just inside +-1 (|chi_i| = "
        "1 - 1e-6 in the law) and count the clamped samples in the diagnostics "
        "(bound_violations). Read-only while the node runs: clamp switches a safety "
        "check off, so it is chosen at start", choices=("fault", "clamp"), read_only=True),
        "clamp", _flag("bound_policy", "clamp")),
    param(ParamSpec(  # read by T_Gamma_j
        "aac_gamma_normalization", "final_bounds", "",
        "AAC only: adaptation rates used by AAC. final_bounds = Gamma_jj / Phi_2inf^2 (j <= 4) and "
        "Gamma_jj / Phi_3inf^2 (j = 5, 6), the rates AAPPC's law (33) has in steady state; "
        "none = the printed Gamma unchanged (diverges in SI, see docs)",
        choices=("final_bounds", "none"), read_only=True)),
)

_GAINS = tuple(
    param(_gain(f"k{i}", DEFAULT_TUNED[f"k{i}"], p, "1/s", f"Stabilising gain k_{i} (Eq. {eq})"))
    for i, p, eq in ((1, 500.0, 19), (2, 300.0, 23), (3, 200.0, 29))
) + tuple(
    param(_gain(f"control_weight_{i}", DEFAULT_TUNED[f"control_weight_{i}"], 2.0, "1",
                f"Control weight omega_{i} of Eq. {eq} (multiplies k_{i})"))
    for i, eq in ((1, 19), (2, 23), (3, 29))
) + tuple(derived(f"omega_k_{i}", _omega_k(i)) for i in (1, 2, 3)) + (
    packed(_gain("filter_gain_1", DEFAULT_TUNED["filter_gain_1"], 2000.0, "1/s",
                 "Command-filter gain omega_1 of Eq. (13) for alpha_1")),
    packed(_gain("filter_gain_2", DEFAULT_TUNED["filter_gain_2"], 2000.0, "1/s",
                 "Command-filter gain omega_2 of Eq. (13) for alpha_2")),
    packed(_gain("filter_robust_gain_1", 1e-4, 1e-4, "m/s^2",
                 "Command-filter robust gain gamma_1 of Eq. (13) (bound on |d alpha_1/dt|)")),
    packed(_gain("filter_robust_gain_2", 1e-4, 1e-4, "m/s^3",
                 "Command-filter robust gain gamma_2 of Eq. (13) (bound on |d alpha_2/dt|)")),
    packed(_gain("robust_gain_2", DEFAULT_TUNED["robust_gain_2"], 0.01, "m/s^2",
                 "Robust gain delta_2 of Eq. (24)", gap=True,
                 note="not given in the paper; the paper preset uses 0.01, the default is tuned")),
    packed(_gain("robust_gain_3", DEFAULT_TUNED["robust_gain_3"], 1.0, "m/s^3",
                 "Robust gain delta_3 of Eq. (30)", gap=True,
                 note="not given in the paper; the paper preset uses 1.0, the default is tuned")),
)

_ADAPTATION = tuple(
    param(_gain(f"adaptation_rate_{i + 1}",
                DEFAULT_TUNED.get(f"adaptation_rate_{i + 1}", PAPER_GAMMA[i]), PAPER_GAMMA[i],
                "(see docs)", f"Adaptation rate Gamma_{i + 1}{i + 1} of Eq. (33) for "
                f"theta_{i + 1} = {THETA_MEANING[i]}", allow_zero=True))
    for i in range(6)
) + (
    param(_gain("aac_adaptation_rate_4", AAC_ADAPTATION_RATE_4, PAPER_GAMMA[3], "(see docs)",
                "AAC only: adaptation rate Gamma_44 of theta_4 that AAC uses in place of "
                "adaptation_rate_4 (before aac_gamma_normalization)", allow_zero=True,
                note="a separate parameter so that AAPPC's adaptation_rate_4 can be tuned "
                     "without moving AAC (docs/CONTROLLER.md)")),
    packed(_gain("adaptation_leakage", 1e-7, 1e-7, "1",
                 "Leakage kappa of Eq. (33) (sigma-modification times h(t))", allow_zero=True)),
) + tuple(derived(f"T_Gamma_{j}", _T_gamma(j)) for j in range(1, 7)) + tuple(
    param(ParamSpec(f"theta_hat_initial_{i + 1}", PAPER_THETA_HAT0[i], THETA_UNITS[i],
                    f"Initial estimate theta_hat_{i + 1}(0) of {THETA_MEANING[i]}",
                    min=-BIG, max=BIG))  # the initial state, not packed
    for i in range(6)
) + (
    packed(ParamSpec(
        "load_estimate_start", "first_state", "",
        "Where theta_hat_4(0) = -f/m comes from (not in the paper): parameter = "
        "theta_hat_initial_4; first_state = the load that holds the first measured state "
        "at zero acceleration with the initial friction estimates, theta_hat_4(0) = "
        "A (P_1 - P_2)/m - (theta_hat_1 v + theta_hat_2 tanh(c_1 v) + theta_hat_3 "
        "(tanh(c_2 v) - tanh(c_3 v)))/m (a bumpless start on an axis at rest under an "
        "unknown load; projected like every update)",
        choices=("parameter", "first_state"), read_only=True, paper="parameter"),
        "theta4_from_state", _flag("load_estimate_start", "first_state")),
)

_PROJECTION = tuple(
    packed(ParamSpec(
        f"theta_min_{i + 1}", PROJECTION_MIN[i], THETA_UNITS[i],
        f"Projection of Eq. (33) (not in the paper): theta_hat_{i + 1} of {THETA_MEANING[i]} "
        f"is kept at or above this after every update (-1e30 = no lower bound)",
        min=-BIG, max=BIG, paper=-BIG,
        note="an adaptive estimate free to leave the physical range drifts (a negative "
             "viscous friction a_1 undamps the axis; docs/CONTROLLER.md)"))
    for i in range(6)
) + tuple(
    packed(ParamSpec(
        f"theta_max_{i + 1}", PROJECTION_MAX[i], THETA_UNITS[i],
        f"Projection of Eq. (33) (not in the paper): theta_hat_{i + 1} of {THETA_MEANING[i]} "
        f"is kept at or below this after every update (1e30 = no upper bound)",
        min=-BIG, max=BIG, paper=BIG))
    for i in range(6)
)

_PPF = tuple(
    (param if which == "initial" else packed)(
        _gain(f"phi{i}_{which}", DEFAULT_TUNED[f"phi{i}_{which}"], paper, unit,
              f"Prescribed performance function Phi_{i}: {label} (Eq. 15)"))
    for i, unit in ((1, "m"), (2, "m/s"), (3, "m/s^2"))
    for which, label, paper in (("initial", "Phi_{}0".format(i), (1e-4, 0.4, 150.0)[i - 1]),
                                ("final", "Phi_{}inf".format(i), (5e-5, 0.2, 50.0)[i - 1]))
) + (
    packed(_gain("ppf_decay_rate", 1.5, 1.5, "1/s", "PPF decay rate c of Eq. (15)"),
           "minus_c", lambda g, _: -g.ppf_decay_rate),
) + tuple(derived(f"phi_delta_{i}", _phi_delta(i)) for i in (1, 2, 3)) + tuple(
    derived(f"minus_c_phi_delta_{i}", _minus_c_phi_delta(i)) for i in (1, 2, 3)) + (
    packed(_gain("h_numerator", 1.0, 1.0, "1/s",
                 "h(t) = h_numerator / (t^2 + h_offset) (Section 4)")),
    packed(_gain("h_offset", 500.0, 500.0, "s^2",
                 "h(t) = h_numerator / (t^2 + h_offset) (Section 4)")),
)

#: The nominal model of ``law.LAW_INPUTS`` the kernel reads, and its products in G_1, G_2 of (9).
_MODEL = tuple(law_input(name) for name in (
    "load_mass", "piston_area", "friction_shape_c1", "friction_shape_c2", "friction_shape_c3",
    "chamber1_volume", "chamber2_volume", "bulk_modulus", "supply_pressure", "return_pressure",
    "valve_command_limit", "sample_time")) + (
    derived("beta_A2", lambda g, _: g.bulk_modulus * g.piston_area * g.piston_area),
    derived("kq_A_beta_over_m",
            lambda g, _: g.flow_gain * g.piston_area * g.bulk_modulus / g.load_mass),
)


def _initial_inside_projection(values: Mapping[str, object]) -> "str | None":
    for i in range(1, 7):
        low, high = values[f"theta_min_{i}"], values[f"theta_max_{i}"]
        start = values[f"theta_hat_initial_{i}"]
        if not low <= start <= high:  # type: ignore[operator]
            return (f"inconsistent parameters: 'theta_hat_initial_{i}' = {start!r} lies outside "
                    f"the projection ['theta_min_{i}', 'theta_max_{i}'] = [{low!r}, {high!r}]")
    return None


#: The one declaration of AAPPC and AAC: their parameters (beside ``law.LAW_INPUTS``) with the
#: PPF and projection rules, their gains value and the packed vector of :func:`aappc_step`.
AAPPC_TABLE = LawTable(
    "AAPPCGains", _STRUCTURE + _GAINS + _ADAPTATION + _PROJECTION + _PPF + _MODEL,
    module=__name__, title="AAPPC (Eqs. 12-33) and AAC",
    rules=tuple(less_than(f"phi{i}_final", f"phi{i}_initial") for i in (1, 2, 3))
    + tuple(less_than(f"theta_min_{i}", f"theta_max_{i}") for i in range(1, 7))
    + (_initial_inside_projection,))
AAPPC_PARAMS = AAPPC_TABLE.params
AAPPCGains = AAPPC_TABLE.gains
#: The packed gains vector (the table's order): flags (1.0 / 0.0), values and products of
#: values named after the paper's symbols.
GAINS = AAPPC_TABLE.keys
#: The entries the kernel reads, in the order of its position constants (the lane kernel,
#: ppc_controller.aappc_lanes, unpacks the same)
KERNEL_ENTRIES = (
    "prescribed", "scale_z", "use_eps", "clamp", "minus_c", "theta4_from_state", "implicit",
    "phi_delta_1", "phi_delta_2", "phi_delta_3", "phi1_final", "phi2_final", "phi3_final",
    "minus_c_phi_delta_1", "minus_c_phi_delta_2", "minus_c_phi_delta_3",
    "omega_k_1", "omega_k_2", "omega_k_3", "h_numerator", "h_offset", "load_mass",
    "piston_area", "filter_gain_1", "filter_robust_gain_1", "filter_gain_2",
    "filter_robust_gain_2", "friction_shape_c1", "friction_shape_c2", "friction_shape_c3",
    "robust_gain_2", "robust_gain_3", "chamber1_volume", "chamber2_volume", "beta_A2",
    "bulk_modulus", "supply_pressure", "return_pressure", "kq_A_beta_over_m",
    "valve_command_limit", "adaptation_leakage", "T_Gamma_1", "T_Gamma_2", "T_Gamma_3",
    "T_Gamma_4", "T_Gamma_5", "T_Gamma_6", "sample_time")
(_PRESCRIBED, _SCALE_Z, _USE_EPS, _CLAMP, _MINUS_C, _TH4_STATE, _IMPLICIT, _D1, _D2, _D3, _F1,
 _F2, _F3, _CD1, _CD2, _CD3, _WK1, _WK2, _WK3, _HN, _HO, _M, _AREA, _FG1, _FR1, _FG2, _FR2,
 _C1, _C2, _C3, _RG2, _RG3, _V01, _V02, _BA2, _BETA, _PS, _PR, _KABM, _LIM, _LEAK, _TG1, _TG2,
 _TG3, _TG4, _TG5, _TG6, _TS) = AAPPC_TABLE.index(*KERNEL_ENTRIES)
#: theta_min_j and theta_max_j are read as start + j (projection of (33))
THETA_MIN_AT = _TMIN = AAPPC_TABLE.block(*(f"theta_min_{j}" for j in range(1, 7)))
THETA_MAX_AT = _TMAX = AAPPC_TABLE.block(*(f"theta_max_{j}" for j in range(1, 7)))
#: The running state: theta_hat (33), alpha_if (13), eps_i of the previous sample, whether
#: sample 0 was computed, samples computed with a clamped chi_i, time of the last one counted.
STATE = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "alpha1f", "alpha2f",
         "eps1_prev", "eps2_prev", "started", "bound_violations", "counted_at")
_TH, _A1F, _A2F, _E1P, _E2P, _STARTED, _VIOL, _COUNTED = 0, 6, 7, 8, 9, 10, 11, 12


@njit(cache=True, error_model="numpy", inline="always")
def transformed(prescribed, clamp, z, phi, dphi):
    """``(x_i, b_i, B_i, B_i', status)`` (docs/CONTROLLER.md, interpretation 1) for one error:
    status 0 inside its bound; 1 a violated bound, 2 a non-finite ratio (a fault: NaNs
    returned); 3 with clamp, chi_i clamped (to be counted). Scalars in and out: a kernel helper
    that takes no array costs no reference counting where it is inlined."""
    chi = z / phi
    if not prescribed:
        return z, 1.0, 1.0, 0.0, 0
    if not -1.0 < chi < 1.0:
        if not clamp or not math.isfinite(chi):
            return chi, math.nan, math.nan, math.nan, 1 if math.isfinite(chi) else 2
        chi = math.copysign(CHI_CLAMP, chi)
        return chi, 1.0 - chi * chi, phi, dphi, 3
    return chi, 1.0 - chi * chi, phi, dphi, 0


@njit(cache=True, error_model="numpy", inline="always")
def _bound_status(s, fault, t, index, status, chi, z, phi):
    """Act on a non-zero status of :func:`transformed`: a fault recorded (True: the law
    stops), a clamped sample counted once per instant. Called only then: each array argument
    of an inlined call costs a reference count where it is called."""
    if status == 3:
        if s[_COUNTED] != t:
            s[_COUNTED] = t
            s[_VIOL] += 1.0
        return False
    if status == 0:
        return False
    fault[0] = float(status)
    fault[1], fault[2], fault[3], fault[4] = index, chi, z, phi
    return True


@njit(cache=True, error_model="numpy", inline="always")
def robust_term(x, delta, bound, b, h):
    """``-x delta^2 / (x delta tanh(x/h) + B b h)``: Eqs. (24), (30); with ``B b = 1`` the
    robust term of filter (13)."""
    return -x * delta * delta / (x * delta * vtanh(x / h) + bound * b * h)


@njit(cache=True, error_model="numpy", inline="always")
def command_filter(implicit, ts, alpha, previous_eps, started, alpha_f, gain, robust_gain, h):
    """Command filter (13) of stage i: ``(alpha_i, eps_i, alpha_if', alpha_if)``, alpha_i less
    the previous sample's eps_i ``previous_eps`` (0 without ``previous_sample``);
    alpha_if(0) = alpha_i(0) at sample 0. Backward Euler (``implicit``): alpha_if of this
    sample is updated from this sample's alpha_i first, ``(alpha_if + T (omega_i alpha_i +
    robust)) / (1 + T omega_i)`` with the robust term of the previous sample's eps_i
    (explicit), so alpha_if' is its increment over the sample just ended; forward Euler
    updates it after the sample (end of the step). Scalars only (see :func:`transformed`)."""
    alpha -= previous_eps
    if not started:
        alpha_f = alpha
    elif implicit:
        robust = robust_term(alpha_f - alpha, robust_gain, 1.0, 1.0, h)
        alpha_f = (alpha_f + ts * (gain * alpha + robust)) / (1.0 + ts * gain)
    eps = alpha_f - alpha
    return alpha, eps, -gain * eps + robust_term(eps, robust_gain, 1.0, 1.0, h), alpha_f


@njit(cache=True, error_model="numpy")
def aappc_step(g, s, d, fault, t, y, v, p1, p2, r, r_dot, r_ddot):
    """Valve command [V] of AAPPC / AAC at sample time ``t`` (Eqs. 12-33; docs/CONTROLLER.md)."""
    fault[0] = 0.0
    m = g[_M]
    scale_z, use_eps, started = g[_SCALE_Z] != 0.0, g[_USE_EPS] != 0.0, s[_STARTED] != 0.0
    prescribed, clamp = g[_PRESCRIBED] != 0.0, g[_CLAMP] != 0.0
    implicit, ts = g[_IMPLICIT] != 0.0, g[_TS]
    # Eq. (15) prescribed performance functions and h(t)
    e = vexp(g[_MINUS_C] * t)
    phi1 = g[_D1] * e + g[_F1]
    phi2 = g[_D2] * e + g[_F2]
    phi3 = g[_D3] * e + g[_F3]
    h = g[_HN] / (t * t + g[_HO])
    zeta3 = g[_AREA] * (p1 - p2) / m
    # Eq. (12), (16): z_1; x_i, b_i, bound B_i and B_i'
    z1 = y - r
    x1, b1, bound1, bound1_dot, status = transformed(prescribed, clamp, z1, phi1, g[_CD1] * e)
    if status != 0 and _bound_status(s, fault, t, 1.0, status, x1, z1, phi1):
        return math.nan
    scale1 = bound1 if scale_z else 1.0  # gain_scaling
    # Eq. (19): alpha_1
    alpha1 = r_dot + x1 * bound1_dot - g[_WK1] * b1 * x1 * scale1
    alpha1, eps1, da1f, s[_A1F] = command_filter(implicit, ts, alpha1, s[_E1P] if use_eps else 0.0,
                                          started, s[_A1F], g[_FG1], g[_FR1], h)
    # Eq. (12), (16): z_2
    z2 = v - s[_A1F]
    x2, b2, bound2, bound2_dot, status = transformed(prescribed, clamp, z2, phi2, g[_CD2] * e)
    if status != 0 and _bound_status(s, fault, t, 2.0, status, x2, z2, phi2):
        return math.nan
    # Eq. (11): H_1 (regressor of theta_1..theta_4)
    h11 = v / m
    h12 = vtanh(g[_C1] * v) / m
    h13 = (vtanh(g[_C2] * v) - vtanh(g[_C3] * v)) / m
    if not started and g[_TH4_STATE] != 0.0:  # load_estimate_start = first_state
        s[3] = min(max(zeta3 - (s[0] * h11 + s[1] * h12 + s[2] * h13), g[_TMIN + 3]), g[_TMAX + 3])
    th1, th2, th3, th4, th5, th6 = s[0], s[1], s[2], s[3], s[4], s[5]
    th_h1 = th1 * h11 + th2 * h12 + th3 * h13 + th4
    alpha2s = robust_term(x2, g[_RG2], bound2, b2, h)  # Eq. (24)
    scale2 = bound2 if scale_z else 1.0
    # Eq. (23): alpha_2
    alpha2 = (th_h1 + da1f + x2 * bound2_dot - g[_WK2] * b2 * x2 * scale2
              - bound2 * bound2 * x1 * b2 / (bound1 * b1) + alpha2s)
    alpha2, eps2, da2f, s[_A2F] = command_filter(implicit, ts, alpha2, s[_E2P] if use_eps else 0.0,
                                          started, s[_A2F], g[_FG2], g[_FR2], h)
    # z_3
    z3 = zeta3 - s[_A2F]
    x3, b3, bound3, bound3_dot, status = transformed(prescribed, clamp, z3, phi3, g[_CD3] * e)
    if status != 0 and _bound_status(s, fault, t, 3.0, status, x3, z3, phi3):
        return math.nan
    # Eq. (9): G_2, G_3 with the controller's model volumes V_1, V_2
    area = g[_AREA]
    vol1 = g[_V01] + area * y
    vol2 = g[_V02] - area * y
    inv_v = 1.0 / vol1 + 1.0 / vol2
    g2 = g[_BA2] * inv_v * v / m
    g3 = g[_BETA] * inv_v * zeta3
    th_h2 = th5 * g3 + th6  # H_2 = [0,0,0,0,G_3,1], Eq. (11)
    u_s = robust_term(x3, g[_RG3], bound3, b3, h)  # Eq. (30)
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
    # Eq. (13): filters, forward Euler (backward Euler: updated in command_filter)
    if not implicit:
        s[_A1F] += ts * da1f
        s[_A2F] += ts * da2f
    s[_E1P], s[_E2P] = eps1, eps2
    s[_STARTED] = 1.0
    return u_applied
