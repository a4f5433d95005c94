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
* **Not in the paper** (the ``paper`` preset has neither): each update of (33) is projected
  onto ``[theta_min_j, theta_max_j]`` (default: the friction and leakage estimates stay >= 0),
  and with ``load_estimate_start = first_state`` theta_hat_4(0) is the load that holds the
  first measured state at zero acceleration. Reasons and measurements: docs/CONTROLLER.md.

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

import numpy as np

from axis_common.paramspec import ParamGroup, ParamSpec, less_than
from . import aappc_kernel
from .aappc_kernel import CHI_CLAMP
from .law import KernelLaw, LawInputs, check_law_class, gains_from_values

__all__ = ["AAPPC", "AAC", "AAPPCGains", "AAPPC_PARAMS", "DEFAULT_TUNED",
           "PAPER_THETA_HAT0", "PAPER_GAMMA", "THETA_MEANING", "THETA_UNITS"]

BIG = 1e30

# --------------------------------------------------------------------------- declarations
#: Printed values (Section 4).
PAPER_THETA_HAT0 = (2000.0, 1.0, 1.0, 0.0, 1e-13, 0.0)
PAPER_GAMMA = (4e7, 2e4, 7e5, 70.0, 5e-10, 1e6)
THETA_MEANING = ("a_1 [N s/m]", "a_2 [N]", "a_3 [N]", "-D_1 = -f/m [m/s^2] (sign: Eq. 10/11)",
                 "C_t [m^5/(N s)]", "-D_2 [m/s^3] (sign: Eq. 10/11)")
THETA_UNITS = ("N s/m", "N", "N", "m/s^2", "m^5/(N s)", "m/s^3")

#: Tuned default preset: the robust searches of scripts/tune.py --spec (the last one
#: docs/tuning_robust_r14.json, its candidate 30 (``adopted_id``), over
#: config/studies/envelope_tune_r13.yaml with AAC as a guard, backward-Euler command filters
#: and the leakage estimate theta_5 adapted;
#: docs/REPRODUCTION.md, "Tuning"; docs/ROBUSTNESS.md, docs/ROBUSTNESS_CORNERS.md), the other
#: values from the first tuning (docs/tuning_result.json).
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
#: AAC's own Gamma_44 (``aac_adaptation_rate_4``): the value of docs/tuning_robust_r8.json, which
#: AAPPC had too until r10 (a separate parameter so that AAPPC's can be tuned without moving AAC,
#: which the searches guard with this value).
AAC_ADAPTATION_RATE_4 = 1640.0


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
    ParamSpec("command_filter_discretization", "backward_euler", "",
              "How the command filters (13) are stepped: forward_euler = alpha_if of sample k+1 "
              "from alpha_i of sample k (alpha_if lags alpha_i by a sample); backward_euler = "
              "alpha_if of sample k from alpha_i of sample k (less than a sample of lag; docs/CONTROLLER.md)",
              choices=("forward_euler", "backward_euler"), read_only=True, paper="forward_euler",
              note="forward Euler lags alpha_i by a sample and is unstable for filter_gain * "
                   "sample_time > 2 (the default filter_gain_2 gives 2.6); docs/CONTROLLER.md"),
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
    _gain("aac_adaptation_rate_4", AAC_ADAPTATION_RATE_4, PAPER_GAMMA[3], "(see docs)",
          "AAC only: adaptation rate Gamma_44 of theta_4 that AAC uses in place of "
          "adaptation_rate_4 (before aac_gamma_normalization)", allow_zero=True,
          note="a separate parameter so that AAPPC's adaptation_rate_4 can be tuned without "
               "moving AAC (docs/CONTROLLER.md)"),
    _gain("adaptation_leakage", 1e-7, 1e-7, "1", "Leakage kappa of Eq. (33) (sigma-modification times h(t))",
          allow_zero=True),
) + tuple(
    ParamSpec(f"theta_hat_initial_{i + 1}", PAPER_THETA_HAT0[i], THETA_UNITS[i],
              f"Initial estimate theta_hat_{i + 1}(0) of {THETA_MEANING[i]}", min=-BIG, max=BIG)
    for i in range(6)
) + (
    ParamSpec("load_estimate_start", "first_state", "",
              "Where theta_hat_4(0) = -f/m comes from (not in the paper): parameter = "
              "theta_hat_initial_4; first_state = the load that holds the first measured state "
              "at zero acceleration with the initial friction estimates, theta_hat_4(0) = "
              "A (P_1 - P_2)/m - (theta_hat_1 v + theta_hat_2 tanh(c_1 v) + theta_hat_3 "
              "(tanh(c_2 v) - tanh(c_3 v)))/m (a bumpless start on an axis at rest under an "
              "unknown load; projected like every update)",
              choices=("parameter", "first_state"), read_only=True, paper="parameter"),
)

#: Projection of Eq. (33) (not in the paper): the default preset keeps the estimates of the
#: physically non-negative coefficients (a_1, a_2, a_3, C_t) at or above 0; the paper preset
#: does not project (bounds +-BIG are never reached).
PROJECTION_MIN = (0.0, 0.0, 0.0, -BIG, 0.0, -BIG)
#: ... and the Stribeck estimate at or below 5 x the Section 4 amplitude (100 N): without it,
#: at a corner of the envelope the estimate climbs to 2500 N (the plant's a_3: 204 N) and feeds
#: a limit cycle of the piston (docs/CONTROLLER.md)
PROJECTION_MAX = (BIG, BIG, 500.0, BIG, BIG, BIG)
_PROJECTION = tuple(
    ParamSpec(f"theta_min_{i + 1}", PROJECTION_MIN[i], THETA_UNITS[i],
              f"Projection of Eq. (33) (not in the paper): theta_hat_{i + 1} of {THETA_MEANING[i]} "
              f"is kept at or above this after every update (-1e30 = no lower bound)",
              min=-BIG, max=BIG, paper=-BIG,
              note="an adaptive estimate free to leave the physical range drifts (a negative "
                   "viscous friction a_1 undamps the axis; docs/CONTROLLER.md)")
    for i in range(6)
) + tuple(
    ParamSpec(f"theta_max_{i + 1}", PROJECTION_MAX[i], THETA_UNITS[i],
              f"Projection of Eq. (33) (not in the paper): theta_hat_{i + 1} of {THETA_MEANING[i]} "
              f"is kept at or below this after every update (1e30 = no upper bound)",
              min=-BIG, max=BIG, paper=BIG)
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

def _initial_inside_projection(values: Mapping[str, object]) -> "str | None":
    for i in range(1, 7):
        low, high = values[f"theta_min_{i}"], values[f"theta_max_{i}"]
        start = values[f"theta_hat_initial_{i}"]
        if not low <= start <= high:  # type: ignore[operator]
            return (f"inconsistent parameters: 'theta_hat_initial_{i}' = {start!r} lies outside "
                    f"the projection ['theta_min_{i}', 'theta_max_{i}'] = [{low!r}, {high!r}]")
    return None


#: The parameters of AAPPC and AAC (beside ``law.LAW_INPUTS``), with the PPF rules.
AAPPC_PARAMS = ParamGroup(
    "ppc_controller", _STRUCTURE + _GAINS + _ADAPTATION + _PROJECTION + _PPF,
    rules=tuple(less_than(f"phi{i}_final", f"phi{i}_initial") for i in (1, 2, 3))
    + tuple(less_than(f"theta_min_{i}", f"theta_max_{i}") for i in range(1, 7))
    + (_initial_inside_projection,),
    title="AAPPC (Eqs. 12-33) and AAC",
)


@dataclasses.dataclass(frozen=True, slots=True)
class AAPPCGains(LawInputs):
    """Every value AAPPC/AAC is configured with; attribute = parameter name (immutable)."""

    gain_scaling: str
    filter_error_feedback: str
    command_filter_discretization: str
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
    aac_adaptation_rate_4: float
    adaptation_leakage: float
    theta_hat_initial_1: float
    theta_hat_initial_2: float
    theta_hat_initial_3: float
    theta_hat_initial_4: float
    theta_hat_initial_5: float
    theta_hat_initial_6: float
    load_estimate_start: str
    theta_min_1: float
    theta_min_2: float
    theta_min_3: float
    theta_min_4: float
    theta_min_5: float
    theta_min_6: float
    theta_max_1: float
    theta_max_2: float
    theta_max_3: float
    theta_max_4: float
    theta_max_5: float
    theta_max_6: float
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
    if not prescribed:  # AAC: its own Gamma_44, and the normalisation
        gamma = gamma[:3] + (g.aac_adaptation_rate_4,) + gamma[4:]
        if g.aac_gamma_normalization == "final_bounds":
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


_DIAGNOSTICS = (
    ("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"), ("z3", "m/s^2"),
    ("chi1", "1"), ("chi2", "1"), ("chi3", "1"), ("Phi1", "m"), ("Phi2", "m/s"), ("Phi3", "m/s^2"),
) + tuple((f"theta{i + 1}", THETA_UNITS[i]) for i in range(6)) + (
    ("alpha1", "m/s"), ("alpha2", "m/s^2"), ("alpha1f", "m/s"), ("alpha2f", "m/s^2"),
    ("eps1", "m/s"), ("eps2", "m/s^2"), ("bound_violations", "1"),
)


def _kernel_values(g: AAPPCGains, c: _Coefficients, prescribed: bool) -> dict:
    """``{name: value}`` of :data:`ppc_controller.aappc_kernel.GAINS`."""
    values = {name: getattr(g, name) for name in aappc_kernel.GAINS if hasattr(g, name)}
    values.update(prescribed=prescribed, scale_z=c.scale_z, use_eps=c.use_eps,
                  clamp=g.bound_policy == "clamp", minus_c=c.minus_c,
                  implicit=g.command_filter_discretization == "backward_euler",
                  theta4_from_state=g.load_estimate_start == "first_state",
                  kq_A_beta_over_m=c.kq_A_beta_over_m, beta_A2=c.beta_A2)
    for i in range(3):
        values[f"phi_delta_{i + 1}"] = c.phi_delta[i]
        values[f"minus_c_phi_delta_{i + 1}"] = c.minus_c_phi_delta[i]
        values[f"omega_k_{i + 1}"] = c.omega_k[i]
    for i in range(6):
        values[f"T_Gamma_{i + 1}"] = c.T_Gamma[i]
    return values


class AAPPC(KernelLaw):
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
    state : StateView
        theta_hat, alpha_1f, alpha_2f, eps_i of the previous sample, ... (the names of
        ``aappc_kernel.STATE``; a view of ``state_vector``, reset by :meth:`reset`).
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

    KERNEL = aappc_kernel.aappc_step
    STATE = aappc_kernel.STATE
    STATE_GROUPS = {"theta_hat": slice(0, 6)}
    NONFINITE_FIELDS = ("u", "alpha2", "G1")

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated, all-or-nothing); state is kept."""
        gains = gains_from_values(AAPPCGains, type(self), values)
        coefficients = _coefficients(gains, self.ENFORCES_BOUNDS)
        vector = aappc_kernel.pack(_kernel_values(gains, coefficients, self.ENFORCES_BOUNDS))
        self.gains, self._coef, self.vector = gains, coefficients, vector

    def initial_state(self) -> np.ndarray:
        """theta_hat = theta_hat_initial, filters not started, no violation counted."""
        g = self.gains
        state = np.zeros(len(self.STATE))
        state[:6] = (g.theta_hat_initial_1, g.theta_hat_initial_2, g.theta_hat_initial_3,
                     g.theta_hat_initial_4, g.theta_hat_initial_5, g.theta_hat_initial_6)
        state[self.STATE.index("counted_at")] = math.nan
        return state

    def ppf(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Phi_i(t) and Phi_i'(t), Eq. (15)."""
        g, c = self.gains, self._coef
        e = math.exp(c.minus_c * t)
        final = (g.phi1_final, g.phi2_final, g.phi3_final)
        return (tuple(d * e + f for d, f in zip(c.phi_delta, final)),
                tuple(cd * e for cd in c.minus_c_phi_delta))


class AAC(AAPPC):
    """AAC: the AAPPC design without prescribed performance functions (``x_i = z_i``,
    ``b_i = 1``, ``B_i = 1``); chi_i are reported against the same Phi_i(t), never a fault.
    Same parameters, except that ``aac_adaptation_rate_4`` replaces ``adaptation_rate_4`` and
    ``aac_gamma_normalization`` applies (both to AAC only)."""

    controller_type = "aac"
    SUMMARY = "the same law without prescribed performance functions"
    ENFORCES_BOUNDS = False


for _law in (AAPPC, AAC):
    check_law_class(_law, AAPPCGains)
