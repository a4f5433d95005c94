"""Reference commands ``r(t)`` with exact ``r'(t)``, ``r''(t)`` (C2, starting at rest).

Main entry: :class:`ReferenceGenerator` (``evaluate(t)``, ``block(k0, n)``); the arithmetic is
:mod:`reference_gen.kernel`. The formulas of every scenario (step, sine, multisine, constant):
docs/ARCHITECTURE.md, "The reference formulas"; why they are C2 and start at rest:
docs/MODEL.md, "Gaps in the paper, and the values chosen". No rclpy.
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
