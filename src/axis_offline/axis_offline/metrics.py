"""Run metrics shared by the in-process simulator and the recording report.

Main entries: :func:`compute_metrics` (M_e, mu, sigma, RMS of the tracking error over the steady
window; bound metrics from the law's bound ratios) and :class:`RunningMetrics`. The definitions,
and which samples each metric uses: docs/OFFLINE.md, "Metrics".
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["compute_metrics", "tracking_error", "METRIC_KEYS", "bound_ratio_matrix", "bound_ratios_of",
           "RunningMetrics"]

METRIC_KEYS = ("status", "fault_time", "samples", "duration", "steady_state_window",
               "max_abs_z1", "mean_abs_z1", "std_abs_z1", "rms_z1", "max_abs_u", "max_abs_u_steady",
               "max_abs_chi", "bounds_held", "max_abs_du_steady", "u_range", "du_to_range_steady",
               "z1_left_phi1", "first_phi1_exit_time")


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def bound_ratios_of(controller_type: str, columns) -> tuple[str, ...]:
    """The bound-ratio columns of a run: the law's ``BOUND_RATIOS`` when ``controller_type`` is
    a key of ``ppc_controller.registry.LAWS``, else the ``chi1, chi2, ...`` columns present
    (a recording of a law this code does not know)."""
    from ppc_controller.registry import LAWS

    law = LAWS.get(controller_type)
    if law is not None:
        return tuple(law.BOUND_RATIOS)
    names = []
    while f"chi{len(names) + 1}" in columns:
        names.append(f"chi{len(names) + 1}")
    return tuple(names)


def tracking_error(columns) -> np.ndarray:
    """``e = y - r`` [m] of a block of columns (the true tracking error, docs/OFFLINE.md,
    "Metrics")."""
    return np.asarray(columns["y"], float) - np.asarray(columns["r"], float)


def bound_ratio_matrix(columns, names) -> np.ndarray:
    """``(n, len(names))`` array of the bound-ratio columns ``names`` (``(n, 0)`` for none)."""
    n = len(columns["t"])
    if not names:
        return np.zeros((n, 0))
    return np.column_stack([np.asarray(columns[name], float) for name in names]).reshape(n, len(names))


def compute_metrics(t: np.ndarray, z1: np.ndarray, u: np.ndarray, chi: np.ndarray,
                    duration: float, status: str = "ok", fault_time: float | None = None,
                    steady_window: float = 10.0, computed: np.ndarray | None = None) -> dict:
    """Metrics of one run.

    Parameters
    ----------
    t, z1, u : arrays of shape (n,)
        Sample times [s], tracking error [m], applied command [V].
    chi : array of shape (n, m)
        The law's bound ratios z_i / Phi_i(t), z1's first (:func:`bound_ratio_matrix`);
        ``m = 0`` for a law without prescribed bounds.
    duration : float
        Requested run length [s]; the steady window is ``[duration - steady_window, duration]``.
    computed : bool array of shape (n,), optional
        The samples the controller computed (default: all); ``u`` and ``chi`` of the others
        are not used (docs/OFFLINE.md, "Metrics").
    """
    t = np.asarray(t, float)
    z1 = np.asarray(z1, float)
    u = np.asarray(u, float)
    chi = np.asarray(chi, float)
    if chi.ndim == 1:  # a single ratio
        chi = chi.reshape(-1, 1)
    if chi.shape[0] != t.size:
        raise ValueError(f"chi has {chi.shape[0]} rows for {t.size} samples")
    bounded = chi.shape[1] > 0
    t0 = max(0.0, duration - steady_window)
    ss = t >= t0 - 1e-12
    if computed is not None:
        computed = np.asarray(computed, bool)
        ss_u = ss[computed]
        t_c, u, chi = t[computed], u[computed], chi[computed]
    else:
        ss_u, t_c = ss, t
    out: dict = {"status": status, "fault_time": fault_time, "samples": int(t.size),
                 "duration": float(duration), "steady_state_window": [t0, float(duration)]}
    if ss.any() and status == "ok":
        e = np.abs(z1[ss])
        mu = e.mean()
        out.update(max_abs_z1=_f(e.max()), mean_abs_z1=_f(mu),
                   std_abs_z1=_f(np.sqrt(np.mean((e - mu) ** 2))),
                   rms_z1=_f(np.sqrt(np.mean(z1[ss] ** 2))),
                   max_abs_u_steady=_f(np.abs(u[ss_u]).max()) if ss_u.any() else None)
        du = np.abs(np.diff(u[ss_u])) if ss_u.sum() > 1 else np.zeros(1)
        out["max_abs_du_steady"] = _f(du.max())
    else:  # a faulted or too short run has no steady state
        out.update(max_abs_z1=None, mean_abs_z1=None, std_abs_z1=None, rms_z1=None,
                   max_abs_u_steady=None, max_abs_du_steady=None)
    if t_c.size:
        out["max_abs_u"] = _f(np.abs(u).max())
        out["u_range"] = _f(u.max() - u.min())
        out["max_abs_chi"] = [_f(c) for c in np.abs(chi).max(axis=0)] if bounded else []
        if bounded:
            out["bounds_held"] = bool(status == "ok" and np.all(np.abs(chi) < 1.0))
            outside = np.flatnonzero(np.abs(chi[:, 0]) >= 1.0)
            out["z1_left_phi1"] = bool(outside.size)
            out["first_phi1_exit_time"] = _f(t_c[outside[0]]) if outside.size else None
        else:
            out.update(bounds_held=None, z1_left_phi1=None, first_phi1_exit_time=None)
    else:
        out.update(max_abs_u=None, u_range=None, max_abs_chi=[None] * chi.shape[1],
                   bounds_held=False if bounded else None,
                   z1_left_phi1=False if bounded else None, first_phi1_exit_time=None)
    rng, du = out.get("u_range"), out.get("max_abs_du_steady")
    out["du_to_range_steady"] = _f(du / rng) if (rng and du is not None) else None
    return {k: out[k] for k in METRIC_KEYS}


class RunningMetrics:
    """:func:`compute_metrics` of a run fed in blocks, in memory bounded by the steady window.

    The steady-state metrics need the samples of the last ``steady_window`` seconds: those are
    kept (``duration`` is known in advance, so the window is too); the whole-run metrics
    (``max_abs_u``, ``u_range``, ``max_abs_chi``, ``bounds_held``, the first Phi_1 exit) are
    running maxima and minima, which give the same numbers as over the whole arrays. So a run of
    any length gives exactly the dict :func:`compute_metrics` gives for all of its samples.
    """

    def __init__(self, duration: float, bound_ratios, steady_window: float = 10.0) -> None:
        self.duration, self.names, self.window = float(duration), tuple(bound_ratios), \
            steady_window
        self.t0 = max(0.0, self.duration - steady_window)
        self.samples = 0
        self.u_max = self.u_min = self.abs_u_max = None
        self.chi_max = None  # per ratio, max |chi|
        self.first_exit = None
        self.tail: list[dict] = []

    def add(self, columns) -> None:
        """One block: a mapping with ``t``, ``y``, ``r``, ``u`` and the bound-ratio columns."""
        t = np.asarray(columns["t"], float)
        if not t.size:
            return
        u = np.asarray(columns["u"], float)
        chi = bound_ratio_matrix(columns, self.names)
        self.samples += t.size
        # np.maximum / np.minimum propagate nan as the max / min over all samples do
        block = (u.max(), u.min(), np.abs(u).max())
        if self.u_max is None:
            self.u_max, self.u_min, self.abs_u_max = block
        else:
            self.u_max = np.maximum(self.u_max, block[0])
            self.u_min = np.minimum(self.u_min, block[1])
            self.abs_u_max = np.maximum(self.abs_u_max, block[2])
        if self.names:
            block_max = np.abs(chi).max(axis=0)
            self.chi_max = block_max if self.chi_max is None else np.maximum(self.chi_max,
                                                                             block_max)
            outside = np.flatnonzero(np.abs(chi[:, 0]) >= 1.0)
            if outside.size and self.first_exit is None:
                self.first_exit = float(t[outside[0]])
        ss = t >= self.t0 - 1e-12
        if ss.any():
            keep = ("t", "y", "r", "u") + self.names
            self.tail.append({n: np.asarray(columns[n], float)[ss] for n in keep})

    @property
    def kept_names(self) -> tuple[str, ...]:
        """The columns kept for the steady window."""
        return ("t", "y", "r", "u") + self.names

    def tail_column(self, name: str) -> np.ndarray:
        """Column ``name`` (of :attr:`kept_names`) over the steady window seen so far."""
        return np.concatenate([b[name] for b in self.tail]) if self.tail else np.zeros(0)

    def metrics(self, status: str = "ok", fault_time: float | None = None) -> dict:
        cols = {n: self.tail_column(n) for n in self.kept_names}
        out = compute_metrics(cols["t"], tracking_error(cols), cols["u"],
                              bound_ratio_matrix(cols, self.names), self.duration, status,
                              fault_time, self.window)
        out["samples"] = self.samples
        if self.samples:
            out["max_abs_u"] = _f(self.abs_u_max)
            out["u_range"] = _f(self.u_max - self.u_min)
            if self.names:
                out["max_abs_chi"] = [_f(c) for c in self.chi_max]
                out["bounds_held"] = bool(status == "ok" and np.all(self.chi_max < 1.0))
                out["z1_left_phi1"] = self.first_exit is not None
                out["first_phi1_exit_time"] = self.first_exit
            rng, du = out["u_range"], out["max_abs_du_steady"]
            out["du_to_range_steady"] = _f(du / rng) if (rng and du is not None) else None
        return out
