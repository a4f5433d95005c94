"""Declaration of every controller parameter (AAPPC, Eqs. 12-33, and AAC).

The paper uses omega_i twice and gamma_i twice; here they have distinct names:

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

Defaults are the tuned ``default`` preset (see ``scripts/tune.py`` and docs/REPRODUCTION.md);
``paper`` values are the printed ones. The physical model constants the control law needs
(m, A, beta_e, V_01, V_02, k_q, P_s, P_r, c_1..c_3) are the same declarations as the plant's.
"""
from __future__ import annotations

from axis_common.paramspec import ParamGroup, ParamSpec, less_than
from axis_common.common_params import PHYSICAL, SAMPLE_TIME, WAIT_FOR_RECORDER

BIG = 1e30


def _gain(name: str, default: float, paper: float, unit: str, description: str,
          note: str = "", allow_zero: bool = False, gap: bool = False) -> ParamSpec:
    return ParamSpec(name, default, unit, description, min=0.0, min_exclusive=not allow_zero,
                     max=BIG, paper=paper, note=note, gap=gap)


#: Printed values (Section 4).
PAPER_THETA_HAT0 = (2000.0, 1.0, 1.0, 0.0, 1e-13, 0.0)
PAPER_GAMMA = (4e7, 2e4, 7e5, 70.0, 5e-10, 1e6)
THETA_MEANING = ("a_1 [N s/m]", "a_2 [N]", "a_3 [N]", "-D_1 = -f/m [m/s^2] (sign: Eq. 10/11)",
                 "C_t [m^5/(N s)]", "-D_2 [m/s^3] (sign: Eq. 10/11)")
THETA_UNITS = ("N s/m", "N", "N", "m/s^2", "m^5/(N s)", "m/s^3")

# Tuned default preset: values from scripts/tune.py (see docs/REPRODUCTION.md, "Tuning").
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

_STRUCTURE = (
    SAMPLE_TIME,
    ParamSpec("controller_type", "aappc", "",
              "Control law: aappc (Eqs. 12-33) or aac (same law without PPFs)",
              choices=("aappc", "aac"), read_only=True),
    ParamSpec("gain_scaling", "z", "",
              "Where k_i acts: 'chi' = literal -omega_i k_i (1-chi_i^2) chi_i; 'z' = the same term times "
              "Phi_i(t), i.e. on z_i (keeps the Lyapunov argument, see docs)",
              choices=("z", "chi"), read_only=True, paper="chi",
              note="the literal chi scaling gives a position gain k1 w1/Phi1 = 1e7 1/s (SEED-NOTES)"),
    ParamSpec("filter_error_feedback", "none", "",
              "Algebraic loop of Eqs. (19)/(23): previous_sample = use eps_i of sample k-1 in alpha_i; "
              "none = drop the -eps_i term", choices=("previous_sample", "none"), read_only=True, paper="previous_sample",
              note="previous_sample is marginally stable at filter_gain * sample_time = 1 (docs)"),
    ParamSpec("aac_gamma_normalization", "final_bounds", "",
              "AAC only: adaptation rates used by AAC. final_bounds = Gamma_jj / Phi_2inf^2 (j <= 4) and "
              "Gamma_jj / Phi_3inf^2 (j = 5, 6), the rates AAPPC's law (33) has in steady state; "
              "none = the printed Gamma unchanged (diverges in SI, see docs)",
              choices=("final_bounds", "none"), read_only=True),
    ParamSpec("valve_command_limit", 10.0, "V", "Saturation |u| <= limit of the valve command",
              min=0.0, min_exclusive=True, max=1e3, note="not given in the paper; a +-10 V servo valve", gap=True),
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

CONTROLLER_CORE = ParamGroup(
    "ppc_controller",
    _STRUCTURE + PHYSICAL + _GAINS + _ADAPTATION + _PPF,
    rules=tuple(less_than(f"phi{i}_final", f"phi{i}_initial") for i in (1, 2, 3)),
    title="Controller (AAPPC Eqs. 12-33, AAC)",
)

NODE_SPECS = (
    ParamSpec("diagnostics_batch", 10, "1",
              "Samples per /axis/controller_diagnostics message (rows of the array)",
              min=1, max=10000, read_only=True),
    ParamSpec("input_timeout", 30.0, "s",
              "How long the controller waits for a state or reference sample before reporting "
              "a missing peer", min=0.0, min_exclusive=True, max=3600.0, read_only=True),
    WAIT_FOR_RECORDER,
)

CONTROLLER_NODE = ParamGroup("ppc_controller", CONTROLLER_CORE.specs + NODE_SPECS,
                             rules=CONTROLLER_CORE.rules, title=CONTROLLER_CORE.title)
