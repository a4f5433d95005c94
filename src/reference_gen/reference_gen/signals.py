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

For ``t < 0`` every command is its value at rest at ``t = 0``. The arithmetic is
:mod:`reference_gen.kernel` (compiled, shared with the batch engine). No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.paramspec import ParamError

from . import kernel
from .kernel import quintic_blend
from .parameters import REFERENCE, ramp_fits_period

__all__ = ["ReferenceGenerator", "quintic_blend", "ramp_fits_period"]

TWO_PI = kernel.TWO_PI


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
        self.vector = kernel.pack(values)  # reference_gen.kernel layout

    @property
    def sample_time(self) -> float:
        """``T`` [s]."""
        return self._T

    def warm_up(self) -> None:
        """Load (or compile) the compiled reference now, not at the first sample."""
        kernel.reference_eval(self.vector, 0.0)

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """``(r [m], r' [m/s], r'' [m/s^2])`` at time ``t`` [s]."""
        return kernel.reference_eval(self.vector, float(t))

    def block(self, k0: int, n: int) -> np.ndarray:
        """``(n, 3)`` array: row ``i`` is :meth:`at_sample` ``(k0 + i)``, bit for bit, computed in
        one compiled call (the reference node's blocks)."""
        out = np.empty((n, 3))
        kernel.reference_block(self.vector, k0, self._T, out)
        return out

    def at_sample(self, k: int) -> tuple[float, float, float]:
        """``evaluate(k * T)``, the sample instant computed as everywhere else."""
        return kernel.reference_eval(self.vector, k * self._T)
