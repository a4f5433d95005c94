"""The controller's velocity source: the measured v, or an observer's estimate from y (and P).

Main entries: :func:`pack_source` (a run's velocity source), :func:`law_state` (compiled, one
call per sample), :func:`discretise` (the observer design). The three observers, why
``pressure`` at 1500 rad/s is the default: docs/MODEL.md, "Sensors and the velocity estimate";
their discretisation and start: docs/ARCHITECTURE.md, "The velocity observer". No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit
from axis_common.paramspec import ParamSpec

__all__ = ["VELOCITY_SPECS", "VELOCITY_SOURCES", "OBSERVER_MODELS", "ESTIMATOR_VECTOR",
           "ESTIMATOR_STATE", "pack", "initial_state", "estimate", "discretise", "pack_source",
           "repack_source", "law_state", "estimating"]

VELOCITY_SOURCES = ("measured", "estimated")
OBSERVER_MODELS = ("pressure", "luenberger", "kinematic")

VELOCITY_SPECS = (
    ParamSpec("velocity_source", "measured", "",
              "Velocity the law gets: measured = v of the state message; estimated = the "
              "observer's v_hat from the measured y, P1, P2 (ppc_controller.velocity)",
              choices=VELOCITY_SOURCES, read_only=True),
    ParamSpec("velocity_observer.model", "pressure", "",
              "Velocity observer: pressure = nominal load model driven by A (P1 - P2) with "
              "a lumped disturbance state; luenberger = the same without it (biased by any "
              "unmodelled force); kinematic = third-order observer of y alone (no model)",
              choices=OBSERVER_MODELS, read_only=True),
    ParamSpec("velocity_observer.bandwidth", 1500.0, "rad/s",
              "Velocity observer: every pole of its error dynamics at z = exp(-bandwidth T) "
              "(continuous (s + bandwidth)^n)", min=0.0, min_exclusive=True, max=2e4),
    ParamSpec("velocity_observer.viscous_friction", 4000.0, "N s/m",
              "Velocity observer: nominal viscous friction a_1 of its load model "
              "(the Section 4 offset)", min=0.0, max=1e7),
    ParamSpec("velocity_observer.coulomb_friction", 0.0, "N",
              "Velocity observer: Coulomb friction a_2 taken as a known input of the pressure "
              "models at the estimated velocity (shape friction_shape_c1); 0 = lumped into the "
              "disturbance (default: at rest the steep tanh feeds the estimate's error back, "
              "docs/MODEL.md)", min=0.0, max=1e7),
    ParamSpec("velocity_observer.stribeck_friction", 0.0, "N",
              "Velocity observer: Stribeck friction a_3 as a known input like a_2 (shapes "
              "friction_shape_c2, c3); 0 = lumped into the disturbance", min=0.0, max=1e7),
)

#: The packed vector of :func:`estimate`: Phi (row-major), Gamma_0, Gamma_1, K, then the
#: start coefficients of the model, A/m and a_1/m (0 for kinematic), and the third-state flag
#: (1: the third state is estimated, 0: it stays 0).
ESTIMATOR_VECTOR = (tuple(f"Phi{i}{j}" for i in range(3) for j in range(3))
                    + tuple(f"Gamma0_{i}" for i in range(3))
                    + tuple(f"Gamma1_{i}" for i in range(3))
                    + ("K0", "K1", "K2", "A_over_m", "a1_over_m", "third_state"))
_PHI, _G0, _G1, _K = 0, 9, 12, 15
_A_M, _A1_M, _THIRD = 18, 19, 20
#: The running state ``es``: the estimates (the third is a_hat or d_hat, 0 for luenberger),
#: the previous pressure difference, a started flag.
ESTIMATOR_STATE = ("y_hat", "v_hat", "third", "delta_P_previous", "started")
_STARTED = 4


def _get(source, name: str) -> float:
    """``source[name]`` of a mapping, else ``source.name`` (e.g. a law's frozen gains)."""
    if isinstance(source, Mapping):
        return float(source[name])
    return float(getattr(source, name))


def _expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a 24-term Taylor series (small,
    well-scaled matrices; numpy only, deterministic)."""
    norm = float(np.max(np.sum(np.abs(M), axis=1)))
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.0 else 0
    X = M / 2.0 ** s
    E, term = np.eye(M.shape[0]), np.eye(M.shape[0])
    for n in range(1, 25):
        term = term @ X / n
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def discretise(T: float, A_over_m: float, a1_over_m: float, omega: float,
               order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Gamma_0, Gamma_1, K)`` (docs/ARCHITECTURE.md, "The velocity observer") at ``T``: the
    model ``y' = v, v' = A/m dP - a_1/m v + x_3, x_3' = 0``, gains for its first ``order``
    (2 or 3) states (``K[2] = 0`` for 2). ``A/m = a_1/m = 0`` is the kinematic model."""
    M = np.zeros((5, 5))  # (y, v, x3, dP, dP'): x' = Ac x + B dP, dP' = w, w' = 0
    M[0, 1], M[1, 1], M[1, 2], M[1, 3], M[3, 4] = 1.0, -a1_over_m, 1.0, A_over_m, 1.0
    E = _expm(M * T)
    Phi, Gamma0, Gamma1 = E[:3, :3].copy(), E[:3, 3].copy(), E[:3, 4] / T
    n = order
    P = Phi[:n, :n]
    O = np.array([P[0, :] @ np.linalg.matrix_power(P, i) for i in range(n)])  # C Phi^(i+1)
    lam = math.exp(-omega * T)
    alpha = np.linalg.matrix_power(P - lam * np.eye(n), n)  # (z - lam)^n at Phi
    K = np.zeros(3)
    K[:n] = alpha @ np.linalg.solve(O, np.eye(n)[:, n - 1])
    return Phi, Gamma0, Gamma1, K


def _spec_value(values, name: str):
    spec = next(s for s in VELOCITY_SPECS if s.name == name)
    return spec.validate(values[name]) if name in values else spec.default


def pack(values, physical) -> np.ndarray:
    """The :data:`ESTIMATOR_VECTOR` of the ``velocity_observer.*`` values (defaults for those
    missing) and the nominal model: ``piston_area``, ``load_mass`` and ``sample_time`` from
    ``physical`` (a mapping such as the law's value set, or an object with these attributes
    such as its gains; ``sample_time`` is taken from ``values`` if it holds one)."""
    T = float(values["sample_time"]) if "sample_time" in values else _get(physical, "sample_time")
    model = _spec_value(values, "velocity_observer.model")
    omega = float(_spec_value(values, "velocity_observer.bandwidth"))
    if model == "kinematic":
        A_over_m = a1_over_m = 0.0
    else:
        m = _get(physical, "load_mass")
        A_over_m = _get(physical, "piston_area") / m
        a1_over_m = float(_spec_value(values, "velocity_observer.viscous_friction")) / m
    order = 2 if model == "luenberger" else 3
    Phi, Gamma0, Gamma1, K = discretise(T, A_over_m, a1_over_m, omega, order)
    ev = np.concatenate([Phi.ravel(), Gamma0, Gamma1, K,
                         [A_over_m, a1_over_m, 1.0 if order == 3 else 0.0]]).astype(np.float64)
    if not np.all(np.isfinite(ev)):
        raise ValueError(f"velocity observer design is not finite: {ev!r}")
    return ev


def initial_state(y0: float, v0: float = 0.0) -> np.ndarray:
    """The observer state ``es`` (:data:`ESTIMATOR_STATE`) before the first sample."""
    return np.array([float(y0), float(v0), 0.0, 0.0, 0.0], dtype=np.float64)


@njit(cache=True, error_model="numpy")
def estimate(ev, es, y_m, P1_m, P2_m):
    """``v_hat`` [m/s] of this sample from the measured ``y_m`` [m], ``P1_m``, ``P2_m`` [Pa];
    advances ``es`` in place (one call per sample, in order)."""
    dP = P1_m - P2_m
    y, v, x3 = es[0], es[1], es[2]
    if es[_STARTED] == 0.0:
        # no previous pressure: no prediction; the third state makes the acceleration zero
        yb, vb = y, v
        xb = ev[_THIRD] * (ev[_A1_M] * v - ev[_A_M] * dP)
        es[_STARTED] = 1.0
    else:
        u0 = es[3]
        du = dP - u0
        yb = (ev[_PHI] * y + ev[_PHI + 1] * v + ev[_PHI + 2] * x3
              + ev[_G0] * u0 + ev[_G1] * du)
        vb = (ev[_PHI + 3] * y + ev[_PHI + 4] * v + ev[_PHI + 5] * x3
              + ev[_G0 + 1] * u0 + ev[_G1 + 1] * du)
        xb = (ev[_PHI + 6] * y + ev[_PHI + 7] * v + ev[_PHI + 8] * x3
              + ev[_G0 + 2] * u0 + ev[_G1 + 2] * du)
    e = y_m - yb
    es[0] = yb + ev[_K] * e
    es[1] = vb + ev[_K + 1] * e
    es[2] = xb + ev[_K + 2] * e
    es[3] = dP
    return es[1]


#: The packed velocity source of a run (one vector for the compiled loop and the node): the
#: source flag (1 = estimated), the nominal friction input (a_2 / A, a_3 / A [Pa], c_1, c_2,
#: c_3 [s/m]), then :data:`ESTIMATOR_VECTOR`, then :data:`ESTIMATOR_STATE`.
_NE, _NS = len(ESTIMATOR_VECTOR), len(ESTIMATOR_STATE)
_FR = 1        # friction input
_EV = _FR + 5  # estimator vector
_ES = _EV + _NE  # estimator state


def pack_source(values: Mapping[str, object]) -> np.ndarray:
    """The velocity source of a controller value set (its ``velocity_*`` entries and the
    nominal model of ``LAW_INPUTS``), state at the start."""
    flag = 1.0 if _spec_value(values, "velocity_source") == "estimated" else 0.0
    area = float(values["piston_area"])
    friction = [float(_spec_value(values, "velocity_observer.coulomb_friction")) / area,
                float(_spec_value(values, "velocity_observer.stribeck_friction")) / area,
                float(values["friction_shape_c1"]), float(values["friction_shape_c2"]),
                float(values["friction_shape_c3"])]
    return np.concatenate(([flag], friction, pack(values, values), np.zeros(_NS)))


def repack_source(vector: np.ndarray, values: Mapping[str, object]) -> np.ndarray:
    """A live change of the observer's tuning: a new design, the running state kept."""
    return carry_source(pack_source(values), vector)


def carry_source(out: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``out`` (a new :func:`pack_source`) with the running state of ``vector``."""
    out[_ES:] = vector[_ES:]
    return out


def warm_up(vs: np.ndarray, kernel=None) -> None:
    """Load (or compile) :func:`law_state` (or the ``kernel`` bound to it) now, not at the
    first sample: one call on a copy of the packed source, thrown away."""
    (kernel or law_state)(vs.copy(), 0.0, 0.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def estimating(vs):
    """Whether the source ``vs`` estimates the velocity (else :func:`law_state` passes the
    measured state on unchanged)."""
    return vs[0] != 0.0


@njit(cache=True, error_model="numpy", inline="always")
def law_state(vs, y_m, v_m, P1_m, P2_m):
    """The state the law gets from the measured one: ``(y, v, P1, P2)`` with ``v`` the
    measured velocity or the estimate (the observer starts at the first measured position, at
    rest). The nominal Coulomb and Stribeck friction at the last estimate enter the pressure
    models as a known force, i.e. as a pressure difference ``F(v_hat) / A`` taken off
    ``P1 - P2``, so that their switch at a velocity reversal is not left to the lumped
    disturbance. One call per sample, in order."""
    if not estimating(vs):
        return y_m, v_m, P1_m, P2_m
    es = vs[_ES:]
    if es[_STARTED] == 0.0:
        es[0], es[1] = y_m, 0.0
    vh = es[1]
    friction = (vs[_FR] * math.tanh(vs[_FR + 2] * vh)
                + vs[_FR + 1] * (math.tanh(vs[_FR + 3] * vh) - math.tanh(vs[_FR + 4] * vh)))
    v = estimate(vs[_EV:_ES], es, y_m, P1_m - friction, P2_m)
    return y_m, v, P1_m, P2_m
