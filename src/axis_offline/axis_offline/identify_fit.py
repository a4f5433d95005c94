"""The grey-box fit: multiple shooting of :mod:`axis_offline.identify_model` against a
recording's measured position and pressures, with scipy's trust-region least squares.

Main entries: :class:`Signals` (what a fit reads: the command as applied and the measured y,
P1, P2 at one sample time), :func:`fit` (estimates, 95 % intervals, correlations, warnings and
the held-out free simulation) and :class:`FitResult`. The method and why: docs/IDENTIFICATION.md,
"The fit". No rclpy.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .identify_model import (DEFAULT_FREE, FIT_PARAMETERS, STATE_SCALE, free_run, known_of,
                             shoot, theta_of)

__all__ = ["Signals", "FitResult", "fit", "fit_percent", "INTERVAL_SHARE", "CORRELATION_LIMIT"]

#: a 95 % interval wider than this share of the estimate (either side) flags it undetermined
INTERVAL_SHARE = 0.2
#: |correlation| above this between two estimates flags both
CORRELATION_LIMIT = 0.95
#: a residual that is not finite (the model left its domain): this many noise levels
_NOT_FINITE = 1e3
_Z95 = 1.959963984540054
_CHANNELS = ("y", "P1", "P2")


@dataclass
class Signals:
    """A recording as a fit reads it: ``u[k]`` [V] the command applied from sample k to k+1,
    ``y`` [m], ``P1``, ``P2`` [Pa] what the sensors measured at sample k, ``T`` [s]."""

    T: float
    u: np.ndarray
    y: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    source: str = ""

    def __len__(self) -> int:
        return len(self.y)

    def part(self, start: int, stop: int) -> "Signals":
        return Signals(self.T, self.u[start:stop], self.y[start:stop], self.P1[start:stop],
                       self.P2[start:stop], self.source)


@dataclass
class FitResult:
    """Estimates of the free parameters (plant names), their standard errors and 95 %
    intervals, the correlation matrix (``free`` order), the noise levels found, the held-out
    free simulation's fit % per channel and the warnings (one per undetermined estimate)."""

    free: tuple[str, ...]
    estimate: dict[str, float]
    std: dict[str, float]
    interval: dict[str, tuple[float, float]]
    correlation: np.ndarray
    noise: dict[str, float]
    validation_fit: dict[str, float]
    warnings: list[str]
    plant: dict[str, object]
    samples: dict[str, int]
    iterations: int
    cost: float
    validation: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""
    seconds: float = 0.0

    @property
    def undetermined(self) -> tuple[str, ...]:
        return tuple(name for name in self.free if any(w.startswith(name + ":")
                                                       for w in self.warnings))


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """``100 (1 - ||x - x_sim|| / ||x - mean(x)||)``, the NRMSE fit of MATLAB's ``compare``
    (-inf when the simulation is not finite)."""
    if not np.all(np.isfinite(simulated)):
        return -np.inf
    spread = np.linalg.norm(measured - measured.mean())
    return float(100.0 * (1.0 - np.linalg.norm(measured - simulated) / spread)) if spread \
        else -np.inf


def _noise_level(x: np.ndarray, floor: float) -> float:
    """A robust white-noise level: the second differences' MAD / sqrt(6), and at least the
    rounding noise q / sqrt(12) of a signal quantised to steps q (the smallest change)."""
    d2 = np.diff(x, 2)
    level = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))
    steps = np.abs(np.diff(x))
    steps = steps[steps > 0.0]
    q = float(steps.min()) if steps.size else 0.0
    return max(level, q / np.sqrt(12.0), floor)


def _velocity(y: np.ndarray, T: float, half: int = 5) -> np.ndarray:
    """A smoothed central-difference velocity of ``y`` (the shooting's first guess of v)."""
    pad = np.pad(y, half, mode="edge")
    return (pad[2 * half:] - pad[:-2 * half]) / (2 * half * T)


class _Problem:
    """The shooting problem of one training part: variables ``z`` = the free coefficients
    over their scales, then every segment's initial state over :data:`STATE_SCALE`."""

    def __init__(self, data: Signals, theta0: np.ndarray, known: np.ndarray,
                 free_index: np.ndarray, length: int) -> None:
        self.theta0, self.known, self.free_index, self.length = theta0, known, free_index, length
        self.scale = np.array([FIT_PARAMETERS[i].scale for i in free_index])
        segments = (len(data) - 1) // length
        if segments < 2:
            raise ValueError(f"the training part has {len(data)} samples: too short for two "
                             f"shooting segments of {length}")
        self.starts = np.arange(segments, dtype=np.int64) * length
        idx = self.starts[:, None] + np.arange(length)
        self.measured = np.stack([data.y[idx], data.P1[idx], data.P2[idx]])  # (3, S, L)
        self.u = np.ascontiguousarray(data.u, float)
        self.out = np.empty((segments, length + 1, 4))
        self.sigma = np.ones(3)
        self.defect_sigma = np.ones(4)
        v = _velocity(data.y, data.T)
        s = self.starts
        self.x0_guess = np.stack([data.y[s], v[s], data.P1[s], data.P2[s]], axis=1)

    @property
    def segments(self) -> int:
        return len(self.starts)

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = len(self.free_index)
        theta = self.theta0.copy()
        theta[self.free_index] = z[:p] * self.scale
        return theta, z[p:].reshape(-1, 4) * STATE_SCALE

    def z0(self, theta: np.ndarray, x0: np.ndarray) -> np.ndarray:
        return np.concatenate([theta[self.free_index] / self.scale,
                               (x0 / STATE_SCALE).ravel()])

    def predict(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta, x0 = self.split(z)
        shoot(theta, self.known, np.ascontiguousarray(x0), self.u, self.starts, self.length,
              self.out)
        return self.out, x0

    def residuals(self, z: np.ndarray) -> np.ndarray:
        out, x0 = self.predict(z)
        L = self.length
        meas = (np.moveaxis(out[:, :L, [0, 2, 3]], 2, 0) - self.measured) \
            / self.sigma[:, None, None]
        defect = (out[:-1, L, :] - x0[1:]) / self.defect_sigma
        r = np.concatenate([meas.ravel(), defect.ravel()])
        r[~np.isfinite(r)] = _NOT_FINITE
        return r

    def sparsity(self):
        from scipy.sparse import coo_matrix, hstack

        S, L, p = self.segments, self.length, len(self.free_index)
        rows_meas = 3 * S * L
        seg_of_row = np.tile(np.repeat(np.arange(S), L), 3)  # (channel, segment, j) order
        r = np.repeat(np.arange(rows_meas), 4)
        c = (seg_of_row[:, None] * 4 + np.arange(4)).ravel()
        d_rows = rows_meas + np.arange((S - 1) * 4)
        d_seg = np.repeat(np.arange(S - 1), 4)
        r = np.concatenate([r, np.repeat(d_rows, 4), d_rows])
        c = np.concatenate([c, (d_seg[:, None] * 4 + np.arange(4)).ravel(),
                            (d_seg + 1) * 4 + np.tile(np.arange(4), S - 1)])
        n_rows = rows_meas + (S - 1) * 4
        states = coo_matrix((np.ones(len(r)), (r, c)), shape=(n_rows, 4 * S))
        return hstack([np.ones((n_rows, p)), states]).tocsr()

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        p = len(self.free_index)
        low = np.full(p + 4 * self.segments, -np.inf)
        low[:p] = [FIT_PARAMETERS[i].lower / FIT_PARAMETERS[i].scale for i in self.free_index]
        return low, np.full_like(low, np.inf)


def _solve(problem: _Problem, z0: np.ndarray, max_nfev: int):
    from scipy.optimize import least_squares

    low, high = problem.bounds()
    finite = np.isfinite(low)
    z0 = z0.copy()
    z0[finite] = np.maximum(z0[finite], low[finite] + 1e-6)
    return least_squares(problem.residuals, z0, jac_sparsity=problem.sparsity(),
                         bounds=(low, high), method="trf", tr_solver="lsmr", x_scale="jac",
                         ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=max_nfev)


def _covariance(jac, p: int, dof: int, cost: float) -> np.ndarray:
    """Covariance of the first ``p`` variables (the coefficients), the segments' states
    marginalised through the Schur complement of the Gauss-Newton matrix J^T J."""
    from scipy.sparse.linalg import splu

    H = (jac.T @ jac).tocsc()
    Hpp = H[:p, :p].toarray()
    Hpx = H[:p, p:].toarray()
    lu = splu(H[p:, p:].tocsc())
    schur = Hpp - Hpx @ lu.solve(Hpx.T.copy())
    s2 = 2.0 * cost / max(dof, 1)
    return s2 * np.linalg.pinv(schur, rcond=1e-14)


def _warnings(free: Sequence[str], est: np.ndarray, std: np.ndarray,
              corr: np.ndarray) -> list[str]:
    out = []
    by_name = {q.plant: q for q in FIT_PARAMETERS}
    for i, name in enumerate(free):
        q = by_name[name]
        reasons = []
        reference = max(abs(est[i]), 0.1 * q.scale)
        if not np.isfinite(std[i]) or _Z95 * std[i] > INTERVAL_SHARE * reference:
            share = _Z95 * std[i] / reference if np.isfinite(std[i]) else np.inf
            reasons.append(f"95 % interval +-{100 * share:.0f} % of the estimate "
                           f"(over {100 * INTERVAL_SHARE:.0f} %)")
        partners = [free[j] for j in range(len(free))
                    if j != i and abs(corr[i, j]) > CORRELATION_LIMIT]
        if partners:
            reasons.append("correlated with " + ", ".join(
                f"{n} ({corr[i, free.index(n)]:+.3f})" for n in partners))
        if reasons:
            out.append(f"{name}: undetermined by this recording ({'; '.join(reasons)}); "
                       f"the excitation that determines it: {q.excitation}")
    return out


def _validation(theta, known, data: Signals, length: int) -> tuple[dict, dict]:
    """The held-out part in free simulation from an initial state fitted to its first
    ``length`` samples (the coefficients fixed): fit % and the traces."""
    from scipy.optimize import least_squares

    v = _velocity(data.y, data.T)
    x_init = np.array([data.y[0], v[0], data.P1[0], data.P2[0]])
    head = np.stack([data.y[:length], data.P1[:length], data.P2[:length]])
    sig = np.array([_noise_level(data.y, 1e-9), _noise_level(data.P1, 1e2),
                    _noise_level(data.P2, 1e2)])
    u = np.ascontiguousarray(data.u[:length - 1], float)

    def res(x):
        run = free_run(theta, known, x * STATE_SCALE, u)
        r = ((run[:, [0, 2, 3]].T - head) / sig[:, None]).ravel()
        r[~np.isfinite(r)] = _NOT_FINITE
        return r

    x0 = least_squares(res, x_init / STATE_SCALE, method="lm").x * STATE_SCALE
    run = free_run(theta, known, x0, data.u[:-1])
    traces = {"t": np.arange(len(data)) * data.T}
    scores = {}
    for c, col in zip(_CHANNELS, (0, 2, 3)):
        measured = getattr(data, c)
        traces[c], traces[c + "_sim"] = measured, run[:, col]
        scores[c] = fit_percent(measured, run[:, col])
    return scores, traces


def fit(data: Signals, nominal: Mapping[str, object], free: Sequence[str] = DEFAULT_FREE,
        segment_samples: int = 100, train_share: float = 0.7,
        max_nfev: int = 200) -> FitResult:
    """Fit the coefficients ``free`` (plant parameter names) of the model to ``data``; every
    other coefficient and the geometry come from ``nominal`` (a plant parameter set). The
    first ``train_share`` of the samples are fitted, the rest is the held-out validation.
    Raises ValueError naming the problem for data a fit cannot use."""
    start = time.perf_counter()
    free = tuple(free)
    names = [q.plant for q in FIT_PARAMETERS]
    unknown = [n for n in free if n not in names]
    if unknown:
        raise ValueError(f"cannot fit {', '.join(unknown)}: the model's coefficients are "
                         f"{', '.join(names)}")
    free_index = np.array([names.index(n) for n in free], dtype=np.int64)
    theta0, known = theta_of(nominal), known_of(nominal)
    train = int(len(data) * train_share)
    problem = _Problem(data.part(0, train), theta0, known, free_index, segment_samples)
    problem.sigma = np.array([_noise_level(data.y, 1e-9), _noise_level(data.P1, 1e2),
                              _noise_level(data.P2, 1e2)])
    problem.defect_sigma = _defect_sigma(problem.sigma, data.T)
    z = problem.z0(theta0, problem.x0_guess)
    solution = _solve(problem, z, max_nfev)
    # second pass: weights from the residuals' own levels, so that J^T J gives covariances
    out, _ = problem.predict(solution.x)
    L = problem.length
    err = np.moveaxis(out[:, :L, [0, 2, 3]], 2, 0) - problem.measured
    problem.sigma = np.maximum(np.sqrt(np.nanmean(err ** 2, axis=(1, 2))), [1e-9, 1e2, 1e2])
    problem.defect_sigma = _defect_sigma(problem.sigma, data.T)
    solution = _solve(problem, solution.x, max_nfev)
    theta, _ = problem.split(solution.x)
    p = len(free)
    dof = len(solution.fun) - len(solution.x)
    cov = _covariance(solution.jac, p, dof, solution.cost) * np.outer(problem.scale,
                                                                        problem.scale)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    est = theta[free_index]
    scores, traces = _validation(theta, known, data.part(train, len(data)), segment_samples)
    plant = dict(nominal)
    plant.update({n: float(est[i]) for i, n in enumerate(free)})
    return FitResult(
        free, {n: float(est[i]) for i, n in enumerate(free)},
        {n: float(std[i]) for i, n in enumerate(free)},
        {n: (float(est[i] - _Z95 * std[i]), float(est[i] + _Z95 * std[i]))
         for i, n in enumerate(free)},
        corr, dict(zip(_CHANNELS, map(float, problem.sigma))), scores,
        _warnings(free, est, std, corr), plant,
        {"train": train, "validation": len(data) - train, "segments": problem.segments,
         "segment_samples": segment_samples}, int(solution.nfev), float(solution.cost),
        traces, data.source, time.perf_counter() - start)


def _defect_sigma(sigma: np.ndarray, T: float) -> np.ndarray:
    """The continuity defects' scale: each state's measurement noise, v's from y's over ten
    samples. As soft as a measurement: a segment may start off its predecessor's end by what
    the sensors cannot see, so that a slow disturbance the model does not hold (a drifting
    load, a flow offset) is absorbed there instead of biasing the coefficients (with a tenth
    of it, the paper's time-varying load and flows moved m and beta_e by 16 %)."""
    return np.array([sigma[0], sigma[0] / (10 * T), sigma[1], sigma[2]])
