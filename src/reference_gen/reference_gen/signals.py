r"""Reference commands ``r(t)`` with exact ``r'(t)``, ``r''(t)`` (C2, starting at rest).

The paper only calls its commands "step-like" (Case 1) and "sine-like" (Case 2); the formulas
below are this project's choice. The controller needs ``r, r', r''`` (Assumption 1) and the
command must start at rest (``r'(0) = r''(0) = 0``), otherwise ``z1`` leaves its bound in the
first sample (docs/MODEL.md, "Reference commands").

Quintic blend (C2 on [0, 1], ``s(0) = 0``, ``s(1) = 1``, ``s' = s'' = 0`` at both ends)::

    s(x)   = 10 x^3 - 15 x^4 + 6 x^5
    s'(x)  = 30 x^2 (1 - x)^2
    s''(x) = 60 x (1 - x) (1 - 2 x)

``scenario = step`` (``L = step.low``, ``H = step.high``, ``P = step.period``,
``Tr = step.ramp_time <= P / 2``), with ``tau = t mod P``::

    tau in [0, Tr)          r = L + (H - L) s(tau / Tr)              rise
    tau in [Tr, P/2)        r = H                                    hold high
    tau in [P/2, P/2 + Tr)  r = H - (H - L) s((tau - P/2) / Tr)      fall
    tau in [P/2 + Tr, P)    r = L                                    hold low
    r'  = +-(H - L) s'(x) / Tr,   r'' = +-(H - L) s''(x) / Tr^2      (x the blend argument)

It starts at rest at ``L`` and stays in ``[min(L, H), max(L, H)]``.

``scenario = sine`` (``a = sine.amplitude``, ``w = 2 pi sine.frequency``, ``c = sine.offset``),
with the C2 fade-in ``g(t) = s(t / Ts)`` for ``t < Ts = sine.start_time`` and ``g = 1`` after::

    r   = c + a g sin(w t)
    r'  = a (g' sin(w t) + g w cos(w t))
    r'' = a (g'' sin(w t) + 2 g' w cos(w t) - g w^2 sin(w t))
    g'  = s'(t / Ts) / Ts,   g'' = s''(t / Ts) / Ts^2   (0 for t >= Ts)

It starts at rest at ``c`` and stays in ``[c - a, c + a]``.

``scenario = multisine``: the same with ``a sin(w t)`` replaced by
``sum_i a_i sin(w_i t)`` (``i = 1, 2, 3``, ``w_i = 2 pi multisine.frequency_i``), centred on 0;
``|r| <= a_1 + a_2 + a_3``.

``scenario = constant``: ``r = constant.value``, ``r' = r'' = 0``.

For ``t < 0`` every command is its value at rest at ``t = 0``. This module does not import rclpy.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping

from axis_common.paramspec import ParamError

from .parameters import REFERENCE, ramp_fits_period

__all__ = ["ReferenceGenerator", "quintic_blend", "ramp_fits_period"]

TWO_PI = 2.0 * math.pi


def quintic_blend(x: float) -> tuple[float, float, float]:
    """``(s(x), s'(x), s''(x))`` of ``s = 10 x^3 - 15 x^4 + 6 x^5``, clamped outside [0, 1]."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    xm = 1.0 - x
    x2 = x * x
    return x2 * x * (10.0 + x * (6.0 * x - 15.0)), 30.0 * x2 * xm * xm, 60.0 * x * xm * (1.0 - 2.0 * x)


class ReferenceGenerator:
    """Reference command of one scenario; ``evaluate(t) -> (r, r', r'')``.

    Parameters
    ----------
    params : Mapping
        A complete set of :data:`reference_gen.parameters.REFERENCE` values, validated here.

    Raises
    ------
    ParamError
        If a value is missing, wrong, out of range, or ``step.ramp_time > step.period / 2``.
    """

    def __init__(self, params: Mapping[str, object]) -> None:
        values = REFERENCE.validate(params)
        message = ramp_fits_period(values)
        if message:
            raise ParamError(message)
        self.params = values
        self.scenario: str = values["scenario"]  # type: ignore[assignment]
        self._T = float(values["sample_time"])  # type: ignore[arg-type]
        self._impl: Callable[[float], tuple[float, float, float]] = {
            "step": self._make_step,
            "sine": self._make_sine,
            "multisine": self._make_multisine,
            "constant": self._make_constant,
        }[self.scenario](values)

    @property
    def sample_time(self) -> float:
        """``T`` [s]."""
        return self._T

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """``(r [m], r' [m/s], r'' [m/s^2])`` at time ``t`` [s]."""
        return self._impl(t)

    def at_sample(self, k: int) -> tuple[float, float, float]:
        """``evaluate(k * T)``, the sample instant computed as everywhere else."""
        return self._impl(k * self._T)

    # -- scenarios ------------------------------------------------------------------------------
    @staticmethod
    def _make_constant(p: Mapping[str, object]):
        value = (float(p["constant.value"]), 0.0, 0.0)  # type: ignore[arg-type]

        def constant(t: float) -> tuple[float, float, float]:
            return value

        return constant

    @staticmethod
    def _make_step(p: Mapping[str, object]):
        low = float(p["step.low"])  # type: ignore[arg-type]
        high = float(p["step.high"])  # type: ignore[arg-type]
        span = high - low
        period = float(p["step.period"])  # type: ignore[arg-type]
        ramp = float(p["step.ramp_time"])  # type: ignore[arg-type]
        half = 0.5 * period
        d1, d2 = span / ramp, span / (ramp * ramp)
        fmod, blend = math.fmod, quintic_blend

        def step(t: float) -> tuple[float, float, float]:
            if t <= 0.0:
                return low, 0.0, 0.0
            tau = fmod(t, period)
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
            s, ds, dds = blend(x)
            return base + sign * span * s, sign * d1 * ds, sign * d2 * dds

        return step

    @staticmethod
    def _make_sine(p: Mapping[str, object]):
        comps = ((float(p["sine.amplitude"]), TWO_PI * float(p["sine.frequency"])),)  # type: ignore[arg-type]
        offset, start = float(p["sine.offset"]), float(p["sine.start_time"])  # type: ignore[arg-type]
        return _faded_sines(offset, comps, start)

    @staticmethod
    def _make_multisine(p: Mapping[str, object]):
        comps = tuple((float(p[f"multisine.amplitude_{i}"]),  # type: ignore[arg-type]
                       TWO_PI * float(p[f"multisine.frequency_{i}"]))  # type: ignore[arg-type]
                      for i in (1, 2, 3))
        return _faded_sines(0.0, comps, float(p["sine.start_time"]))  # type: ignore[arg-type]


def _faded_sines(offset: float, comps: tuple[tuple[float, float], ...], start: float):
    """``offset + g(t) sum a_i sin(w_i t)`` with the quintic fade-in ``g`` over ``start`` s."""
    sin, cos = math.sin, math.cos
    comps = tuple((a, w, a * w, a * w * w) for a, w in comps)
    inv, inv2 = 1.0 / start, 1.0 / (start * start)

    def sines(t: float) -> tuple[float, float, float]:
        # q = sum a sin(w t), q' and q''
        q = dq = ddq = 0.0
        for a, w, aw, aw2 in comps:
            sn, cs = sin(w * t), cos(w * t)
            q += a * sn
            dq += aw * cs
            ddq -= aw2 * sn
        return q, dq, ddq

    def faded(t: float) -> tuple[float, float, float]:
        if t <= 0.0:
            return offset, 0.0, 0.0
        q, dq, ddq = sines(t)
        if t >= start:
            return offset + q, dq, ddq
        g, dg, ddg = quintic_blend(t * inv)
        dg *= inv
        ddg *= inv2
        # product rule: (g q)' = g' q + g q',  (g q)'' = g'' q + 2 g' q' + g q''
        return offset + g * q, dg * q + g * dq, ddg * q + 2.0 * dg * dq + g * ddq

    return faded
