"""AAPPC, the adaptive full-state prescribed performance controller (Eqs. 12-33), and AAC.

The core holds only the mathematics and its state; it does not import rclpy. It implements
:class:`ppc_controller.law.ControlLaw`. Interpretations the paper's text forces (derivations
in docs/CONTROLLER.md):

* **Two laws, one code path.** Every formula is written in the transformed errors ``x_i``,
  barrier factors ``b_i`` and bounds ``B_i``. AAPPC: ``x_i = chi_i = z_i/Phi_i`` (16),
  ``b_i = 1 - chi_i^2``, ``B_i = Phi_i(t)`` (15), ``B_i' = Phi_i'(t)``. AAC ("without PPFs",
  :class:`AAC`): ``x_i = z_i``, ``b_i = 1``, ``B_i = 1``, ``B_i' = 0``, which is the same
  design with the barrier Lyapunov terms ``ln(1/(1 - chi_i^2))/2`` replaced by ``z_i^2/2``.
  AAC keeps every other term and gain. Its chi_i are still reported against the same
  Phi_i(t) so the two can be compared, but they never fault.
* **Gain scaling.** ``gain_scaling = 'chi'`` is Eqs. (19)/(23)/(29) literally:
  ``-omega_i k_i b_i x_i``. ``'z'`` multiplies that term by ``B_i`` (so it acts on
  ``z_i``): ``dL/dt`` keeps the form of (31) with ``omega_i k_i chi_i^2`` in place of
  ``omega_i k_i chi_i^2 / Phi_i``, so the stability argument is unchanged.
* **Algebraic loop.** alpha_i contains ``-eps_i`` with ``eps_i = alpha_if - alpha_i``
  (13), (19), (23): taken literally alpha_i cancels out. ``filter_error_feedback`` picks
  the sampled resolution: ``previous_sample`` uses ``eps_i`` of sample ``k-1``; ``none``
  drops the term.
* **Valve branch.** G_1 depends on sg(u) (7), (9). The branch is chosen by the sign of
  the numerator of (29), which is the sign of u because G_1 > 0 on both branches.
* **Discretisation.** Command filters (13) and the adaptation law (33) are integrated
  with forward Euler at the sample time; alpha_if' in (23), (29) is the right-hand side
  of (13) at sample ``k`` (not a numerical derivative). alpha_if(0) = alpha_i(0).
* **Signs of theta_4, theta_6.** The code follows (10)/(11): ``-theta^T H_1`` with
  ``H_1[3] = +1``, so theta_4 estimates ``-f/m`` and theta_6 estimates ``-D_2``.
* r'' (Assumption 1) is not used by the law: alpha_1f' comes from filter (13).

Parameter names for the paper's clashing symbols (omega_i and gamma_i are used twice):

=====================  ===============  ==============================================
paper symbol            equation         parameter
=====================  ===============  ==============================================
omega_i (filter)        (13)             ``filter_gain_i``          [1/s]
gamma_i (filter)        (13)             ``filter_robust_gain_i``   [units of alpha_i']
omega_i (control)       (19),(23),(29)   ``control_weight_i``       [1]
k_i                     (19),(23),(29)   ``k_i``                    [1/s]
delta_2, delta_3        (24),(30)        ``robust_gain_2``, ``robust_gain_3``
Gamma = diag(...)       (33)             ``adaptation_rate_1..6``
kappa                   (33)             ``adaptation_leakage``
Phi_i0, Phi_i_inf, c    (15)             ``phi<i>_initial``, ``phi<i>_final``, ``ppf_decay_rate``
h(t) = 1/(t^2 + 500)    (13),(24),(30)   ``h_numerator / (t^2 + h_offset)``
theta_hat(0)            Section 4        ``theta_hat_initial_1..6``
=====================  ===============  ==============================================

Defaults are the tuned ``default`` preset (:data:`DEFAULT_TUNED`, from ``scripts/tune.py``,
see docs/REPRODUCTION.md); ``paper`` values are the printed ones.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping

from axis_common.paramspec import ParamGroup, ParamSpec, less_than
from .law import (FAULT_BOUND, FAULT_NONFINITE, ControllerFault, LawInputs, check_law_class,
                  gains_from_values)

__all__ = ["AAPPC", "AAC", "AAPPCGains", "AAPPCState", "AAPPC_PARAMS", "DEFAULT_TUNED",
           "PAPER_THETA_HAT0", "PAPER_GAMMA", "THETA_MEANING", "THETA_UNITS"]

BIG = 1e30

# --------------------------------------------------------------------------- declarations
#: Printed values (Section 4).
PAPER_THETA_HAT0 = (2000.0, 1.0, 1.0, 0.0, 1e-13, 0.0)
PAPER_GAMMA = (4e7, 2e4, 7e5, 70.0, 5e-10, 1e6)
THETA_MEANING = ("a_1 [N s/m]", "a_2 [N]", "a_3 [N]", "-D_1 = -f/m [m/s^2] (sign: Eq. 10/11)",
                 "C_t [m^5/(N s)]", "-D_2 [m/s^3] (sign: Eq. 10/11)")
THETA_UNITS = ("N s/m", "N", "N", "m/s^2", "m^5/(N s)", "m/s^3")

#: Tuned default preset: values from scripts/tune.py (see docs/REPRODUCTION.md, "Tuning").
DEFAULT_TUNED = {
    "k1": 431.0,
    "k2": 194.0,
    "k3": 262.0,
    "control_weight_1": 2.0,
    "control_weight_2": 2.0,
    "control_weight_3": 2.0,
    "filter_gain_1": 2000.0,
    "filter_gain_2": 2000.0,
    "robust_gain_2": 0.0766,
    "robust_gain_3": 0.558,
    "phi1_initial": 0.000142,
    "phi1_final": 7.1e-05,
    "phi2_initial": 0.137,
    "phi2_final": 0.0685,
    "phi3_initial": 147.0,
    "phi3_final": 49.0,
    "adaptation_rate_1": 21100000.0,
    "adaptation_rate_2": 130000.0,
    "adaptation_rate_3": 1200000.0,
    "adaptation_rate_4": 375.0,
    "adaptation_rate_5": 0.0,
    "adaptation_rate_6": 1700000.0,
}


def _gain(name: str, default: float, paper: float, unit: str, description: str,
          note: str = "", allow_zero: bool = False, gap: bool = False) -> ParamSpec:
    return ParamSpec(name, default, unit, description, min=0.0, min_exclusive=not allow_zero,
                     max=BIG, paper=paper, note=note, gap=gap)


_STRUCTURE = (
    ParamSpec("gain_scaling", "z", "",
              "Where k_i acts: 'chi' = literal -omega_i k_i (1-chi_i^2) chi_i; 'z' = the same term times "
              "Phi_i(t), i.e. on z_i (keeps the Lyapunov argument, see docs)",
              choices=("z", "chi"), read_only=True, paper="chi",
              note="the literal chi scaling gives a position gain k1 w1/Phi1 = 1e7 1/s (docs/CONTROLLER.md)"),
    ParamSpec("filter_error_feedback", "none", "",
              "Algebraic loop of Eqs. (19)/(23): previous_sample = use eps_i of sample k-1 in alpha_i; "
              "none = drop the -eps_i term", choices=("previous_sample", "none"), read_only=True, paper="previous_sample",
              note="previous_sample is marginally stable at filter_gain * sample_time = 1 (docs)"),
    ParamSpec("bound_policy", "fault", "",
              "AAPPC: what a violated prescribed bound (|chi_i| >= 1) does. fault = stop with a "
              "controller fault (the paper's claim is that it never happens; the reproduction "
              "uses this); clamp = go on with chi_i clamped just inside +-1 (|chi_i| = "
              "1 - 1e-6 in the law) and count the clamped samples in the diagnostics "
              "(bound_violations)", choices=("fault", "clamp")),
    ParamSpec("aac_gamma_normalization", "final_bounds", "",
              "AAC only: adaptation rates used by AAC. final_bounds = Gamma_jj / Phi_2inf^2 (j <= 4) and "
              "Gamma_jj / Phi_3inf^2 (j = 5, 6), the rates AAPPC's law (33) has in steady state; "
              "none = the printed Gamma unchanged (diverges in SI, see docs)",
              choices=("final_bounds", "none"), read_only=True),
)

_GAINS = tuple(
    _gain(f"k{i}", DEFAULT_TUNED[f"k{i}"], p, "1/s", f"Stabilising gain k_{i} (Eq. {eq})")
    for i, p, eq in ((1, 500.0, 19), (2, 300.0, 23), (3, 200.0, 29))
) + tuple(
    _gain(f"control_weight_{i}", DEFAULT_TUNED[f"control_weight_{i}"], 2.0, "1",
          f"Control weight omega_{i} of Eq. {eq} (multiplies k_{i})")
    for i, eq in ((1, 19), (2, 23), (3, 29))
) + (
    _gain("filter_gain_1", DEFAULT_TUNED["filter_gain_1"], 2000.0, "1/s",
          "Command-filter gain omega_1 of Eq. (13) for alpha_1"),
    _gain("filter_gain_2", DEFAULT_TUNED["filter_gain_2"], 2000.0, "1/s",
          "Command-filter gain omega_2 of Eq. (13) for alpha_2"),
    _gain("filter_robust_gain_1", 1e-4, 1e-4, "m/s^2",
          "Command-filter robust gain gamma_1 of Eq. (13) (bound on |d alpha_1/dt|)"),
    _gain("filter_robust_gain_2", 1e-4, 1e-4, "m/s^3",
          "Command-filter robust gain gamma_2 of Eq. (13) (bound on |d alpha_2/dt|)"),
    _gain("robust_gain_2", DEFAULT_TUNED["robust_gain_2"], 0.01, "m/s^2",
          "Robust gain delta_2 of Eq. (24)", gap=True,
          note="not given in the paper; the paper preset uses 0.01, the default is tuned"),
    _gain("robust_gain_3", DEFAULT_TUNED["robust_gain_3"], 1.0, "m/s^3",
          "Robust gain delta_3 of Eq. (30)", gap=True,
          note="not given in the paper; the paper preset uses 1.0, the default is tuned"),
)

_ADAPTATION = tuple(
    _gain(f"adaptation_rate_{i + 1}", DEFAULT_TUNED.get(f"adaptation_rate_{i + 1}", PAPER_GAMMA[i]),
          PAPER_GAMMA[i], "(see docs)",
          f"Adaptation rate Gamma_{i + 1}{i + 1} of Eq. (33) for theta_{i + 1} = {THETA_MEANING[i]}",
          allow_zero=True)
    for i in range(6)
) + (
    _gain("adaptation_leakage", 1e-7, 1e-7, "1", "Leakage kappa of Eq. (33) (sigma-modification times h(t))",
          allow_zero=True),
) + tuple(
    ParamSpec(f"theta_hat_initial_{i + 1}", PAPER_THETA_HAT0[i], THETA_UNITS[i],
              f"Initial estimate theta_hat_{i + 1}(0) of {THETA_MEANING[i]}", min=-BIG, max=BIG)
    for i in range(6)
)

_PPF = tuple(
    _gain(f"phi{i}_{which}", DEFAULT_TUNED[f"phi{i}_{which}"], paper, unit,
          f"Prescribed performance function Phi_{i}: {label} (Eq. 15)")
    for i, unit in ((1, "m"), (2, "m/s"), (3, "m/s^2"))
    for which, label, paper in (("initial", "Phi_{}0".format(i), (1e-4, 0.4, 150.0)[i - 1]),
                                ("final", "Phi_{}inf".format(i), (5e-5, 0.2, 50.0)[i - 1]))
) + (
    _gain("ppf_decay_rate", 1.5, 1.5, "1/s", "PPF decay rate c of Eq. (15)"),
    _gain("h_numerator", 1.0, 1.0, "1/s", "h(t) = h_numerator / (t^2 + h_offset) (Section 4)"),
    _gain("h_offset", 500.0, 500.0, "s^2", "h(t) = h_numerator / (t^2 + h_offset) (Section 4)"),
)

#: The parameters of AAPPC and AAC (beside ``law.LAW_INPUTS``), with the PPF rules.
AAPPC_PARAMS = ParamGroup(
    "ppc_controller", _STRUCTURE + _GAINS + _ADAPTATION + _PPF,
    rules=tuple(less_than(f"phi{i}_final", f"phi{i}_initial") for i in (1, 2, 3)),
    title="AAPPC (Eqs. 12-33) and AAC",
)


@dataclasses.dataclass(frozen=True, slots=True)
class AAPPCGains(LawInputs):
    """Every value AAPPC/AAC is configured with; attribute = parameter name (immutable)."""

    gain_scaling: str
    filter_error_feedback: str
    bound_policy: str
    aac_gamma_normalization: str
    k1: float
    k2: float
    k3: float
    control_weight_1: float
    control_weight_2: float
    control_weight_3: float
    filter_gain_1: float
    filter_gain_2: float
    filter_robust_gain_1: float
    filter_robust_gain_2: float
    robust_gain_2: float
    robust_gain_3: float
    adaptation_rate_1: float
    adaptation_rate_2: float
    adaptation_rate_3: float
    adaptation_rate_4: float
    adaptation_rate_5: float
    adaptation_rate_6: float
    adaptation_leakage: float
    theta_hat_initial_1: float
    theta_hat_initial_2: float
    theta_hat_initial_3: float
    theta_hat_initial_4: float
    theta_hat_initial_5: float
    theta_hat_initial_6: float
    phi1_initial: float
    phi1_final: float
    phi2_initial: float
    phi2_final: float
    phi3_initial: float
    phi3_final: float
    ppf_decay_rate: float
    h_numerator: float
    h_offset: float


@dataclasses.dataclass(frozen=True, slots=True)
class _Coefficients:
    """Products of gains the law uses every sample, computed once per value set (named after
    the paper's symbols; each is evaluated exactly as the per-sample expression would be)."""

    scale_z: bool             # gain_scaling == 'z'
    use_eps: bool             # filter_error_feedback == 'previous_sample'
    minus_c: float            # -c of Eq. (15)
    phi_delta: tuple          # Phi_i0 - Phi_iinf, Eq. (15)
    minus_c_phi_delta: tuple  # -c (Phi_i0 - Phi_iinf): Phi_i' = this * exp(-c t), Eq. (15)
    omega_k: tuple            # omega_i k_i of Eqs. (19), (23), (29)
    kq_A_beta_over_m: float   # k_q A beta_e / m, G_1 of Eq. (9)
    beta_A2: float            # beta_e A^2, G_2 of Eq. (9)
    T_Gamma: tuple            # T Gamma_jj: forward-Euler step of Eq. (33)


def _coefficients(g: AAPPCGains, prescribed: bool) -> _Coefficients:
    gamma = (g.adaptation_rate_1, g.adaptation_rate_2, g.adaptation_rate_3,
             g.adaptation_rate_4, g.adaptation_rate_5, g.adaptation_rate_6)
    if not prescribed and g.aac_gamma_normalization == "final_bounds":
        # AAC is driven by z_i where AAPPC's (33) is driven by chi_i/Phi_i = z_i/Phi_i^2.
        gamma = (tuple(rate / g.phi2_final ** 2 for rate in gamma[:4])
                 + tuple(rate / g.phi3_final ** 2 for rate in gamma[4:]))
    delta = (g.phi1_initial - g.phi1_final, g.phi2_initial - g.phi2_final,
             g.phi3_initial - g.phi3_final)
    return _Coefficients(
        scale_z=g.gain_scaling == "z",
        use_eps=g.filter_error_feedback == "previous_sample",
        minus_c=-g.ppf_decay_rate,
        phi_delta=delta,
        minus_c_phi_delta=tuple(-g.ppf_decay_rate * d for d in delta),
        omega_k=(g.control_weight_1 * g.k1, g.control_weight_2 * g.k2, g.control_weight_3 * g.k3),
        kq_A_beta_over_m=g.flow_gain * g.piston_area * g.bulk_modulus / g.load_mass,
        beta_A2=g.bulk_modulus * g.piston_area * g.piston_area,
        T_Gamma=tuple(g.sample_time * rate for rate in gamma),
    )


@dataclasses.dataclass(slots=True)
class AAPPCState:
    """The law's running state: estimates theta_hat (33), filter outputs alpha_if (13), the
    filter errors eps_i of the previous sample, and whether sample 0 has been computed."""

    theta_hat: list
    alpha1f: float = 0.0
    alpha2f: float = 0.0
    eps1_prev: float = 0.0
    eps2_prev: float = 0.0
    started: bool = False
    bound_violations: int = 0  # samples computed with a clamped chi_i (bound_policy = clamp)
    counted_at: float = math.nan  # time of the last sample counted there

    @classmethod
    def initial(cls, gains: AAPPCGains) -> "AAPPCState":
        return cls([gains.theta_hat_initial_1, gains.theta_hat_initial_2, gains.theta_hat_initial_3,
                    gains.theta_hat_initial_4, gains.theta_hat_initial_5, gains.theta_hat_initial_6])


_DIAGNOSTICS = (
    ("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"), ("z3", "m/s^2"),
    ("chi1", "1"), ("chi2", "1"), ("chi3", "1"), ("Phi1", "m"), ("Phi2", "m/s"), ("Phi3", "m/s^2"),
) + tuple((f"theta{i + 1}", THETA_UNITS[i]) for i in range(6)) + (
    ("alpha1", "m/s"), ("alpha2", "m/s^2"), ("alpha1f", "m/s"), ("alpha2f", "m/s^2"),
    ("eps1", "m/s"), ("eps2", "m/s^2"), ("bound_violations", "1"),
)
#: |chi_i| a violated bound is clamped to with bound_policy = clamp
CHI_CLAMP = 1.0 - 1e-6


class AAPPC:
    """AAPPC control law (Eqs. 12-33) with its filter and adaptation state.

    Parameters
    ----------
    params : mapping
        A complete value set of ``registry.core_group('aappc')`` (``law.LAW_INPUTS`` and
        :data:`AAPPC_PARAMS`; a ``controller_type`` entry must name this law).

    Attributes
    ----------
    gains : AAPPCGains
        The value set in use (swapped whole by :meth:`update_params`).
    state : AAPPCState
        theta_hat, alpha_1f, alpha_2f, eps_i of the previous sample (reset by :meth:`reset`).
    diagnostics : tuple of float
        After :meth:`compute`: the values of :attr:`DIAGNOSTICS`.
    """

    controller_type = "aappc"
    SUMMARY = "adaptive full-state prescribed performance control (Eqs. 12-33)"
    PARAMS = AAPPC_PARAMS
    DIAGNOSTICS = _DIAGNOSTICS
    BOUND_RATIOS = ("chi1", "chi2", "chi3")
    #: AAPPC: the errors are transformed by the PPFs (16) and |chi_i| >= 1 is a fault.
    ENFORCES_BOUNDS = True

    def __init__(self, params: Mapping[str, object]):
        self.update_params(params)
        self.reset()

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated, all-or-nothing); state is kept."""
        gains = gains_from_values(AAPPCGains, type(self), values)
        coefficients = _coefficients(gains, self.ENFORCES_BOUNDS)
        self.gains, self._coef = gains, coefficients

    def reset(self) -> None:
        """theta_hat back to theta_hat_initial, filters restart at sample 0's alpha_i."""
        self.state = AAPPCState.initial(self.gains)
        self.diagnostics: tuple = ()

    def ppf(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Phi_i(t) and Phi_i'(t), Eq. (15)."""
        g, c = self.gains, self._coef
        e = math.exp(c.minus_c * t)
        final = (g.phi1_final, g.phi2_final, g.phi3_final)
        return (tuple(d * e + f for d, f in zip(c.phi_delta, final)),
                tuple(cd * e for cd in c.minus_c_phi_delta))

    def compute(self, t: float, y: float, v: float, p1: float, p2: float,
                r: float, r_dot: float, r_ddot: float) -> float:
        """Valve command for the sample at time ``t`` [s]; advances the internal state.

        Raises
        ------
        ControllerFault
            |chi_i| >= 1 (AAPPC), or a non-finite value anywhere.
        """
        tanh = math.tanh
        g, c, st = self.gains, self._coef, self.state
        prescribed = self.ENFORCES_BOUNDS
        m = g.load_mass
        # Eq. (15) prescribed performance functions and h(t)
        e = math.exp(c.minus_c * t)
        d1, d2, d3 = c.phi_delta
        phi1 = d1 * e + g.phi1_final
        phi2 = d2 * e + g.phi2_final
        phi3 = d3 * e + g.phi3_final
        h = g.h_numerator / (t * t + g.h_offset)
        zeta3 = g.piston_area * (p1 - p2) / m
        wk1, wk2, wk3 = c.omega_k
        # Eq. (12), (16): z_1; x_i, b_i, bound B_i and B_i' (see the module docstring)
        z1 = y - r
        chi1 = z1 / phi1
        if prescribed:
            if not -1.0 < chi1 < 1.0:
                chi1 = self._violated(t, 1, chi1, z1, phi1)
            x1, b1, bound1, bound1_dot = chi1, 1.0 - chi1 * chi1, phi1, c.minus_c_phi_delta[0] * e
        else:
            x1, b1, bound1, bound1_dot = z1, 1.0, 1.0, 0.0
        scale1 = bound1 if c.scale_z else 1.0  # gain_scaling
        # Eq. (19): alpha_1
        alpha1 = r_dot + x1 * bound1_dot - wk1 * b1 * x1 * scale1
        if c.use_eps:
            alpha1 -= st.eps1_prev
        if not st.started:
            st.alpha1f = alpha1  # alpha_1f(0) = alpha_1(0), Eq. (13)
        eps1 = st.alpha1f - alpha1
        gamma1 = g.filter_robust_gain_1  # gamma_1 of Eq. (13)
        da1f = -g.filter_gain_1 * eps1 - eps1 * gamma1 * gamma1 / (eps1 * gamma1 * tanh(eps1 / h) + h)
        # Eq. (12), (16): z_2
        z2 = v - st.alpha1f
        chi2 = z2 / phi2
        if prescribed:
            if not -1.0 < chi2 < 1.0:
                chi2 = self._violated(t, 2, chi2, z2, phi2)
            x2, b2, bound2, bound2_dot = chi2, 1.0 - chi2 * chi2, phi2, c.minus_c_phi_delta[1] * e
        else:
            x2, b2, bound2, bound2_dot = z2, 1.0, 1.0, 0.0
        # Eq. (11): H_1 (regressor of theta_1..theta_4)
        h11 = v / m
        h12 = tanh(g.friction_shape_c1 * v) / m
        h13 = (tanh(g.friction_shape_c2 * v) - tanh(g.friction_shape_c3 * v)) / m
        th1, th2, th3, th4, th5, th6 = st.theta_hat
        th_h1 = th1 * h11 + th2 * h12 + th3 * h13 + th4
        delta2 = g.robust_gain_2  # delta_2 of Eq. (24)
        alpha2s = -x2 * delta2 * delta2 / (x2 * delta2 * tanh(x2 / h) + bound2 * b2 * h)  # Eq. (24)
        scale2 = bound2 if c.scale_z else 1.0
        # Eq. (23): alpha_2
        alpha2 = (th_h1 + da1f + x2 * bound2_dot - wk2 * b2 * x2 * scale2
                  - bound2 * bound2 * x1 * b2 / (bound1 * b1) + alpha2s)
        if c.use_eps:
            alpha2 -= st.eps2_prev
        if not st.started:
            st.alpha2f = alpha2
        eps2 = st.alpha2f - alpha2
        gamma2 = g.filter_robust_gain_2  # gamma_2 of Eq. (13)
        da2f = -g.filter_gain_2 * eps2 - eps2 * gamma2 * gamma2 / (eps2 * gamma2 * tanh(eps2 / h) + h)
        # z_3
        z3 = zeta3 - st.alpha2f
        chi3 = z3 / phi3
        if prescribed:
            if not -1.0 < chi3 < 1.0:
                chi3 = self._violated(t, 3, chi3, z3, phi3)
            x3, b3, bound3, bound3_dot = chi3, 1.0 - chi3 * chi3, phi3, c.minus_c_phi_delta[2] * e
        else:
            x3, b3, bound3, bound3_dot = z3, 1.0, 1.0, 0.0
        # Eq. (9): G_2, G_3 with the controller's model volumes V_1, V_2
        area = g.piston_area
        vol1 = g.chamber1_volume + area * y
        vol2 = g.chamber2_volume - area * y
        inv_v = 1.0 / vol1 + 1.0 / vol2
        g2 = c.beta_A2 * inv_v * v / m
        g3 = g.bulk_modulus * inv_v * zeta3
        th_h2 = th5 * g3 + th6  # H_2 = [0,0,0,0,G_3,1], Eq. (11)
        delta3 = g.robust_gain_3  # delta_3 of Eq. (30)
        u_s = -x3 * delta3 * delta3 / (x3 * delta3 * tanh(x3 / h) + bound3 * b3 * h)  # Eq. (30)
        scale3 = bound3 if c.scale_z else 1.0
        # Eq. (29): numerator; u = numerator / G_1
        num = (g2 + th_h2 + da2f + x3 * bound3_dot - wk3 * b3 * x3 * scale3 + u_s
               - bound3 * bound3 * x2 * b3 / (bound2 * b2))
        if num >= 0.0:  # sg(u) = 1: S_1, S_2 of Eq. (7)
            S1 = math.sqrt(abs(g.supply_pressure - p1))
            S2 = math.sqrt(abs(p2 - g.return_pressure))
        else:
            S1 = math.sqrt(abs(p1 - g.return_pressure))
            S2 = math.sqrt(abs(g.supply_pressure - p2))
        g1 = c.kq_A_beta_over_m * (S1 / vol1 + S2 / vol2)  # G_1, Eq. (9)
        u = num / g1
        lim = g.valve_command_limit
        u_applied = lim if u > lim else (-lim if u < -lim else u)
        if not (math.isfinite(u) and math.isfinite(alpha2) and math.isfinite(da2f)):
            raise ControllerFault(t, 0, f"non-finite value (u={u!r}, alpha2={alpha2!r}, G1={g1!r})",
                                  FAULT_NONFINITE)
        # chi_i as measured (z_i / Phi_i, also when the law went on with a clamped one)
        self.diagnostics = (u_applied, u, z1, z2, z3, z1 / phi1, z2 / phi2, z3 / phi3,
                            phi1, phi2, phi3,
                            th1, th2, th3, th4, th5, th6,
                            alpha1, alpha2, st.alpha1f, st.alpha2f, eps1, eps2,
                            float(st.bound_violations))
        # Eq. (33): adaptation, forward Euler over one sample (regressors H_1 w_2, H_2 w_3)
        w2 = x2 / (bound2 * b2)
        w3 = x3 / (bound3 * b3)
        leak = g.adaptation_leakage * h
        tg1, tg2, tg3, tg4, tg5, tg6 = c.T_Gamma
        st.theta_hat = [th1 - tg1 * (h11 * w2 + leak * th1), th2 - tg2 * (h12 * w2 + leak * th2),
                        th3 - tg3 * (h13 * w2 + leak * th3), th4 - tg4 * (w2 + leak * th4),
                        th5 - tg5 * (g3 * w3 + leak * th5), th6 - tg6 * (w3 + leak * th6)]
        # Eq. (13): filters, forward Euler
        ts = g.sample_time
        st.alpha1f += ts * da1f
        st.alpha2f += ts * da2f
        st.eps1_prev, st.eps2_prev = eps1, eps2
        st.started = True
        return u_applied

    def _violated(self, t: float, index: int, chi: float, z: float, phi: float) -> float:
        """|chi_index| >= 1: a fault, or (bound_policy = clamp) chi clamped just inside +-1,
        the sample counted in ``state.bound_violations`` (once per sample)."""
        if self.gains.bound_policy != "clamp" or not math.isfinite(chi):
            self._fault(t, index, chi, z, phi)
        if self.state.counted_at != t:
            self.state.counted_at = t
            self.state.bound_violations += 1
        return math.copysign(CHI_CLAMP, chi)

    @staticmethod
    def _fault(t: float, index: int, chi: float, z: float, phi: float) -> None:
        if not math.isfinite(chi):
            raise ControllerFault(t, index, f"non-finite z_{index} = {z!r}", FAULT_NONFINITE)
        raise ControllerFault(
            t, index, f"prescribed bound violated: |chi_{index}| = {abs(chi):.4g} >= 1 "
            f"(z_{index} = {z:.6g}, Phi_{index} = {phi:.6g})", FAULT_BOUND)


class AAC(AAPPC):
    """AAC: the AAPPC design without prescribed performance functions (``x_i = z_i``,
    ``b_i = 1``, ``B_i = 1``); chi_i are reported against the same Phi_i(t), never a fault.
    Same parameters (``aac_gamma_normalization`` applies here only)."""

    controller_type = "aac"
    SUMMARY = "the same law without prescribed performance functions"
    ENFORCES_BOUNDS = False


for _law in (AAPPC, AAC):
    check_law_class(_law, AAPPCGains)
