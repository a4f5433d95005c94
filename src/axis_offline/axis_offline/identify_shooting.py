"""The multiple-shooting least-squares problem of :func:`axis_offline.identify_fit.fit`.

Main entries: :class:`ShootingProblem` (variables, residuals, the Jacobian's sparsity, bounds),
:func:`solve` (scipy's trust-region reflective least squares with a sparse finite-difference
Jacobian) and :func:`covariance` (of the coefficients and the mean load, every segment's state
marginalised). The problem: docs/IDENTIFICATION.md, "The fit". No rclpy.
"""
from __future__ import annotations

import numpy as np

from .identify_model import FIT_PARAMETERS, STATE_SCALE, shoot, shoot_valve

__all__ = ["ShootingProblem", "solve", "covariance", "velocity_guess", "LOAD_SCALE"]

#: the scale of a segment's load force [N] as the optimiser sees it
LOAD_SCALE = 100.0
#: a residual that is not finite (the model left its domain): this many noise levels
NOT_FINITE = 1e3


def velocity_guess(y: np.ndarray, T: float, half: int = 5) -> np.ndarray:
    """A smoothed central-difference velocity of ``y`` (the shooting's first guess of v)."""
    pad = np.pad(y, half, mode="edge")
    return (pad[2 * half:] - pad[:-2 * half]) / (2 * half * T)


class ShootingProblem:
    """Segments of ``length`` samples of the recording ``data``, each from its own initial
    state, joined by continuity defects. Variables ``z``: the free coefficients over their
    scales, then per segment its state over :data:`STATE_SCALE` and, with ``load_drift``
    [N/sqrt(s)], its own load force over :data:`LOAD_SCALE` (a slowly varying load, a random
    walk of that drift between segments; f_0 is then the segments' mean)."""

    def __init__(self, data, theta0: np.ndarray, known: np.ndarray, free_index: np.ndarray,
                 length: int, load_drift: float | None, load0, stride: int = 1,
                 valve: bool = False) -> None:
        self.theta0, self.known, self.length = theta0.copy(), known, length
        self.nx = 6 if valve else 4  # with the valve, the spool's position and velocity
        self.theta_nominal = theta0.copy()
        self.free_index = free_index
        self.scale = np.array([FIT_PARAMETERS[i].scale for i in free_index])
        self.width = self.nx + (0 if load_drift is None else 1)
        segments = (len(data) - 1) // length
        if segments < 2:
            raise ValueError(f"the training part has {len(data)} samples: too short for two "
                             f"shooting segments of {length}")
        # every stride-th segment; only adjacent segments are joined by defects
        self.joined = stride == 1
        self.starts = np.arange(0, segments, stride, dtype=np.int64) * length
        segments = len(self.starts)
        idx = self.starts[:, None] + np.arange(length)
        self.measured = np.stack([data.y[idx], data.P1[idx], data.P2[idx]])  # (3, S, L)
        self.u = np.ascontiguousarray(data.u, float)
        self.out = np.empty((segments, length + 1, self.nx))
        self.sigma = np.ones(3)
        self.defect_sigma = np.ones(self.nx)
        self.load_sigma = (load_drift * np.sqrt(stride * length * data.T)) if load_drift else 1.0
        v = velocity_guess(data.y, data.T)
        s = self.starts
        x0 = [data.y[s], v[s], data.P1[s], data.P2[s]]
        if valve:  # the spool where the last command sent it, at rest
            x0 += [self.u[np.maximum(s - 1, 0)], np.zeros(len(s))]
        x0 = np.stack(x0, axis=1)
        loads = np.broadcast_to(np.asarray(load0, float), (segments,)).reshape(-1, 1)
        self.guess = np.concatenate([x0, loads], axis=1) if self.width > self.nx else x0

    @property
    def segments(self) -> int:
        return len(self.starts)

    @property
    def p(self) -> int:
        return len(self.free_index)

    def split(self, z: np.ndarray):
        """``(theta, x0 (S, 4), load (S,))`` of the variables ``z``."""
        theta = self.theta0.copy()
        theta[self.free_index] = z[:self.p] * self.scale
        seg = z[self.p:].reshape(-1, self.width)
        nx = self.nx
        x0 = seg[:, :nx] * STATE_SCALE[:nx]
        load = seg[:, nx] * LOAD_SCALE if self.width > nx else np.zeros(len(seg))
        return theta, x0, load

    def z0(self, theta: np.ndarray, segments: np.ndarray) -> np.ndarray:
        scale = np.append(STATE_SCALE[:self.nx], LOAD_SCALE)[:self.width]
        return np.concatenate([theta[self.free_index] / self.scale,
                               (segments / scale).ravel()])

    def predict(self, z: np.ndarray):
        theta, x0, load = self.split(z)
        (shoot_valve if self.nx == 6 else shoot)(
            theta, self.known, np.ascontiguousarray(x0), np.ascontiguousarray(load), self.u,
            self.starts, self.length, self.out)
        return self.out, x0, load

    def errors(self, z: np.ndarray) -> np.ndarray:
        """Prediction minus measurement of y, P1, P2: ``(3, S, L)``."""
        out, _, _ = self.predict(z)
        return np.moveaxis(out[:, :self.length, [0, 2, 3]], 2, 0) - self.measured

    def residuals(self, z: np.ndarray) -> np.ndarray:
        out, x0, load = self.predict(z)
        L = self.length
        meas = (np.moveaxis(out[:, :L, [0, 2, 3]], 2, 0) - self.measured) \
            / self.sigma[:, None, None]
        parts = [meas.ravel()]
        if self.joined:
            parts.append(((out[:-1, L, :] - x0[1:]) / self.defect_sigma).ravel())
        if self.width > self.nx:
            parts.append(np.diff(load) / self.load_sigma)
        r = np.concatenate(parts)
        r[~np.isfinite(r)] = NOT_FINITE
        # a trial step far off (the model near its domain's edge): large, but its square finite
        return np.clip(r, -1e100, 1e100)

    def sparsity(self):
        """Which residual depends on which variable (the coefficients: every residual)."""
        from scipy.sparse import coo_matrix, hstack

        S, L, W, nx = self.segments, self.length, self.width, self.nx
        rows_meas = 3 * S * L
        seg_of_row = np.tile(np.repeat(np.arange(S), L), 3)  # (channel, segment, j) order
        r = [np.repeat(np.arange(rows_meas), W)]
        c = [(seg_of_row[:, None] * W + np.arange(W)).ravel()]
        n_rows = rows_meas
        if self.joined:
            d_rows = rows_meas + np.arange((S - 1) * nx)
            d_seg = np.repeat(np.arange(S - 1), nx)
            r += [np.repeat(d_rows, W), d_rows]
            c += [(d_seg[:, None] * W + np.arange(W)).ravel(),
                  (d_seg + 1) * W + np.tile(np.arange(nx), S - 1)]
            n_rows += (S - 1) * nx
        if W > nx:
            prior = n_rows + np.arange(S - 1)
            r += [prior, prior]
            c += [np.arange(S - 1) * W + nx, np.arange(1, S) * W + nx]
            n_rows += S - 1
        r, c = np.concatenate(r), np.concatenate(c)
        states = coo_matrix((np.ones(len(r)), (r, c)), shape=(n_rows, W * S))
        return hstack([np.ones((n_rows, self.p)), states]).tocsr()

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The coefficients within :meth:`FitParameter.limits` of their nominal values (a
        model far outside them is not this axis, and its stiffness may leave the integrator's
        stable range: a fit let free went to m = 1.8 kg there and stalled on non-finite
        segments); the states unbounded."""
        low = np.full(self.p + self.width * self.segments, -np.inf)
        high = np.full_like(low, np.inf)
        for j, i in enumerate(self.free_index):
            q = FIT_PARAMETERS[i]
            lo, hi = q.limits(float(self.theta_nominal[i]))
            low[j], high[j] = lo / q.scale, hi / q.scale
        return low, high

    def mean_load_weights(self) -> np.ndarray:
        """The linear functional of ``z`` that is the segments' mean load [N]."""
        w = np.zeros(self.p + self.width * self.segments)
        if self.width > self.nx:
            w[self.p + self.nx::self.width] = LOAD_SCALE / self.segments
        return w


def solve(problem: ShootingProblem, z0: np.ndarray, max_nfev: int):
    from scipy.optimize import least_squares

    low, high = problem.bounds()
    z0 = z0.copy()
    inside = 1e-6 * np.maximum(1.0, np.abs(z0))
    finite = np.isfinite(low)
    z0[finite] = np.maximum(z0[finite], low[finite] + inside[finite])
    finite = np.isfinite(high)
    z0[finite] = np.minimum(z0[finite], high[finite] - inside[finite])
    return least_squares(problem.residuals, z0, jac_sparsity=problem.sparsity(),
                         bounds=(low, high), method="trf", tr_solver="lsmr", x_scale="jac",
                         ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=max_nfev)


def covariance(problem: ShootingProblem, solution) -> np.ndarray:
    """Covariance of the free coefficients (their physical units) and, last, the mean load
    [N]: ``s^2 E^T (J^T J)^-1 E`` for the functionals E, with the residual variance s^2.
    A direction the data do not determine gives an infinite variance."""
    from scipy.sparse import diags
    from scipy.sparse.linalg import splu

    jac = solution.jac
    H = (jac.T @ jac).tocsc()
    d = H.diagonal()
    H = (H + diags(1e-12 * max(float(d.max()), 1e-300) * np.ones(len(d)))).tocsc()
    E = np.zeros((H.shape[0], problem.p + 1))
    E[:problem.p, :problem.p] = np.diag(problem.scale)
    E[:, -1] = problem.mean_load_weights()
    dof = max(len(solution.fun) - len(solution.x), 1)
    s2 = 2.0 * solution.cost / dof
    try:
        X = splu(H).solve(E)
    except RuntimeError:  # exactly singular
        return np.full((problem.p + 1, problem.p + 1), np.inf)
    return s2 * (E.T @ X)
