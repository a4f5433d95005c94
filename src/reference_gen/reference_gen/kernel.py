"""The compiled reference: ``(r, r', r'')`` of every scenario on a packed parameter vector.

Main entries: :func:`pack`, :func:`pack_transition`, :func:`reference_eval`,
:func:`reference_block`. The one implementation of the formulas (docs/ARCHITECTURE.md, "The
reference formulas"), shared by the reference node, the in-process loop and the batch engine; a
live change's C2 blend from one packed scenario to another is one more code of the same vector
("Transitions and limits"). No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit

from .parameters import EXCITATION_COMPONENTS_MAX, excitation_band

__all__ = ["SCENARIOS", "VECTOR_SIZE", "TRANSITION", "TRANSITION_SIZE", "pack",
           "pack_transition", "reference_eval", "reference_block", "quintic_blend"]

#: scenario -> its code in the vector's first entry (4.0 is :data:`TRANSITION`)
SCENARIOS = {"constant": 0.0, "step": 1.0, "sine": 2.0, "multisine": 3.0, "excitation": 5.0}
TWO_PI = 2.0 * math.pi
#: [code, then per scenario: constant: value | step: low, high, span, period, ramp, half, d1,
#: d2 | sines: offset, start, 1/start, 1/start^2, count, (a, w, a w, a w^2) x count |
#: excitation: the step's 8 entries (its slow part), start, 1/start, 1/start^2, count,
#: (a, w, phi, a w, a w^2) x count (its band without the zero amplitudes, count <=
#: EXCITATION_COMPONENTS_MAX)]
_SINES = 6  # first (a, w, a w, a w^2) entry of the sines layout
_BAND = 13  # first (a, w, phi, a w, a w^2) entry of the excitation layout
VECTOR_SIZE = _BAND + 5 * EXCITATION_COMPONENTS_MAX
#: code of a transition vector: [code, t0, 1/T_tr, 1/T_tr^2, T_tr, old scenario vector
#: (VECTOR_SIZE), new scenario vector (VECTOR_SIZE)]
TRANSITION = 4.0
_OLD = 5
_NEW = _OLD + VECTOR_SIZE
TRANSITION_SIZE = _NEW + VECTOR_SIZE


def pack(p: Mapping[str, object]) -> np.ndarray:
    """The vector of a validated :data:`reference_gen.parameters.REFERENCE` value set."""
    scenario = str(p["scenario"])
    out = np.zeros(VECTOR_SIZE)
    out[0] = SCENARIOS[scenario]
    if scenario == "constant":
        out[1] = float(p["constant.value"])  # type: ignore[arg-type]
    elif scenario == "step":
        low, high = float(p["step.low"]), float(p["step.high"])  # type: ignore[arg-type]
        period, ramp = float(p["step.period"]), float(p["step.ramp_time"])  # type: ignore[arg-type]
        span = high - low
        out[1:9] = (low, high, span, period, ramp, 0.5 * period, span / ramp, span / (ramp * ramp))
    elif scenario == "excitation":
        low, high = float(p["excitation.low"]), float(p["excitation.high"])  # type: ignore[arg-type]
        period = float(p["excitation.period"])  # type: ignore[arg-type]
        ramp = float(p["excitation.ramp_time"])  # type: ignore[arg-type]
        span = high - low
        out[1:9] = (low, high, span, period, ramp, 0.5 * period, span / ramp, span / (ramp * ramp))
        start = float(p["excitation.start_time"])  # type: ignore[arg-type]
        band = [(a, TWO_PI * f, phi) for a, f, phi in excitation_band(p) if a > 0.0]
        out[9:_BAND] = (start, 1.0 / start, 1.0 / (start * start), len(band))
        for i, (a, w, phi) in enumerate(band):
            out[_BAND + 5 * i:_BAND + 5 * i + 5] = (a, w, phi, a * w, a * w * w)
    else:
        if scenario == "sine":
            offset = float(p["sine.offset"])  # type: ignore[arg-type]
            comps = [(float(p["sine.amplitude"]), TWO_PI * float(p["sine.frequency"]))]  # type: ignore[arg-type]
        else:
            offset = 0.0
            comps = [(float(p[f"multisine.amplitude_{i}"]),  # type: ignore[arg-type]
                      TWO_PI * float(p[f"multisine.frequency_{i}"])) for i in (1, 2, 3)]  # type: ignore[arg-type]
        start = float(p["sine.start_time"])  # type: ignore[arg-type]
        out[1:6] = (offset, start, 1.0 / start, 1.0 / (start * start), len(comps))
        for i, (a, w) in enumerate(comps):
            out[_SINES + 4 * i:_SINES + 4 * i + 4] = (a, w, a * w, a * w * w)
    return out


def pack_transition(t0: float, duration: float, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """The vector of the blend from scenario vector ``old`` to ``new`` over ``[t0, t0 +
    duration]`` [s] (both :func:`pack` vectors)."""
    out = np.zeros(TRANSITION_SIZE)
    out[:_OLD] = (TRANSITION, t0, 1.0 / duration, 1.0 / (duration * duration), duration)
    out[_OLD:_NEW] = old
    out[_NEW:] = new
    return out


@njit(cache=True, error_model="numpy")
def quintic_blend(x):
    """``(s(x), s'(x), s''(x))`` of ``s = 10 x^3 - 15 x^4 + 6 x^5``, clamped outside [0, 1]."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    xm = 1.0 - x
    x2 = x * x
    return (x2 * x * (10.0 + x * (6.0 * x - 15.0)), 30.0 * x2 * xm * xm,
            60.0 * x * xm * (1.0 - 2.0 * x))


@njit(cache=True, error_model="numpy", inline="always")
def _step(c, t):
    low, high, span, period, ramp, half, d1, d2 = c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]
    if t <= 0.0:
        return low, 0.0, 0.0
    tau = np.fmod(t, period)  # exact remainder (frem, as C fmod)
    if tau < ramp:                       # rise
        x = tau / ramp
        sign, base = 1.0, low
    elif tau < half:                     # hold high
        return high, 0.0, 0.0
    elif tau < half + ramp:              # fall
        x = (tau - half) / ramp
        sign, base = -1.0, high
    else:                                # hold low
        return low, 0.0, 0.0
    s, ds, dds = quintic_blend(x)
    return base + sign * span * s, sign * d1 * ds, sign * d2 * dds


@njit(cache=True, error_model="numpy", inline="always")
def _sines(c, t):
    offset, start, inv, inv2 = c[1], c[2], c[3], c[4]
    if t <= 0.0:
        return offset, 0.0, 0.0
    # q = sum a sin(w t), q' and q''
    q = dq = ddq = 0.0
    for i in range(int(c[5])):
        j = _SINES + 4 * i
        sn, cs = math.sin(c[j + 1] * t), math.cos(c[j + 1] * t)
        q += c[j] * sn
        dq += c[j + 2] * cs
        ddq -= c[j + 3] * sn
    if t >= start:
        return offset + q, dq, ddq
    g, dg, ddg = quintic_blend(t * inv)
    dg *= inv
    ddg *= inv2
    # product rule: (g q)' = g' q + g q',  (g q)'' = g'' q + 2 g' q' + g q''
    return offset + g * q, dg * q + g * dq, ddg * q + 2.0 * dg * dq + g * ddq


@njit(cache=True, error_model="numpy", inline="always")
def _excitation(c, t):
    # the step's slow part (same entries) plus the faded band g(t) q(t)
    r, dr, ddr = _step(c, t)
    n = int(c[12])
    if t <= 0.0 or n == 0:  # at rest before 0; no band: the step itself, bit for bit
        return r, dr, ddr
    start, inv, inv2 = c[9], c[10], c[11]
    # q = sum a sin(w t + phi), q' and q''
    q = dq = ddq = 0.0
    for i in range(n):
        j = _BAND + 5 * i
        x = c[j + 1] * t + c[j + 2]
        sn, cs = math.sin(x), math.cos(x)
        q += c[j] * sn
        dq += c[j + 3] * cs
        ddq -= c[j + 4] * sn
    if t >= start:
        return r + q, dr + dq, ddr + ddq
    g, dg, ddg = quintic_blend(t * inv)
    dg *= inv
    ddg *= inv2
    # product rule, as in _sines
    return r + g * q, dr + dg * q + g * dq, ddr + ddg * q + 2.0 * dg * dq + g * ddq


@njit(cache=True, error_model="numpy", inline="always")
def _scenario(c, t):
    code = c[0]
    if code == 1.0:
        return _step(c, t)
    if code == 0.0:
        return c[1], 0.0, 0.0
    if code == 5.0:
        return _excitation(c, t)
    return _sines(c, t)


@njit(cache=True, error_model="numpy")
def _transition(c, t):
    """``r = (1 - s) r_old + s r_new = r_old + s d``, ``d = r_new - r_old``,
    ``s = quintic_blend((t - t0) / T_tr)``: ``r' = r_old' + s d' + s' d``,
    ``r'' = r_old'' + s d'' + 2 s' d' + s'' d`` (``s', s''`` per second). Before ``t0`` the old
    scenario, from ``t0 + T_tr`` on the new one, each exactly. ``r`` is clamped to
    ``[min(r_old, r_new), max(r_old, r_new)]`` (rounding)."""
    x = (t - c[1]) * c[2]
    if x <= 0.0:
        return _scenario(c[_OLD:_NEW], t)
    if x >= 1.0:
        return _scenario(c[_NEW:], t)
    ro, dro, ddro = _scenario(c[_OLD:_NEW], t)
    rn, drn, ddrn = _scenario(c[_NEW:], t)
    s, ds, dds = quintic_blend(x)
    ds *= c[2]
    dds *= c[3]
    d, dd, ddd = rn - ro, drn - dro, ddrn - ddro
    # between r_old and r_new also after rounding (both inside the stroke)
    r = min(max(ro + s * d, min(ro, rn)), max(ro, rn))
    return r, dro + s * dd + ds * d, ddro + s * ddd + 2.0 * ds * dd + dds * d


@njit(cache=True, error_model="numpy", inline="always")
def reference_eval(c, t):
    """``(r [m], r' [m/s], r'' [m/s^2])`` at ``t`` [s] of the packed scenario (or transition)
    ``c``."""
    if c[0] == TRANSITION:
        return _transition(c, t)
    return _scenario(c, t)


@njit(cache=True, error_model="numpy")
def reference_block(c, k0, T, out):
    """Row ``i`` of ``out`` (shape ``(n, 3)``) = :func:`reference_eval` at ``t = (k0 + i) T``,
    the sample instant computed as :func:`axis_common.contract.sample_time_of` does: a whole
    block of the reference node in one call (the same values as ``n`` calls)."""
    for i in range(out.shape[0]):
        r, r_dot, r_ddot = reference_eval(c, (k0 + i) * T)
        out[i, 0] = r
        out[i, 1] = r_dot
        out[i, 2] = r_ddot
