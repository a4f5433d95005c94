"""Nonlinear backstepping baseline: the design AAPPC adds its terms to, on the nominal model.

Not in the paper. The backstepping controller of the model (8)/(10) with every uncertain
quantity at its nominal value, **no adaptation, no prescribed performance functions and no
command filter**: what is left of AAPPC (Eqs. 12-33) without theta_hat, Phi_i, alpha_if and the
robust terms (the nominal theta: a_i, f/m and C_t at the Section 4 offsets, D_2 = 0).
Implements :class:`ppc_controller.law.ControlLaw`; derivation, sampling effects and tuning in
docs/CONTROLLER.md, "Backstepping baseline".

Nominal model (``law.LAW_INPUTS`` for m, A, V_0i, beta_e, k_q, P_s, P_r, c_i; the law's own
parameters for the friction amplitudes a_i, the load force f and the leakage C_t; no flow
disturbance)::

    y' = v
    v' = zeta3 - F(v)/m + f/m,          F(v) = a1 v + a2 tanh(c1 v) + a3 (tanh(c2 v) - tanh(c3 v))
    zeta3' = G1 u - G2 - G3 C_t,        zeta3 = A (P1 - P2) / m

with G1, G2, G3 of Eq. (9) (G1 on the branch sg(u) of Eq. 7, chosen like AAPPC by the sign of
the numerator, since G1 > 0 on both branches while the chamber volumes are positive).

Law (sample ``k``; the derivatives are analytic, not filtered)::

    z1 = y - r
    alpha1  = r' - k1 z1                        alpha1' = r'' - k1 (v - r')
    z2 = v - alpha1
    a_n     = zeta3 - F(v)/m + f/m              (nominal acceleration, from measured v, P1, P2)
    alpha2  = F(v)/m - f/m + alpha1' - k2 z2 - z1
    z3 = zeta3 - alpha2
    alpha2' = F'(v) a_n / m + r''' - k1 (a_n - r'') - k2 (a_n - alpha1') - (v - r')
    u_unsat = (G2 + G3 C_t + alpha2' - k3 z3 - z2) / G1,   u = sat(u_unsat, valve_command_limit)

``F'(v) = a1 + a2 c1 sech^2(c1 v) + a3 (c2 sech^2(c2 v) - c3 sech^2(c3 v))``. With the model
exact, ``z1' = z2 - k1 z1``, ``z2' = z3 - k2 z2 - z1``, ``z3' = -k3 z3 - z2`` and
``V = (z1^2 + z2^2 + z3^2)/2`` has ``V' = -k1 z1^2 - k2 z2^2 - k3 z3^2`` (continuous time,
away from saturation; held over a sample the command only approximates this). r''' is not an
input (the reference gives r, r', r''): it is the backward difference
``(r''[k] - r''[k-1]) / T`` (0 at the first sample after a reset), exact to O(T) on the C2
references of ``reference_gen`` (r'' continuous, so no spike).

Diagnostics: ``u, u_unsaturated, z1, z2, z3, alpha1, alpha2, alpha1_dot, alpha2_dot,
acceleration (a_n), r_dddot``. No prescribed bounds (``BOUND_RATIOS = ()``); a non-finite
value is a :class:`~ppc_controller.law.ControllerFault` (code 2, index 0). The tuned defaults
(:data:`BACKSTEPPING_TUNED`) come from the grid search of docs/CONTROLLER.md.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit

from axis_common.paramspec import ParamGroup, ParamSpec
from .law import KernelLaw, LawInputs, check_law_class, gains_from_values

__all__ = ["Backstepping", "BacksteppingGains", "BACKSTEPPING_PARAMS", "BACKSTEPPING_TUNED",
           "PREFIX", "GAINS", "STATE", "backstepping_step", "pack"]

#: Name prefix of the parameters (``backstepping.k1``); the gains' attributes drop it (``k1``).
PREFIX = "backstepping."

#: Tuned defaults: k1..k3 from the grid search of docs/CONTROLLER.md "Backstepping baseline"
#: (smallest max(M_e step, M_e sine) with a 20 % valve-gain margin); friction, load and leakage
#: at the offsets of Section 4.
BACKSTEPPING_TUNED = {
    "backstepping.k1": 1250.0,
    "backstepping.k2": 1120.0,
    "backstepping.k3": 1250.0,
    "backstepping.viscous_friction": 4000.0,
    "backstepping.coulomb_friction": 100.0,
    "backstepping.stribeck_friction": 100.0,
    "backstepping.load_force": 300.0,
    "backstepping.internal_leakage": 7e-12,
}


def _spec(name: str, unit: str, description: str, low: float, high: float,
          exclusive: bool = False) -> ParamSpec:
    full = PREFIX + name
    return ParamSpec(full, BACKSTEPPING_TUNED[full], unit, "Backstepping: " + description,
                     min=low, min_exclusive=exclusive, max=high)


BACKSTEPPING_PARAMS = ParamGroup("ppc_controller", (
    _spec("k1", "1/s", "damping gain k1 of z1 = y - r (alpha1 = r' - k1 z1)", 0.0, 1e6, True),
    _spec("k2", "1/s", "damping gain k2 of z2 = v - alpha1 (in alpha2)", 0.0, 1e6, True),
    _spec("k3", "1/s", "damping gain k3 of z3 = zeta3 - alpha2 (in u)", 0.0, 1e6, True),
    _spec("viscous_friction", "N s/m",
          "nominal viscous friction a1 of Eq. (1) (Section 4 offset)", 0.0, 1e9),
    _spec("coulomb_friction", "N",
          "nominal Coulomb friction amplitude a2 of Eq. (1) (Section 4 offset)", 0.0, 1e9),
    _spec("stribeck_friction", "N",
          "nominal Stribeck amplitude a3 of Eq. (1) (Section 4 offset)", -1e9, 1e9),
    _spec("load_force", "N",
          "nominal load force f of Eq. (1) (+f pushes towards +y; Section 4 offset)", -1e9, 1e9),
    _spec("internal_leakage", "m^5/(N s)",
          "nominal internal leakage C_t of Eq. (2) (Section 4 offset; 0 = none)", 0.0, 1e-6),
), title="Nonlinear backstepping baseline (nominal model, no adaptation, no PPF)")


@dataclasses.dataclass(frozen=True, slots=True)
class BacksteppingGains(LawInputs):
    """Every value the backstepping law is configured with; attribute = parameter name
    without ``backstepping.`` (immutable)."""

    k1: float                 # [1/s]
    k2: float                 # [1/s]
    k3: float                 # [1/s]
    viscous_friction: float   # a1 [N s/m]
    coulomb_friction: float   # a2 [N]
    stribeck_friction: float  # a3 [N]
    load_force: float         # f [N]
    internal_leakage: float   # C_t [m^5/(N s)]


#: The packed gains vector of :func:`backstepping_step` (SI; products computed once).
GAINS = ("k1", "k2", "k3", "a1_m", "a2_m", "a3_m", "f_m", "c1", "c2", "c3", "A_m", "area",
         "V01", "V02", "beta_A2_m", "beta_Ct", "kq_A_beta_m", "Ps", "Pr", "limit", "inv_T")
(_K1, _K2, _K3, _A1, _A2, _A3, _FM, _C1, _C2, _C3, _AM, _AREA, _V01, _V02, _BA2M, _BCT, _KABM,
 _PS, _PR, _LIM, _INV_T) = range(len(GAINS))
#: The running state: r'' of the previous sample [m/s^2], whether one was computed.
STATE = ("r_ddot_prev", "started")


def pack(g: BacksteppingGains) -> np.ndarray:
    """The :data:`GAINS` vector of a gains value (each entry as named)."""
    m, A = g.load_mass, g.piston_area
    values = {
        "k1": g.k1, "k2": g.k2, "k3": g.k3,
        "a1_m": g.viscous_friction / m, "a2_m": g.coulomb_friction / m,
        "a3_m": g.stribeck_friction / m, "f_m": g.load_force / m,
        "c1": g.friction_shape_c1, "c2": g.friction_shape_c2, "c3": g.friction_shape_c3,
        "A_m": A / m, "area": A, "V01": g.chamber1_volume, "V02": g.chamber2_volume,
        "beta_A2_m": g.bulk_modulus * A * A / m,
        "beta_Ct": g.bulk_modulus * g.internal_leakage,
        "kq_A_beta_m": g.flow_gain * A * g.bulk_modulus / m,
        "Ps": g.supply_pressure, "Pr": g.return_pressure, "limit": g.valve_command_limit,
        "inv_T": 1.0 / g.sample_time,
    }
    return np.array([float(values[n]) for n in GAINS], dtype=np.float64)


@njit(cache=True, error_model="numpy", inline="always")
def _friction(g, v):
    """``(F(v)/m, F'(v)/m)`` of the nominal friction model [m/s^2, 1/s]."""
    t1, t2, t3 = math.tanh(g[_C1] * v), math.tanh(g[_C2] * v), math.tanh(g[_C3] * v)
    f = g[_A1] * v + g[_A2] * t1 + g[_A3] * (t2 - t3)
    df = (g[_A1] + g[_A2] * g[_C1] * (1.0 - t1 * t1)
          + g[_A3] * (g[_C2] * (1.0 - t2 * t2) - g[_C3] * (1.0 - t3 * t3)))
    return f, df


@njit(cache=True, error_model="numpy", inline="always")
def _g1(g, num, vol1, vol2, p1, p2):
    """G1 of Eq. (9) on the branch sg(u) = sg(num) of Eq. (7)."""
    if num >= 0.0:
        s1, s2 = math.sqrt(abs(g[_PS] - p1)), math.sqrt(abs(p2 - g[_PR]))
    else:
        s1, s2 = math.sqrt(abs(p1 - g[_PR])), math.sqrt(abs(g[_PS] - p2))
    return g[_KABM] * (s1 / vol1 + s2 / vol2)


@njit(cache=True, error_model="numpy")
def backstepping_step(g, s, d, fault, t, y, v, p1, p2, r, r_dot, r_ddot):
    """The backstepping command [V] at sample time ``t`` (kernel convention of
    ``law.KernelLaw``; equations in the module docstring)."""
    fault[0] = 0.0
    k1, k2, k3 = g[_K1], g[_K2], g[_K3]
    r_dddot = (r_ddot - s[0]) * g[_INV_T] if s[1] != 0.0 else 0.0
    zeta3 = g[_AM] * (p1 - p2)
    f_m, df_m = _friction(g, v)
    # step 1
    z1 = y - r
    alpha1 = r_dot - k1 * z1
    alpha1_dot = r_ddot - k1 * (v - r_dot)
    # step 2
    z2 = v - alpha1
    acc = zeta3 - f_m + g[_FM]
    alpha2 = f_m - g[_FM] + alpha1_dot - k2 * z2 - z1
    # step 3
    z3 = zeta3 - alpha2
    alpha2_dot = (df_m * acc + r_dddot - k1 * (acc - r_ddot) - k2 * (acc - alpha1_dot)
                  - (v - r_dot))
    vol1 = g[_V01] + g[_AREA] * y
    vol2 = g[_V02] - g[_AREA] * y
    inv_v = 1.0 / vol1 + 1.0 / vol2
    g2 = g[_BA2M] * inv_v * v  # G2 of Eq. (9)
    g3_ct = g[_BCT] * inv_v * zeta3  # G3 C_t of Eqs. (8), (9)
    num = g2 + g3_ct + alpha2_dot - k3 * z3 - z2
    u_unsat = num / _g1(g, num, vol1, vol2, p1, p2)
    lim = g[_LIM]
    u = lim if u_unsat > lim else (-lim if u_unsat < -lim else u_unsat)
    if not (math.isfinite(u_unsat) and math.isfinite(alpha2) and math.isfinite(alpha2_dot)):
        fault[0], fault[1], fault[2], fault[3], fault[4] = 2.0, 0.0, u_unsat, alpha2, alpha2_dot
        return math.nan
    d[0], d[1], d[2], d[3], d[4], d[5], d[6] = u, u_unsat, z1, z2, z3, alpha1, alpha2
    d[7], d[8], d[9], d[10] = alpha1_dot, alpha2_dot, acc, r_dddot
    s[0], s[1] = r_ddot, 1.0
    return u


class Backstepping(KernelLaw):
    """Nonlinear backstepping on the nominal model (no adaptation, no PPF, no filter).

    Parameters
    ----------
    params : mapping
        A complete value set of ``registry.core_group('backstepping')`` (``law.LAW_INPUTS``
        and :data:`BACKSTEPPING_PARAMS`).

    Attributes
    ----------
    gains : BacksteppingGains
    state : StateView
        ``state.r_ddot_prev`` [m/s^2] (for r'''), ``state.started``.
    diagnostics : tuple of float
        The values of :attr:`DIAGNOSTICS` after :meth:`compute`.
    """

    controller_type = "backstepping"
    SUMMARY = "nonlinear backstepping on the nominal model, no adaptation, no PPF (not in the paper)"
    PARAMS = BACKSTEPPING_PARAMS
    DIAGNOSTICS = (("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"),
                   ("z3", "m/s^2"), ("alpha1", "m/s"), ("alpha2", "m/s^2"),
                   ("alpha1_dot", "m/s^2"), ("alpha2_dot", "m/s^3"), ("acceleration", "m/s^2"),
                   ("r_dddot", "m/s^3"))
    BOUND_RATIOS = ()
    ENFORCES_BOUNDS = False

    KERNEL = backstepping_step
    STATE = STATE
    NONFINITE_FIELDS = ("u_unsaturated", "alpha2", "alpha2_dot")

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated, all-or-nothing); the state is kept."""
        gains = gains_from_values(BacksteppingGains, Backstepping, values, PREFIX)
        self.gains, self.vector = gains, pack(gains)

    def initial_state(self) -> np.ndarray:
        """No previous r'' (r''' = 0 at the first sample)."""
        return np.zeros(len(STATE))


check_law_class(Backstepping, BacksteppingGains, PREFIX)
