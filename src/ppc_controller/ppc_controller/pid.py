"""PID baseline: the industrial position controller with model feed-forward and anti-windup.

Not in the paper; here as the baseline a hydraulic axis would otherwise get, and as the proof
that a law plugs in through :mod:`ppc_controller.law` and one line of
:mod:`ppc_controller.registry`. Implements :class:`ppc_controller.law.ControlLaw`.

Law (sample ``k``, ``t = k T``; errors as in the paper, ``z_1 = y - r``, ``z_2 = v - r'``)::

    u_unsat = u_ff + u_p + u_i + u_d
    u_p  = -k_p z_1                       (pid.kp [V/m])
    u_d  = -k_d z_2 = k_d (r' - v)        (pid.kd [V s/m]; measured velocity, no filter)
    u_i  = I[k]                           (integrator state [V])
    u    = sat(u_unsat, valve_command_limit)

**Feed-forward through the nominal valve and cylinder model.** With the nominal model of
``law.LAW_INPUTS`` (the plant's names): to follow r the cylinder needs the flow ``q = A r'``
(Eq. 2 without compressibility, leakage and disturbances) and, for the mass alone, the load
pressure ``P_L = P_1 - P_2 = m r'' / A`` (Eq. 1 without friction and load force). With
``P_1 + P_2 = P_s + P_r`` (the symmetric cylinder's operating point) both orifices of the valve
of Eq. (3) see the same drop, ``P_s - P_1 = P_2 - P_r = (P_s - P_r - P_L)/2`` for ``u >= 0``
and ``P_1 - P_r = P_s - P_2 = (P_s - P_r + P_L)/2`` for ``u < 0``, so ``q = k_q u
sqrt((P_s - P_r -+ P_L)/2)``. The sign of ``u`` is the sign of ``r'``; solving for ``u``::

    u_ff = pid.feedforward * A r' / (k_q sqrt(max(D_min, (P_s - P_r - sgn(r') m r''/A) / 2)))

``D_min`` = :data:`MIN_VALVE_DROP` of ``(P_s - P_r)/2`` keeps the root away from zero when
the demanded load pressure would use up the supply (then the valve cannot deliver the flow
anyway and the feedback takes over). ``pid.feedforward`` scales it: 1 = full model
feed-forward, 0 = plain PID.

**Integrator with back-calculation anti-windup** (tracking time ``T_t`` =
``pid.antiwindup_time``)::

    I' = k_i (r - y) + (u - u_unsat) / T_t

integrated over one sample with forward Euler for the error term and exactly for the tracking
term (``I += T k_i (r - y) + (1 - exp(-T/T_t)) (u - u_unsat)``), so the tracking stays stable
for any ``T_t`` relative to ``T``; then ``|I| <= pid.integral_limit``. While the valve
saturates, ``I`` settles where ``k_i (r - y) T_t = u_unsat - u`` instead of winding up, and
``u_unsat`` returns inside the limit as soon as the error allows. ``update_params`` keeps
``I`` (it is held in volts, so a new ``k_i`` does not bump the command).

Diagnostics: ``u, u_unsaturated, z1, z2, u_feedforward, u_p, u_i, u_d``. No prescribed bounds
(``BOUND_RATIOS = ()``); a non-finite value is a :class:`~ppc_controller.law.ControllerFault`.
The tuned defaults come from ``scripts/tune.sh --controller pid`` (docs/CONTROLLER.md, PID).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit

from axis_common.paramspec import ParamGroup, ParamSpec
from .law import KernelLaw, LawInputs, check_law_class, gains_from_values

__all__ = ["PID", "PIDGains", "PID_PARAMS", "PREFIX", "MIN_VALVE_DROP", "GAINS", "STATE", "pid_step"]

#: Name prefix of the PID parameters (``pid.kp``); the gains' attributes drop it (``kp``).
PREFIX = "pid."
#: Smallest valve pressure drop the feed-forward divides by, as a fraction of (P_s - P_r)/2.
MIN_VALVE_DROP = 0.05

#: Tuned defaults (scripts/tune.sh --controller pid; docs/CONTROLLER.md, PID).
PID_TUNED = {
    "pid.kp": 1050.0,
    "pid.ki": 235000.0,
    "pid.kd": 1.27,
    "pid.feedforward": 0.991,
    "pid.antiwindup_time": 0.01,
    "pid.integral_limit": 2.0,
}

PID_PARAMS = ParamGroup("ppc_controller", (
    ParamSpec("pid.kp", PID_TUNED["pid.kp"], "V/m",
              "PID: proportional gain on the position error r - y", min=0.0, max=1e7),
    ParamSpec("pid.ki", PID_TUNED["pid.ki"], "V/(m s)",
              "PID: integral gain on the position error r - y", min=0.0, max=1e9),
    ParamSpec("pid.kd", PID_TUNED["pid.kd"], "V s/m",
              "PID: derivative gain on the measured velocity error r' - v", min=0.0, max=1e5),
    ParamSpec("pid.feedforward", PID_TUNED["pid.feedforward"], "1",
              "PID: share of the model feed-forward A r' / (k_q sqrt(valve drop)) (1 = full, "
              "0 = none; nominal valve and cylinder model, see docs)", min=0.0, max=1.0),
    ParamSpec("pid.antiwindup_time", PID_TUNED["pid.antiwindup_time"], "s",
              "PID: back-calculation tracking time T_t of the anti-windup (smaller = the "
              "integrator follows the saturated command faster)",
              min=0.0, min_exclusive=True, max=1e3),
    ParamSpec("pid.integral_limit", PID_TUNED["pid.integral_limit"], "V",
              "PID: clamp |integrator| <= limit (a hard bound besides the back-calculation)",
              min=0.0, min_exclusive=True, max=1e3),
), title="PID baseline (feed-forward, back-calculation anti-windup)")


@dataclasses.dataclass(frozen=True, slots=True)
class PIDGains(LawInputs):
    """Every value the PID law is configured with; attribute = parameter name without
    ``pid.`` (immutable)."""

    kp: float               # k_p [V/m]
    ki: float               # k_i [V/(m s)]
    kd: float               # k_d [V s/m]
    feedforward: float      # share of u_ff [1]
    antiwindup_time: float  # T_t [s]
    integral_limit: float   # |I| <= limit [V]


@dataclasses.dataclass(frozen=True, slots=True)
class _Coefficients:
    ff_gain: float      # pid.feedforward * A / k_q [V s/m sqrt(Pa)]
    m_over_A: float     # m / A: P_L = m r'' / A [Pa s^2/m]
    half_drop: float    # (P_s - P_r) / 2 [Pa]
    min_drop: float     # D_min [Pa]
    T_ki: float         # T k_i [V/m]
    tracking: float     # 1 - exp(-T / T_t): exact back-calculation step [1]


def _coefficients(g: PIDGains) -> _Coefficients:
    half_drop = 0.5 * (g.supply_pressure - g.return_pressure)
    return _Coefficients(
        ff_gain=g.feedforward * g.piston_area / g.flow_gain,
        m_over_A=g.load_mass / g.piston_area,
        half_drop=half_drop,
        min_drop=MIN_VALVE_DROP * half_drop,
        T_ki=g.sample_time * g.ki,
        tracking=-math.expm1(-g.sample_time / g.antiwindup_time),
    )


#: The packed gains vector of :func:`pid_step`.
GAINS = ("ff_gain", "m_over_A", "half_drop", "min_drop", "T_ki", "tracking", "kp", "kd",
         "valve_command_limit", "integral_limit")
(_FF, _M_A, _HALF, _MIN, _TKI, _TRACK, _KP, _KD, _LIM, _ILIM) = range(len(GAINS))
#: The running state: the integrator I [V].
STATE = ("integral",)


@njit(cache=True, error_model="numpy", inline="always")
def _feedforward(g, r_dot, r_ddot):
    """u_ff [V] of the module docstring."""
    if r_dot == 0.0:
        return 0.0
    load_pressure = g[_M_A] * r_ddot  # P_L = m r'' / A
    drop = g[_HALF] - 0.5 * load_pressure if r_dot > 0.0 else g[_HALF] + 0.5 * load_pressure
    return g[_FF] * r_dot / math.sqrt(drop if drop > g[_MIN] else g[_MIN])


@njit(cache=True, error_model="numpy")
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
        ``state.integral`` [V], a view of ``state_vector``.
    diagnostics : tuple of float
        ``u, u_unsaturated, z1, z2, u_feedforward, u_p, u_i, u_d`` after :meth:`compute`.
    """

    controller_type = "pid"
    SUMMARY = "PID baseline with model feed-forward and anti-windup (not in the paper)"
    PARAMS = PID_PARAMS
    DIAGNOSTICS = (("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"),
                   ("u_feedforward", "V"), ("u_p", "V"), ("u_i", "V"), ("u_d", "V"))
    BOUND_RATIOS = ()
    ENFORCES_BOUNDS = False

    KERNEL = pid_step
    STATE = STATE
    NONFINITE_FIELDS = ("u", "z1", "z2")

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated, all-or-nothing); the integrator is kept."""
        gains = gains_from_values(PIDGains, PID, values, PREFIX)
        c = _coefficients(gains)
        vector = np.array([float(getattr(c, n) if hasattr(c, n) else getattr(gains, n))
                           for n in GAINS])
        self.gains, self._coef, self.vector = gains, c, vector

    def initial_state(self) -> np.ndarray:
        """Integrator at 0."""
        return np.zeros(len(STATE))

    def feedforward(self, r_dot: float, r_ddot: float) -> float:
        """u_ff [V] of the module docstring for reference velocity and acceleration."""
        return _feedforward(self.vector, float(r_dot), float(r_ddot))


check_law_class(PID, PIDGains, PREFIX)
