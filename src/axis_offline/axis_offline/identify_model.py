"""The grey-box model that :mod:`axis_offline.identify_fit` fits: the axis of Eqs. (1)-(3)
with constant coefficients, driven by the recorded command.

Main entries: :data:`FIT_PARAMETERS` (what a fit can estimate: the plant parameter each one
sets, its symbol, unit and scale), :data:`KNOWN` (the geometry and constants it takes as
given), :func:`theta_of` / :func:`known_of` (the vectors of a plant parameter set) and
:func:`shoot` (compiled: every shooting segment simulated from its own initial state). The
integrator is the plant's (classic RK4, ``integrator_substeps`` per sample, the command held
over the sample), so a model with the true constant coefficients predicts a recording of the
simulated axis exactly up to its time-varying parts (docs/IDENTIFICATION.md, "The model").
No rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from axis_common.jit import njit
from numba import prange

__all__ = ["FitParameter", "FIT_PARAMETERS", "DEFAULT_FREE", "VALVE", "KNOWN", "STATE_SCALE",
           "theta_of", "known_of", "shoot", "shoot_valve", "free_run"]


@dataclass(frozen=True)
class FitParameter:
    """A coefficient of the model: the plant parameter it sets (``plant``), its symbol and
    unit, the scale the optimiser sees it in, the range a fit searches (``span``: factors of
    the nominal value, or of the scale where the nominal is smaller; None: unbounded), the
    controller parameters that take the estimate (the nominal model) and the excitation that
    determines it."""

    plant: str
    symbol: str
    unit: str
    scale: float
    span: tuple[float, float] | None
    controller: tuple[str, ...]
    excitation: str

    def limits(self, nominal: float) -> tuple[float, float]:
        """``(low, high)`` a fit searches, around the nominal value."""
        if self.span is None:
            return -math.inf, math.inf
        ref = max(abs(nominal), 0.1 * self.scale)
        return self.span[0] * ref, self.span[1] * ref


#: Every coefficient a fit can estimate, in the order of the model's theta vector.
FIT_PARAMETERS = (
    FitParameter("load_mass", "m", "kg", 30.0, (0.2, 5.0), ("load_mass",),
                 "accelerations: a band of 5-40 Hz at a few 0.1 mm"),
    FitParameter("bulk_modulus", "beta_e", "Pa", 7e8, (0.2, 5.0), ("bulk_modulus",),
                 "fast pressure transients (V dP/dt / beta_e next to the flow A v): the band "
                 "above 20 Hz, where the oil spring carries the load's acceleration"),
    FitParameter("flow_gain", "k_q", "m^4/(s V sqrt(N))", 7.937e-8, (0.2, 5.0), ("flow_gain",),
                 "valve openings of both signs over a range of pressure drops"),
    FitParameter("internal_leakage.offset", "C_t", "m^5/(N s)", 7e-12, (0.0, 20.0),
                 ("backstepping.internal_leakage",),
                 "holds under a load (a steady pressure difference with the piston at rest)"),
    FitParameter("viscous_friction.offset", "a_1", "N s/m", 4000.0, (0.0, 10.0),
                 ("velocity_observer.viscous_friction", "backstepping.viscous_friction"),
                 "motion over a range of speeds (slow ramps and fast sweeps)"),
    FitParameter("coulomb_friction.offset", "a_2", "N", 100.0, (0.0, 10.0),
                 ("velocity_observer.coulomb_friction", "backstepping.coulomb_friction"),
                 "slow ramps through zero velocity in both directions"),
    FitParameter("stribeck_friction.offset", "a_3", "N", 100.0, (0.0, 10.0),
                 ("velocity_observer.stribeck_friction", "backstepping.stribeck_friction"),
                 "very slow motion (|v| < 10 mm/s), where the Stribeck term lives"),
    FitParameter("load_force.offset", "f_0", "N", 1000.0, None,
                 ("backstepping.load_force",),
                 "holds and slow motion (the pressure difference at rest carries it)"),
    FitParameter("supply_pressure", "P_s", "Pa", 1e7, (0.5, 2.0), ("supply_pressure",),
                 "large openings of both signs (the flow's square root of P_s - P1 and "
                 "P1 - P_r)"),
    # the servo valve's spool (docs/MODEL.md, "The real axis"): fitted where the nominal valve
    # is not ideal (valve.natural_frequency > 0); the controller's valve-lag term needs
    # delay_compensation = 1, so plant.yaml gives the estimate to the plant only
    FitParameter("valve.natural_frequency", "f_n", "Hz", 100.0, (0.2, 5.0), (),
                 "a band up to and above a third of the valve's bandwidth (the spool's phase "
                 "lag shows in the pressures' response to the command)"),
    FitParameter("valve.damping_ratio", "zeta", "1", 0.7, (0.1, 4.0), (),
                 "a band around the valve's bandwidth (its resonance)"),
)
_INDEX = {p.plant: i for i, p in enumerate(FIT_PARAMETERS)}
#: what a fit estimates unless told otherwise (every coefficient of the ideal-valve axis)
DEFAULT_FREE = tuple(p.plant for p in FIT_PARAMETERS[:9])
#: the spool's coefficients, fitted where the nominal valve is not ideal (the damping only
#: when asked: the data rarely reach the resonance)
VALVE = ("valve.natural_frequency", "valve.damping_ratio")
#: the plant parameters the model takes as given (geometry, return line, friction shapes,
#: the sample time and the integrator), in the order of the known vector
KNOWN = ("piston_area", "chamber1_volume", "chamber2_volume", "return_pressure",
         "friction_shape_c1", "friction_shape_c2", "friction_shape_c3", "sample_time",
         "integrator_substeps")
#: the scale of each state (y [m], v [m/s], P1 [Pa], P2 [Pa], with the valve the spool's
#: position [V] and velocity [V/s]) as the optimiser sees it
STATE_SCALE = np.array([1e-3, 1e-2, 1e6, 1e6, 1.0, 1e3])


def theta_of(plant: Mapping[str, object]) -> np.ndarray:
    """The model's theta vector (:data:`FIT_PARAMETERS` order) of a plant parameter set."""
    return np.array([float(plant[p.plant]) for p in FIT_PARAMETERS])  # type: ignore[arg-type]


def known_of(plant: Mapping[str, object]) -> np.ndarray:
    """The known vector (:data:`KNOWN` order) of a plant parameter set."""
    return np.array([float(plant[name]) for name in KNOWN])  # type: ignore[arg-type]


@njit(cache=True, error_model="numpy")
def _rhs(th, kn, y, v, P1, P2, u, f):
    """``(y', v', P1', P2')`` with the valve's flows of the opening ``u`` [V]: Eqs. (1)-(3)
    as the plant kernel (axis_common.physics) has them, written apart on purpose: constant coefficients
    in the fit's theta layout and a load force per segment (the plant's kernel reads profiles
    from its packed vector), and an independent implementation is what test_identify.py
    checks against the plant."""
    m, beta, kq, Ct, a1, a2, a3, Ps = th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[8]
    A, V01, V02, Pr, c1, c2, c3 = kn[0], kn[1], kn[2], kn[3], kn[4], kn[5], kn[6]
    dP = P1 - P2
    dv = (A * dP - a1 * v - a2 * math.tanh(c1 * v)
          - a3 * (math.tanh(c2 * v) - math.tanh(c3 * v)) + f) / m
    kqu = kq * u
    if u >= 0.0:
        q1 = kqu * math.sqrt(abs(Ps - P1))
        q2 = kqu * math.sqrt(abs(P2 - Pr))
    else:
        q1 = kqu * math.sqrt(abs(P1 - Pr))
        q2 = kqu * math.sqrt(abs(Ps - P2))
    leak = Ct * dP
    dP1 = beta * (-A * v - leak + q1) / (V01 + A * y)
    dP2 = beta * (A * v + leak - q2) / (V02 - A * y)
    return v, dv, dP1, dP2


@njit(cache=True, error_model="numpy")
def _sample(th, kn, y, v, P1, P2, u, f):
    """One sample with ``u`` held and the load force ``f``: ``integrator_substeps`` classic
    RK4 steps."""
    n = int(kn[8])
    h = kn[7] / n
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        k1y, k1v, k1a, k1b = _rhs(th, kn, y, v, P1, P2, u, f)
        k2y, k2v, k2a, k2b = _rhs(th, kn, y + half * k1y, v + half * k1v, P1 + half * k1a,
                                  P2 + half * k1b, u, f)
        k3y, k3v, k3a, k3b = _rhs(th, kn, y + half * k2y, v + half * k2v, P1 + half * k2a,
                                  P2 + half * k2b, u, f)
        k4y, k4v, k4a, k4b = _rhs(th, kn, y + h * k3y, v + h * k3v, P1 + h * k3a,
                                  P2 + h * k3b, u, f)
        y += sixth * (k1y + 2.0 * (k2y + k3y) + k4y)
        v += sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
        P1 += sixth * (k1a + 2.0 * (k2a + k3a) + k4a)
        P2 += sixth * (k1b + 2.0 * (k2b + k3b) + k4b)
    return y, v, P1, P2


@njit(cache=True, error_model="numpy")
def _sample_valve(th, kn, y, v, P1, P2, xs, vs, u, f):
    """One sample with the spool: x_v'' = w_n (w_n (u - x_v) - 2 zeta x_v'), the flows of
    x_v; RK4 as :func:`_sample`."""
    n = int(kn[8])
    h = kn[7] / n
    half, sixth = 0.5 * h, h / 6.0
    wn = 2.0 * math.pi * th[9]
    zeta = th[10]
    for _ in range(n):
        k1y, k1v, k1a, k1b = _rhs(th, kn, y, v, P1, P2, xs, f)
        k1x, k1s = vs, wn * (wn * (u - xs) - 2.0 * zeta * vs)
        x2, s2 = xs + half * k1x, vs + half * k1s
        k2y, k2v, k2a, k2b = _rhs(th, kn, y + half * k1y, v + half * k1v, P1 + half * k1a,
                                  P2 + half * k1b, x2, f)
        k2x, k2s = s2, wn * (wn * (u - x2) - 2.0 * zeta * s2)
        x3, s3 = xs + half * k2x, vs + half * k2s
        k3y, k3v, k3a, k3b = _rhs(th, kn, y + half * k2y, v + half * k2v, P1 + half * k2a,
                                  P2 + half * k2b, x3, f)
        k3x, k3s = s3, wn * (wn * (u - x3) - 2.0 * zeta * s3)
        x4, s4 = xs + h * k3x, vs + h * k3s
        k4y, k4v, k4a, k4b = _rhs(th, kn, y + h * k3y, v + h * k3v, P1 + h * k3a,
                                  P2 + h * k3b, x4, f)
        k4x, k4s = s4, wn * (wn * (u - x4) - 2.0 * zeta * s4)
        y += sixth * (k1y + 2.0 * (k2y + k3y) + k4y)
        v += sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
        P1 += sixth * (k1a + 2.0 * (k2a + k3a) + k4a)
        P2 += sixth * (k1b + 2.0 * (k2b + k3b) + k4b)
        xs += sixth * (k1x + 2.0 * (k2x + k3x) + k4x)
        vs += sixth * (k1s + 2.0 * (k2s + k3s) + k4s)
    return y, v, P1, P2, xs, vs


@njit(cache=True, error_model="numpy", parallel=True)
def shoot_valve(th, kn, x0, load, u, starts, length, out):
    """:func:`shoot` with the spool: states (y, v, P1, P2, x_v, x_v')."""
    for s in prange(x0.shape[0]):
        y, v, P1, P2, xs, vs = x0[s, 0], x0[s, 1], x0[s, 2], x0[s, 3], x0[s, 4], x0[s, 5]
        f = th[7] + load[s]
        k0 = starts[s]
        out[s, 0, 0], out[s, 0, 1], out[s, 0, 2] = y, v, P1
        out[s, 0, 3], out[s, 0, 4], out[s, 0, 5] = P2, xs, vs
        for j in range(length):
            y, v, P1, P2, xs, vs = _sample_valve(th, kn, y, v, P1, P2, xs, vs, u[k0 + j], f)
            out[s, j + 1, 0], out[s, j + 1, 1], out[s, j + 1, 2] = y, v, P1
            out[s, j + 1, 3], out[s, j + 1, 4], out[s, j + 1, 5] = P2, xs, vs


@njit(cache=True, error_model="numpy", parallel=True)
def shoot(th, kn, x0, load, u, starts, length, out):
    """Segment ``s`` from state ``x0[s]`` at sample ``starts[s]`` over ``length`` samples of
    the command ``u``, its load force ``theta``'s f_0 + ``load[s]``: ``out[s, j]`` is the
    state at sample ``starts[s] + j`` (j = 0 .. length; ``out[s, 0] = x0[s]``). A state that
    stops being finite stays NaN."""
    for s in prange(x0.shape[0]):
        y, v, P1, P2 = x0[s, 0], x0[s, 1], x0[s, 2], x0[s, 3]
        f = th[7] + load[s]
        k0 = starts[s]
        out[s, 0, 0], out[s, 0, 1], out[s, 0, 2], out[s, 0, 3] = y, v, P1, P2
        for j in range(length):
            y, v, P1, P2 = _sample(th, kn, y, v, P1, P2, u[k0 + j], f)
            out[s, j + 1, 0], out[s, j + 1, 1], out[s, j + 1, 2], out[s, j + 1, 3] = \
                y, v, P1, P2


@njit(cache=True, error_model="numpy")
def _free_run(th, kn, x0, u, force, out):
    y, v, P1, P2 = x0[0], x0[1], x0[2], x0[3]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = y, v, P1, P2
    for k in range(u.size):
        y, v, P1, P2 = _sample(th, kn, y, v, P1, P2, u[k], th[7] + force[k])
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2], out[k + 1, 3] = y, v, P1, P2


def free_run(theta: np.ndarray, known: np.ndarray, x0: np.ndarray, u: np.ndarray,
             force: np.ndarray | None = None) -> np.ndarray:
    """The model simulated freely from ``x0`` over the whole command ``u`` (and a load force
    ``force[k]`` [N] on top of theta's f_0 over sample k): ``(len(u) + 1, 4)`` states (the
    validation's free simulation, not a one-step prediction)."""
    u = np.ascontiguousarray(u, float)
    force = np.zeros(u.size) if force is None else np.ascontiguousarray(force, float)
    x0 = np.asarray(x0, float).ravel()
    if x0.size == 6:  # with the spool: one segment of shoot_valve, the force per sample
        out = np.empty((u.size + 1, 6))
        _free_run_valve(theta, known, x0, u, force, out)
        return out
    out = np.empty((u.size + 1, 4))
    _free_run(theta, known, x0, u, force, out)
    return out


@njit(cache=True, error_model="numpy")
def _free_run_valve(th, kn, x0, u, force, out):
    y, v, P1, P2, xs, vs = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3], out[0, 4], out[0, 5] = y, v, P1, P2, xs, vs
    for k in range(u.size):
        y, v, P1, P2, xs, vs = _sample_valve(th, kn, y, v, P1, P2, xs, vs, u[k],
                                             th[7] + force[k])
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = y, v, P1
        out[k + 1, 3], out[k + 1, 4], out[k + 1, 5] = P2, xs, vs
