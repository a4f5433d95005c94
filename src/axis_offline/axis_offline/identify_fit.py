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

from .identify_model import DEFAULT_FREE, FIT_PARAMETERS, STATE_SCALE, VALVE, free_run, \
    known_of, theta_of
from .identify_shooting import NOT_FINITE, ShootingProblem, covariance, solve, velocity_guess

__all__ = ["Signals", "FitResult", "fit", "fit_percent", "load_profile", "INTERVAL_SHARE", "CORRELATION_LIMIT"]

#: a 95 % interval wider than this share of the estimate (either side) flags it undetermined
INTERVAL_SHARE = 0.2
#: |correlation| above this between two estimates flags both
CORRELATION_LIMIT = 0.95
#: how fast the load force may drift [N/sqrt(s)]: the random walk between segments
LOAD_DRIFT = 100.0
#: a sine that explains this share of the segment loads' variance is the load's periodic part
PERIODIC_SHARE = 0.8
#: the first pass fits every COARSE_STRIDE-th segment alone
COARSE_STRIDE = 3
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
    #: the segments' load forces [N] (a slowly varying load), None when f_0 is one constant
    segment_load: np.ndarray | None = None
    #: the load's periodic part (:func:`load_profile`), None if it has none
    load_profile: dict | None = None

    @property
    def undetermined(self) -> tuple[str, ...]:
        """The estimates whose 95 % interval is wider than :data:`INTERVAL_SHARE` (not
        written to plant.yaml: the nominal value stays)."""
        return tuple(n for n in self.free if any(w.startswith(n + ": undetermined")
                                                 for w in self.warnings))

    @property
    def flagged(self) -> tuple[str, ...]:
        """Every estimate with a warning: undetermined, or correlated above
        :data:`CORRELATION_LIMIT` with another."""
        return tuple(n for n in self.free if any(w.startswith(n + ":") for w in self.warnings))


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
        pairs = ", ".join(f"{n} ({corr[i, free.index(n)]:+.3f})" for n in partners)
        if reasons:
            out.append(f"{name}: undetermined by this recording ({reasons[0]}"
                       f"{'; correlated with ' + pairs if partners else ''}): its nominal "
                       f"value stays; the excitation that determines it: {q.excitation}")
        elif partners:
            out.append(f"{name}: correlated with {pairs} (|r| > {CORRELATION_LIMIT}): the "
                       f"data tell them apart only through the model; written, but check it "
                       f"with a recording of {q.excitation}")
    return out


def load_profile(t: np.ndarray, load: np.ndarray) -> dict | None:
    """The periodic part of a segment load trajectory (``load`` [N] at times ``t`` [s]): the
    sine ``amplitude sin(angular_frequency t + phase)`` of the strongest spectral peak, refined
    by least squares, if it explains at least :data:`PERIODIC_SHARE` of the load's variance
    around its mean; else None (the load is then taken as its mean)."""
    from scipy.optimize import least_squares

    x = load - load.mean()
    if len(x) < 8 or not np.any(x):
        return None
    dt = float(np.median(np.diff(t)))
    spectrum = np.abs(np.fft.rfft(x, 8 * len(x)))
    freqs = np.fft.rfftfreq(8 * len(x), dt)
    k = int(np.argmax(spectrum[1:]) + 1)
    w0 = 2.0 * np.pi * freqs[k]

    def res(p):
        return p[0] * np.sin(p[1] * t) + p[2] * np.cos(p[1] * t) + p[3] - x

    p = least_squares(res, [np.std(x) * np.sqrt(2.0), w0, 0.0, 0.0],
                      x_scale=[100.0, 0.1, 100.0, 100.0]).x
    explained = 1.0 - float(np.var(res(p)) / np.var(x))
    if explained < PERIODIC_SHARE or p[1] <= 0.0:
        return None
    # the offset is the sine's centre, not the window's mean (a window of a non-whole number
    # of periods has its mean off the centre)
    return {"offset": float(load.mean() + p[3]), "amplitude": float(np.hypot(p[0], p[2])),
            "angular_frequency": float(p[1]), "phase": float(np.arctan2(p[2], p[0])),
            "explained": explained}


def _validation(theta, known, data: Signals, length: int, t0: float = 0.0,
                profile: dict | None = None) -> tuple[dict, dict]:
    """The held-out part (its first sample at ``t0`` [s] of the recording) in free simulation
    from an initial state fitted to its first ``length`` samples (the coefficients fixed; the
    load f_0 plus the periodic ``profile`` when there is one): fit % and the traces."""
    from scipy.optimize import least_squares

    v = velocity_guess(data.y, data.T)
    x_init = np.array([data.y[0], v[0], data.P1[0], data.P2[0]])
    if theta[9] > 0.0:  # the spool at the first command, at rest
        x_init = np.append(x_init, [data.u[0], 0.0])
    scale = STATE_SCALE[:len(x_init)]
    head = np.stack([data.y[:length], data.P1[:length], data.P2[:length]])
    sig = np.array([_noise_level(data.y, 1e-9), _noise_level(data.P1, 1e2),
                    _noise_level(data.P2, 1e2)])
    u = np.ascontiguousarray(data.u[:length - 1], float)
    t = t0 + np.arange(len(data)) * data.T
    force = np.zeros(len(data))
    if profile is not None:
        force = profile["amplitude"] * np.sin(profile["angular_frequency"] * t
                                              + profile["phase"])

    def res(x):
        run = free_run(theta, known, x * scale, u, force[:length - 1])
        r = ((run[:, [0, 2, 3]].T - head) / sig[:, None]).ravel()
        r[~np.isfinite(r)] = NOT_FINITE
        return r

    x0 = least_squares(res, x_init / scale, method="lm").x * scale
    run = free_run(theta, known, x0, data.u[:-1], force[:-1])
    traces = {"t": np.arange(len(data)) * data.T}
    scores = {}
    for c, col in zip(_CHANNELS, (0, 2, 3)):
        measured = getattr(data, c)
        traces[c], traces[c + "_sim"] = measured, run[:, col]
        scores[c] = fit_percent(measured, run[:, col])
    return scores, traces


def fit(data: Signals, nominal: Mapping[str, object], free: Sequence[str] = DEFAULT_FREE,
        segment_samples: int = 100, train_share: float = 0.7, max_nfev: int = 200,
        load_drift: float | None = LOAD_DRIFT) -> FitResult:
    """Fit the coefficients ``free`` (plant parameter names) of the model to ``data``; every
    other coefficient and the geometry come from ``nominal`` (a plant parameter set). The
    first ``train_share`` of the samples are fitted, the rest is the held-out validation.
    With ``load_drift`` and the load offset free, every segment has its own load force (a
    random walk of that drift [N/sqrt(s)]) and f_0 is their mean. Raises ValueError naming
    the problem for data a fit cannot use."""
    start = time.perf_counter()
    free = tuple(free)
    names = [q.plant for q in FIT_PARAMETERS]
    unknown = [n for n in free if n not in names]
    if unknown:
        raise ValueError(f"cannot fit {', '.join(unknown)}: the model's coefficients are "
                         f"{', '.join(names)}")
    load_name = "load_force.offset"
    per_segment = load_drift is not None and load_name in free
    coeffs = tuple(n for n in free if not (per_segment and n == load_name))
    free_index = np.array([names.index(n) for n in coeffs], dtype=np.int64)
    theta0, known = theta_of(nominal), known_of(nominal)
    valve = bool(theta0[names.index("valve.natural_frequency")] > 0.0)
    if not valve and any(n in VALVE for n in free):
        raise ValueError("the valve's coefficients need a nominal valve (--set "
                         "valve.natural_frequency=HZ): the model's valve is ideal")
    load0 = float(theta0[names.index(load_name)])
    if per_segment:
        theta0[names.index(load_name)] = 0.0
    train = int(len(data) * train_share)
    part = data.part(0, train)
    drift = load_drift if per_segment else None
    # first every third segment alone (no defects: a third of the work, and a first guess far
    # off cannot be dragged along by the joins), weighted by noise levels from the data
    coarse = ShootingProblem(part, theta0, known, free_index, segment_samples, drift, load0,
                             stride=COARSE_STRIDE, valve=valve)
    coarse.sigma = np.array([_noise_level(data.y, 1e-9), _noise_level(data.P1, 1e2),
                             _noise_level(data.P2, 1e2)])
    first = solve(coarse, coarse.z0(theta0, coarse.guess), max_nfev)
    theta1, _, load1 = coarse.split(first.x)
    err = coarse.errors(first.x)
    # then every segment, joined, from there, weighted by the residuals' own levels (so that
    # J^T J gives the covariance)
    problem = ShootingProblem(part, theta0, known, free_index, segment_samples, drift,
                              np.interp(np.arange((train - 1) // segment_samples),
                                        np.arange(len(load1)) * COARSE_STRIDE, load1),
                              valve=valve)
    problem.sigma = np.maximum(np.sqrt(np.nanmean(err ** 2, axis=(1, 2))), [1e-9, 1e2, 1e2])
    problem.defect_sigma = _defect_sigma(problem.sigma, data.T, problem.nx)
    solution = solve(problem, problem.z0(theta1, problem.guess), max_nfev)
    theta, _, load = problem.split(solution.x)
    cov = covariance(problem, solution)
    # the estimates in ``free`` order: the coefficients, the mean load where it is per segment
    order = [coeffs.index(n) if n in coeffs else problem.p for n in free]
    cov = cov[np.ix_(order, order)]
    est = np.array([theta[names.index(n)] if n in coeffs else float(load.mean())
                    for n in free])
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    theta_run = theta.copy()
    if per_segment:
        theta_run[names.index(load_name)] = float(load.mean())
    profile = None
    if per_segment:
        mid = (problem.starts + 0.5 * segment_samples) * data.T
        profile = load_profile(mid, load)
        if profile is not None:
            est[free.index(load_name)] = theta_run[names.index(load_name)] = profile["offset"]
    scores, traces = _validation(theta_run, known, data.part(train, len(data)),
                                 segment_samples, train * data.T, profile)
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
        traces, data.source, time.perf_counter() - start,
        load if per_segment else None, profile)


def _defect_sigma(sigma: np.ndarray, T: float, nx: int = 4) -> np.ndarray:
    """The continuity defects' scale: each state's measurement noise, v's from y's over ten
    samples. As soft as a measurement: a segment may start off its predecessor's end by what
    the sensors cannot see, so that a slow disturbance the model does not hold (a drifting
    load, a flow offset) is absorbed there instead of biasing the coefficients (with a tenth
    of it, the paper's time-varying load and flows moved m and beta_e by 16 %)."""
    # the spool's (not measured): 1 % of the command range, and that over ten samples
    spool = [0.1, 0.1 / (10 * T)] if nx == 6 else []
    return np.array([sigma[0], sigma[0] / (10 * T), sigma[1], sigma[2], *spool])
