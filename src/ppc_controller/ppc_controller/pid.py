"""PID baseline (not in the paper): position PID with model feed-forward and anti-windup.

The baseline a hydraulic axis would otherwise get, and the proof that a law plugs in through
:mod:`ppc_controller.law` and one line of :mod:`ppc_controller.registry`. The law, the
feed-forward through the nominal valve and cylinder model (``D_min`` = :data:`MIN_VALVE_DROP`),
the back-calculation anti-windup and the tuning: docs/CONTROLLER.md, "PID baseline".
Diagnostics ``u, u_unsaturated, z1, z2, u_feedforward, u_p, u_i, u_d``; no prescribed bounds;
a non-finite value is a :class:`~ppc_controller.law.ControllerFault`. No rclpy.
"""
from __future__ import annotations

import math

import numpy as np
from axis_common.jit import njit

from axis_common.paramspec import ParamSpec
from .law import KernelLaw, LawTable, check_law_class, derived, law_input, packed

__all__ = ["PID", "PIDGains", "PID_PARAMS", "PID_TABLE", "PID_TUNED", "PREFIX",
           "MIN_VALVE_DROP", "GAINS", "STATE", "pid_step"]

#: Name prefix of the PID parameters (``pid.kp``); the gains' attributes drop it (``kp``).
PREFIX = "pid."
#: Smallest valve pressure drop the feed-forward divides by, as a fraction of (P_s - P_r)/2.
MIN_VALVE_DROP = 0.05

#: Tuned defaults: the winner of scripts/tune.sh --controller pid (docs/records/tuning/pid.json:
#: kp, ki, kd, feedforward); antiwindup_time and integral_limit are chosen, not tuned (the valve
#: does not saturate on the paper's set-ups; docs/CONTROLLER.md, "PID baseline").
PID_TUNED = {
    "pid.kp": 1050.0,
    "pid.ki": 235000.0,
    "pid.kd": 1.27,
    "pid.feedforward": 0.991,
    "pid.antiwindup_time": 0.01,
    "pid.integral_limit": 2.0,
}


def _half_drop(g, law_cls) -> float:
    """(P_s - P_r) / 2 [Pa]: each orifice's drop at the operating point P_1 + P_2 = P_s + P_r."""
    return 0.5 * (g.supply_pressure - g.return_pressure)


#: The one declaration of the PID: parameters, gains value and packed vector of :func:`pid_step`.
PID_TABLE = LawTable("PIDGains", (
    packed(ParamSpec("pid.kp", PID_TUNED["pid.kp"], "V/m",
                     "PID: proportional gain on the position error r - y", min=0.0, max=1e7)),
    packed(ParamSpec("pid.ki", PID_TUNED["pid.ki"], "V/(m s)",
                     "PID: integral gain on the position error r - y", min=0.0, max=1e9),
           "T_ki", lambda g, _: g.sample_time * g.ki),  # the integrator's forward-Euler step
    packed(ParamSpec("pid.kd", PID_TUNED["pid.kd"], "V s/m",
                     "PID: derivative gain on the measured velocity error r' - v",
                     min=0.0, max=1e5)),
    packed(ParamSpec("pid.feedforward", PID_TUNED["pid.feedforward"], "1",
                     "PID: share of the model feed-forward A r' / (k_q sqrt(valve drop)) (1 = "
                     "full, 0 = none; nominal valve and cylinder model, see docs)",
                     min=0.0, max=1.0),
           "ff_gain", lambda g, _: g.feedforward * g.piston_area / g.flow_gain),
    packed(ParamSpec("pid.antiwindup_time", PID_TUNED["pid.antiwindup_time"], "s",
                     "PID: back-calculation tracking time T_t of the anti-windup (smaller = the "
                     "integrator follows the saturated command faster)",
                     min=0.0, min_exclusive=True, max=1e3),
           # 1 - exp(-T/T_t): the tracking term integrated exactly over a sample, stable for
           # any T_t relative to T
           "tracking", lambda g, _: -math.expm1(-g.sample_time / g.antiwindup_time)),
    packed(ParamSpec("pid.integral_limit", PID_TUNED["pid.integral_limit"], "V",
                     "PID: clamp |integrator| <= limit (a hard bound besides the "
                     "back-calculation)", min=0.0, min_exclusive=True, max=1e3)),
    derived("m_over_A", lambda g, _: g.load_mass / g.piston_area),  # P_L = m r'' / A
    derived("half_drop", _half_drop),
    derived("min_drop", lambda g, law_cls: MIN_VALVE_DROP * _half_drop(g, law_cls)),  # D_min
    law_input("valve_command_limit"),
), module=__name__, prefix=PREFIX,
    title="PID baseline (feed-forward, back-calculation anti-windup)")

PID_PARAMS = PID_TABLE.params
PIDGains = PID_TABLE.gains
#: The packed gains vector of :func:`pid_step` (the table's order).
GAINS = PID_TABLE.keys
(_FF, _M_A, _HALF, _MIN, _TKI, _TRACK, _KP, _KD, _LIM, _ILIM) = PID_TABLE.index(
    "ff_gain", "m_over_A", "half_drop", "min_drop", "T_ki", "tracking", "kp", "kd",
    "valve_command_limit", "integral_limit")
#: The running state: the integrator I [V].
STATE = ("integral",)


@njit(cache=True, error_model="numpy", inline="always")
def _feedforward(g, r_dot, r_ddot):
    """u_ff [V] (docs/CONTROLLER.md, "PID baseline")."""
    if r_dot == 0.0:
        return 0.0
    load_pressure = g[_M_A] * r_ddot  # P_L = m r'' / A
    drop = g[_HALF] - 0.5 * load_pressure if r_dot > 0.0 else g[_HALF] + 0.5 * load_pressure
    return g[_FF] * r_dot / math.sqrt(drop if drop > g[_MIN] else g[_MIN])


@njit(cache=True, error_model="numpy", inline="always")
def pid_step(g, s, d, fault, t, y, v, p1, p2, r, r_dot, r_ddot):
    """The PID command [V] at sample time ``t`` (kernel convention of ``law.KernelLaw``)."""
    fault[0] = 0.0
    z1 = y - r
    z2 = v - r_dot
    u_ff = _feedforward(g, r_dot, r_ddot)
    u_p = -g[_KP] * z1
    u_i = s[0]
    u_d = -g[_KD] * z2
    u_unsat = u_ff + u_p + u_i + u_d
    lim = g[_LIM]
    u = lim if u_unsat > lim else (-lim if u_unsat < -lim else u_unsat)
    if not (math.isfinite(u_unsat) and math.isfinite(z2)):
        fault[0], fault[1], fault[2], fault[3], fault[4] = 2.0, 0.0, u_unsat, z1, z2
        return math.nan
    d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7] = u, u_unsat, z1, z2, u_ff, u_p, u_i, u_d
    # integrator: error term forward Euler, back-calculation term exact over one sample
    integral = u_i - g[_TKI] * z1 + g[_TRACK] * (u - u_unsat)
    limit = g[_ILIM]
    s[0] = limit if integral > limit else (-limit if integral < -limit else integral)
    return u


class PID(KernelLaw):
    """PID position controller with model feed-forward and back-calculation anti-windup.

    Parameters
    ----------
    params : mapping
        A complete value set of ``registry.core_group('pid')`` (``law.LAW_INPUTS`` and
        :data:`PID_PARAMS`).

    Attributes
    ----------
    gains : PIDGains
    state : StateView
        ``state.integral`` [V], a view of ``state_vector``; kept by ``update_params`` (held
        in volts, so a new k_i does not bump the command).
    diagnostics : tuple of float
        ``u, u_unsaturated, z1, z2, u_feedforward, u_p, u_i, u_d`` after :meth:`compute`.
    """

    controller_type = "pid"
    SUMMARY = "PID baseline with model feed-forward and anti-windup (not in the paper)"
    TABLE = PID_TABLE
    PARAMS = PID_TABLE.params
    DIAGNOSTICS = (("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"),
                   ("u_feedforward", "V"), ("u_p", "V"), ("u_i", "V"), ("u_d", "V"))
    BOUND_RATIOS = ()
    ENFORCES_BOUNDS = False

    KERNEL = pid_step
    STATE = STATE
    NONFINITE_FIELDS = ("u", "z1", "z2")

    def initial_state(self) -> np.ndarray:
        """Integrator at 0."""
        return np.zeros(len(STATE))

    def feedforward(self, r_dot: float, r_ddot: float) -> float:
        """u_ff [V] (docs/CONTROLLER.md, "PID baseline") for reference velocity and
        acceleration."""
        return _feedforward(self.vector, float(r_dot), float(r_ddot))


check_law_class(PID)
