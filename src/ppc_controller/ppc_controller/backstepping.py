"""Nonlinear backstepping baseline (not in the paper): the design AAPPC adds its terms to.

The backstepping controller of the model (8)/(10) with every uncertain quantity at its nominal
value (the law's own ``backstepping.*`` parameters: friction amplitudes, load force and leakage
at the Section 4 offsets; D_2 = 0): AAPPC (Eqs. 12-33) without adaptation, prescribed
performance functions, command filters and robust terms. Analytic derivatives; r''' is the
backward difference of r'' over one sample (0 at the first sample after a reset). Nominal
model, law, Lyapunov function, sampling and tuning: docs/CONTROLLER.md, "Backstepping
baseline". No prescribed bounds; a non-finite value is a
:class:`~ppc_controller.law.ControllerFault` (code 2, index 0). No rclpy.
"""
from __future__ import annotations

import math

import numpy as np
from axis_common.jit import njit

from axis_common.paramspec import ParamSpec
from .law import KernelLaw, LawTable, check_law_class, derived, law_input, packed

__all__ = ["Backstepping", "BacksteppingGains", "BACKSTEPPING_PARAMS", "BACKSTEPPING_TABLE",
           "BACKSTEPPING_TUNED", "PREFIX", "GAINS", "STATE", "backstepping_step"]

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


def _per_mass(attribute: str):
    """Packs ``attribute / m``: the nominal model (10) is written per unit mass."""
    return lambda g, _: getattr(g, attribute) / g.load_mass


#: The one declaration of the law: its parameters, gains value and the packed vector of
#: :func:`backstepping_step` (SI; products computed once per value set).
BACKSTEPPING_TABLE = LawTable("BacksteppingGains", (
    packed(_spec("k1", "1/s", "damping gain k1 of z1 = y - r (alpha1 = r' - k1 z1)",
                 0.0, 1e6, True)),
    packed(_spec("k2", "1/s", "damping gain k2 of z2 = v - alpha1 (in alpha2)", 0.0, 1e6, True)),
    packed(_spec("k3", "1/s", "damping gain k3 of z3 = zeta3 - alpha2 (in u)", 0.0, 1e6, True)),
    packed(_spec("viscous_friction", "N s/m",
                 "nominal viscous friction a1 of Eq. (1) (Section 4 offset)", 0.0, 1e9),
           "a1_m", _per_mass("viscous_friction")),
    packed(_spec("coulomb_friction", "N",
                 "nominal Coulomb friction amplitude a2 of Eq. (1) (Section 4 offset)", 0.0, 1e9),
           "a2_m", _per_mass("coulomb_friction")),
    packed(_spec("stribeck_friction", "N",
                 "nominal Stribeck amplitude a3 of Eq. (1) (Section 4 offset)", -1e9, 1e9),
           "a3_m", _per_mass("stribeck_friction")),
    packed(_spec("load_force", "N",
                 "nominal load force f of Eq. (1) (+f pushes towards +y; Section 4 offset)",
                 -1e9, 1e9),
           "f_m", _per_mass("load_force")),
    packed(_spec("internal_leakage", "m^5/(N s)",
                 "nominal internal leakage C_t of Eq. (2) (Section 4 offset; 0 = none)",
                 0.0, 1e-6),
           "beta_Ct", lambda g, _: g.bulk_modulus * g.internal_leakage),  # G3 C_t per inv_v zeta3
    law_input("friction_shape_c1"), law_input("friction_shape_c2"),
    law_input("friction_shape_c3"),
    derived("A_m", lambda g, _: g.piston_area / g.load_mass),  # zeta3 = A (P1 - P2) / m
    law_input("piston_area"), law_input("chamber1_volume"), law_input("chamber2_volume"),
    derived("beta_A2_m",  # G2 of Eq. (9) per inv_v v
            lambda g, _: g.bulk_modulus * g.piston_area * g.piston_area / g.load_mass),
    derived("kq_A_beta_m",  # G1 of Eq. (9) per (S1/V1 + S2/V2)
            lambda g, _: g.flow_gain * g.piston_area * g.bulk_modulus / g.load_mass),
    law_input("supply_pressure"), law_input("return_pressure"),
    law_input("valve_command_limit"),
    derived("inv_T", lambda g, _: 1.0 / g.sample_time),  # the backward difference of r''
), module=__name__, prefix=PREFIX,
    title="Nonlinear backstepping baseline (nominal model, no adaptation, no PPF)")

BACKSTEPPING_PARAMS = BACKSTEPPING_TABLE.params
BacksteppingGains = BACKSTEPPING_TABLE.gains
#: The packed gains vector of :func:`backstepping_step` (the table's order).
GAINS = BACKSTEPPING_TABLE.keys
(_K1, _K2, _K3, _A1, _A2, _A3, _FM, _C1, _C2, _C3, _AM, _AREA, _V01, _V02, _BA2M, _BCT, _KABM,
 _PS, _PR, _LIM, _INV_T) = BACKSTEPPING_TABLE.index(
    "k1", "k2", "k3", "a1_m", "a2_m", "a3_m", "f_m", "friction_shape_c1", "friction_shape_c2",
    "friction_shape_c3", "A_m", "piston_area", "chamber1_volume", "chamber2_volume",
    "beta_A2_m", "beta_Ct", "kq_A_beta_m", "supply_pressure", "return_pressure",
    "valve_command_limit", "inv_T")
#: The running state: r'' of the previous sample [m/s^2], whether one was computed.
STATE = ("r_ddot_prev", "started")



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
    ``law.KernelLaw``; equations: docs/CONTROLLER.md, "Backstepping baseline")."""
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
        ``state.r_ddot_prev`` [m/s^2] (for r'''), ``state.started``; kept by ``update_params``.
    diagnostics : tuple of float
        The values of :attr:`DIAGNOSTICS` after :meth:`compute`.
    """

    controller_type = "backstepping"
    SUMMARY = "nonlinear backstepping on the nominal model, no adaptation, no PPF (not in the paper)"
    TABLE = BACKSTEPPING_TABLE
    PARAMS = BACKSTEPPING_TABLE.params
    DIAGNOSTICS = (("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"),
                   ("z3", "m/s^2"), ("alpha1", "m/s"), ("alpha2", "m/s^2"),
                   ("alpha1_dot", "m/s^2"), ("alpha2_dot", "m/s^3"), ("acceleration", "m/s^2"),
                   ("r_dddot", "m/s^3"))
    BOUND_RATIOS = ()
    ENFORCES_BOUNDS = False

    KERNEL = backstepping_step
    STATE = STATE
    NONFINITE_FIELDS = ("u_unsaturated", "alpha2", "alpha2_dot")

    def initial_state(self) -> np.ndarray:
        """No previous r'' (r''' = 0 at the first sample)."""
        return np.zeros(len(STATE))


check_law_class(Backstepping)
