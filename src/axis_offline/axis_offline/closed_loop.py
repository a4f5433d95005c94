"""The compiled closed loop: reference, law and plant kernels of one run, sample by sample.

Main entries: :func:`closed_loop` (samples ``k0 .. k1-1`` of one run: the calls of the lockstep
node graph, through the same kernels; the batch engine advances its lanes with it, block by
block: ``axis_offline.batch``); the metrics accumulator :data:`ACC`. docs/ARCHITECTURE.md, "One implementation, three paths: the
kernels" and "Offline runs". No rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from axis_common import jit
from axis_common.physics import GUARD, LIMIT_BASE, axis_step
from axis_common.stroke import GUARD_VECTOR, guard
from hydraulic_plant.sensors import lag_on, measure, noise_on, sense
from ppc_controller.predictor import PREDICTOR_VECTOR, predict, sent
from ppc_controller.valve_compensation import compensate as valve_command
from ppc_controller.velocity import law_state
from reference_gen.kernel import reference_eval
from ppc_controller.law_dispatch import law_step

# the kernels called here are LazyKernels until the first kernel call: then either the
# ahead-of-time module serves it (axis_common.aot, no numba) or jit.compile_all rebinds
# these names to numba dispatchers before anything compiles
njit = jit.njit

__all__ = ["ACC", "ROW_HEAD", "closed_loop", "lane_layout", "steady_start", "new_accumulator",
           "new_ring", "accumulate", "every_sample", "bound_ratio", "steady_sample", "OK",
           "PLANT_FAULT", "CONTROLLER_FAULT", "RING_APPLIED", "RING_FIFO"]

#: loop status: all samples done, the plant stopped (plant kernel code returned), the law
#: faulted (its fault record filled)
OK, PLANT_FAULT, CONTROLLER_FAULT = 0, 1, 2
#: the columns of a recorded row before the law's diagnostics
ROW_HEAD = ("t", "r", "r_dot", "r_ddot", "y", "v", "P1", "P2")
#: the accumulator of one run; chi entries for up to three bound ratios
ACC = ("samples", "steady_samples", "max_abs_z1", "sum_abs_z1", "sum_z1_sq", "max_abs_u",
       "u_max", "u_min", "max_abs_u_steady", "max_abs_du_steady", "last_u_steady",
       "max_abs_chi1", "max_abs_chi2", "max_abs_chi3", "first_phi1_exit_time",
       "bound_violations", "running_mean_abs_z1", "running_m2_abs_z1", "limit_samples")
(_N, _NS, _MAXE, _SUME, _SUME2, _MAXU, _UMAX, _UMIN, _MAXUS, _MAXDU, _LASTU, _CHI,
 _CHI2, _CHI3, _EXIT, _VIOL, _WMEAN, _WM2, _LIMITS) = range(len(ACC))
_GUARD_END = GUARD + len(GUARD_VECTOR)
_PRED_LEAD = PREDICTOR_VECTOR.index("lead")
_HOLD = GUARD + GUARD_VECTOR.index("stroke.limit_action")


def lane_layout(law_cls: type) -> tuple[np.ndarray, int]:
    """``(chi_index, viol_index)`` of a law's diagnostics for :func:`closed_loop`: the
    positions of its ``BOUND_RATIOS`` and of ``bound_violations`` (-1: none)."""
    names = [name for name, _ in law_cls.DIAGNOSTICS]
    chi = np.array([names.index(b) for b in law_cls.BOUND_RATIOS], dtype=np.int64)
    if chi.size > 3:
        raise ValueError(f"{law_cls.__name__}: at most 3 bound ratios are accumulated")
    viol = names.index("bound_violations") if "bound_violations" in names else -1
    return chi, viol


def steady_start(duration: float, steady_window: float, sample_time: float) -> int:
    """First sample of the steady window, as :func:`axis_offline.metrics.compute_metrics`
    selects it: the smallest ``k`` with ``k T >= max(0, duration - steady_window) - 1e-12``."""
    t0 = max(0.0, float(duration) - float(steady_window)) - 1e-12
    k = max(0, int(math.floor(t0 / sample_time)) - 1)
    while k * sample_time < t0:
        k += 1
    return k


#: positions in a :func:`new_ring` row: the next state's ``command_applied``, the first command
RING_APPLIED, RING_FIFO = 2, 3


def new_ring(delays, width: int | None = None) -> np.ndarray:
    """``(lanes, 3 + width)`` command-delay FIFOs ``[head, d, applied, d zeros (0 V)...]`` for
    the delays ``d`` of the lanes (whole samples >= 0); ``applied`` is the next state's
    ``command_applied`` (1: the last step applied its due command; 0: the safety guard's)."""
    delays = np.asarray(delays, dtype=np.int64).reshape(-1)
    width = int(delays.max(initial=0)) if width is None else width
    ring = np.zeros((delays.size, RING_FIFO + width))
    ring[:, 1] = delays
    ring[:, RING_APPLIED] = 1.0
    return ring


def new_accumulator(lanes: int = 1) -> np.ndarray:
    """``(lanes, len(ACC))`` accumulators at their start values."""
    acc = np.zeros((lanes, len(ACC)))
    acc[:, [_MAXU, _UMAX, _MAXUS, _MAXDU, _CHI, _CHI2, _CHI3]] = -np.inf
    acc[:, _UMIN] = np.inf
    acc[:, [_LASTU, _EXIT]] = np.nan
    return acc


@njit(cache=True, error_model="numpy", inline="always")
def _larger(value, held):
    """``max`` that propagates NaN as numpy's reductions do."""
    return value if not value <= held else held


@njit(cache=True, error_model="numpy", inline="always")
def every_sample(n, maxu, umax, umin, u):
    """The accumulator entries every sample updates: ``(samples, max|u|, u_max, u_min)``."""
    return (n + 1.0, _larger(abs(u), maxu), _larger(u, umax),
            u if not u >= umin else umin)


@njit(cache=True, error_model="numpy", inline="always")
def bound_ratio(held, exit_time, c, t, first):
    """``(max |chi_i|, first_phi1_exit_time)`` after ``|chi_i| = c`` at ``t`` (the exit time
    of the first ratio only)."""
    exit_time = t if (first and c >= 1.0 and math.isnan(exit_time)) else exit_time
    return _larger(c, held), exit_time


@njit(cache=True, error_model="numpy", inline="always")
def steady_sample(ns, maxe, sume, sume2, wmean, wm2, maxus, maxdu, lastu, z1, u):
    """The steady window's entries after a sample inside it: ``(steady_samples, max|z1|,
    sum|z1|, sum z1^2, running mean and M2 of |z1| (Welford: the std without the cancellation
    of mean(e^2) - mean(e)^2), max|u|, max|du|, last u)``."""
    e = abs(z1)
    ns += 1.0
    delta = e - wmean
    wmean += delta / ns
    wm2 += delta * (e - wmean)
    maxdu = _larger(abs(u - lastu), maxdu) if not math.isnan(lastu) else maxdu
    return (ns, _larger(e, maxe), sume + e, sume2 + z1 * z1, wmean, wm2,
            _larger(abs(u), maxus), maxdu, u)


@njit(cache=True, error_model="numpy", inline="always")
def accumulate(acc, k, t, z1, u, diag, chi_index, steady_k0):
    """Sample ``k`` at ``t`` into the accumulator ``acc`` (:data:`ACC`): the tracking error
    ``z1``, the command ``u``, the bound ratios ``diag[chi_index]``. Through the scalar helpers
    :func:`every_sample`, :func:`bound_ratio`, :func:`steady_sample`, which the batch engine's
    lanes call too (:mod:`axis_offline.lanes`)."""
    acc[_N], acc[_MAXU], acc[_UMAX], acc[_UMIN] = every_sample(
        acc[_N], acc[_MAXU], acc[_UMAX], acc[_UMIN], u)
    for i in range(chi_index.size):
        acc[_CHI + i], acc[_EXIT] = bound_ratio(acc[_CHI + i], acc[_EXIT],
                                                abs(diag[chi_index[i]]), t, i == 0)
    if k >= steady_k0:
        (acc[_NS], acc[_MAXE], acc[_SUME], acc[_SUME2], acc[_WMEAN], acc[_WM2], acc[_MAXUS],
         acc[_MAXDU], acc[_LASTU]) = steady_sample(
            acc[_NS], acc[_MAXE], acc[_SUME], acc[_SUME2], acc[_WMEAN], acc[_WM2], acc[_MAXUS],
            acc[_MAXDU], acc[_LASTU], z1, u)


@njit(cache=True, error_model="numpy")
def closed_loop(law_code, pv, sv, rv, gv, ls, x, ss, ring, pred, vs, cv, k0, k1, sample_time,
                rows,
                diag, fault, acc, chi_index, viol_index, steady_k0):
    """Samples ``k0 .. k1-1`` of one run; returns ``(k_done, status, plant_code, plant_t)``.

    ``law_code``: the law's kernel (:func:`ppc_controller.law_dispatch.kernel_code`).
    ``pv``, ``sv``, ``rv``, ``gv``: packed plant, sensor, reference and law vectors (the law
    gets the state as the sensors report it, :func:`hydraulic_plant.sensors.measure`, or
    with a sensor lag :func:`hydraulic_plant.sensors.sense` on the lag state ``ss``
    (:func:`hydraulic_plant.sensors.new_lag_state`), and the velocity of the velocity source
    ``vs``, :func:`ppc_controller.velocity.law_state`); ``ls`` the law state and ``x`` the
    axis state (:data:`axis_common.physics.AXIS_STATE`, ``x[0:4] = y, v, P1, P2``, stepped
    by :func:`axis_common.physics.axis_step`) (all advanced in place); ``ring`` the command
    delay ``[head, d, applied, d commands...]`` (:func:`new_ring`); ``pred`` the packed delay
    compensation (:mod:`ppc_controller.predictor`; when on, the law gets the state predicted
    for ``t_{k+1}`` and the reference of ``t_{k+1}``); ``cv`` the controller's valve-lag term
    (:mod:`ppc_controller.valve_compensation`: the command sent, recorded and accumulated is
    the law's through it; off, the law's as it is). ``rows`` gets one row per
    computed sample (:data:`ROW_HEAD` + diagnostics) when it has ``k1 - k0`` rows (0 rows:
    nothing recorded). ``acc`` (:data:`ACC`) accumulates the metrics (the tracking error is
    the plant's ``y - r`` at ``t_k``, whatever the law saw): ``chi_index`` are the
    diagnostics positions of the bound ratios, ``viol_index`` of the
    bound-violation count (-1: none). The safety guard (:func:`axis_common.stroke.guard`)
    sees the applied command first: a limit either stops the run (plant code
    ``LIMIT_BASE + limit``, ``x`` at sample ``k``) or, with ``limit_action = hold``, the sample
    is stepped with 0 V and counted in ``limit_samples``. A plant fault leaves ``x`` at the
    last good sample.
    """
    record = rows.shape[0] > 0
    d = int(ring[1])
    compensate = pred[0] != 0.0
    gd = pv[GUARD:_GUARD_END]
    hold = pv[_HOLD] != 0.0
    sensed = noise_on(sv)
    lagged = lag_on(sv)
    for k in range(k0, k1):
        t = k * sample_time
        y, v, p1, p2 = x[0], x[1], x[2], x[3]
        r, r_dot, r_ddot = reference_eval(rv, t)
        if lagged:
            my, mv, mp1, mp2 = sense(sv, ss, k, y, v, p1, p2)
        else:
            my, mv, mp1, mp2 = measure(sv, k, y, v, p1, p2) if sensed else (y, v, p1, p2)
        my, mv, mp1, mp2 = law_state(vs, my, mv, mp1, mp2)
        if compensate:
            tl = (k + pred[_PRED_LEAD]) * sample_time
            ly, lv, lp1, lp2 = predict(pred, t, my, mv, mp1, mp2, ring[RING_APPLIED])
            lr, lr_dot, lr_ddot = reference_eval(rv, tl)
            u = law_step(law_code, gv, ls, diag, fault, tl, ly, lv, lp1, lp2, lr, lr_dot,
                         lr_ddot)
            sent(pred, u)
        else:
            u = law_step(law_code, gv, ls, diag, fault, t, my, mv, mp1, mp2, r, r_dot, r_ddot)
        if fault[0] != 0.0:
            return k - k0, CONTROLLER_FAULT, 0, t
        u = valve_command(cv, u)
        if record:
            row = rows[k - k0]
            row[0], row[1], row[2], row[3] = t, r, r_dot, r_ddot
            row[4], row[5], row[6], row[7] = y, v, p1, p2
            row[8:] = diag
        accumulate(acc, k, t, y - r, u, diag, chi_index, steady_k0)
        if viol_index >= 0:
            acc[_VIOL] = diag[viol_index]
        if d > 0:  # FIFO: apply the command of sample k - d
            head = int(ring[0])
            u_now = ring[RING_FIFO + head]
            ring[RING_FIFO + head] = u
            ring[0] = (head + 1) % d
            u = u_now
        u, limit = guard(gd, y, v, u)
        ring[RING_APPLIED] = 1.0 if limit == 0 else 0.0  # the next state's command_applied
        if limit != 0:
            if not hold:
                return k - k0 + 1, PLANT_FAULT, LIMIT_BASE + limit, t
            acc[_LIMITS] += 1.0
        code, tf = axis_step(pv, x, u, t)
        if code != 0:  # x: the faulted substep, for the message
            return k - k0 + 1, PLANT_FAULT, code, tf
    return k1 - k0, OK, 0, 0.0
