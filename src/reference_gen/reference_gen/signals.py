"""Reference commands ``r(t)`` with exact ``r'(t)``, ``r''(t)`` (C2, starting at rest).

Main entry: :class:`ReferenceGenerator` (``evaluate(t)``, ``block(k0, n)``,
``transition_to(params, k0)``); the arithmetic is :mod:`reference_gen.kernel`. The formulas of
every scenario (step, sine, multisine, constant, excitation): docs/ARCHITECTURE.md, "The
reference formulas"; the C2 blend of a live change and the limits it keeps: "Transitions and
limits" there; why they are C2 and start at rest: docs/MODEL.md, "Gaps in the paper, and the
values chosen". No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np
from axis_common.paramspec import ParamError

from . import kernel
from .kernel import quintic_blend
from .parameters import (BLEND_PEAK_1, BLEND_PEAK_2, REFERENCE, TRANSITION_TIME_MAX, envelope,
                         ramp_fits_period)

__all__ = ["ReferenceGenerator", "quintic_blend", "ramp_fits_period", "transition_duration"]

TWO_PI = kernel.TWO_PI


def transition_duration(old: Mapping[str, object], new: Mapping[str, object]) -> float:
    """``T_tr`` [s] of the blend from the reference of the value set ``old`` to that of ``new``
    (both complete and valid); 0.0 if both give the same signal (no transition needed).

    With the envelopes (:func:`reference_gen.parameters.envelope`) of both signals, peaks
    ``V = max(V_old, V_new)``, ``A = max(A_old, A_new)``, ``|r_new - r_old| <= D = max(high_new -
    low_old, high_old - low_new)`` and ``|r_new' - r_old'| <= D' = V_old + V_new``, the blend
    ``r = r_old + s (r_new - r_old)`` has ``|r'| <= V + 1.875 D / T_tr`` and
    ``|r''| <= A + 2 (1.875) D' / T_tr + (10 / sqrt(3)) D / T_tr^2``. ``T_tr`` is the larger of
    ``transition_time`` (of ``new``) and the shortest duration that keeps both within
    ``limits.max_velocity`` / ``limits.max_acceleration`` (of ``new``).

    Raises
    ------
    ParamError
        If no duration up to :data:`~reference_gen.parameters.TRANSITION_TIME_MAX` does (the
        running reference at or beyond a limit leaves no room for the blend).
    """
    if np.array_equal(kernel.pack(old), kernel.pack(new)):
        return 0.0
    eo, en = envelope(old), envelope(new)
    v_max = float(new["limits.max_velocity"])  # type: ignore[arg-type]
    a_max = float(new["limits.max_acceleration"])  # type: ignore[arg-type]
    d0 = max(en.high - eo.low, eo.high - en.low, 0.0)
    d1 = eo.velocity + en.velocity
    room_v = v_max - max(eo.velocity, en.velocity)
    room_a = a_max - max(eo.acceleration, en.acceleration)
    need_v = need_a = 0.0
    if d0 > 0.0:
        need_v = BLEND_PEAK_1 * d0 / room_v if room_v > 0.0 else math.inf
    if d0 > 0.0 or d1 > 0.0:
        if room_a > 0.0:  # room_a T^2 - 2 (1.875) d1 T - (10/sqrt 3) d0 = 0, positive root
            b = 2.0 * BLEND_PEAK_1 * d1
            need_a = (b + math.sqrt(b * b + 4.0 * room_a * BLEND_PEAK_2 * d0)) / (2.0 * room_a)
        else:
            need_a = math.inf
    need = max(need_v, need_a)
    if not need <= TRANSITION_TIME_MAX:
        if need_v >= need_a:
            name, limit, unit, peak = ("limits.max_velocity", v_max, "m/s",
                                       max(eo.velocity, en.velocity))
        else:
            name, limit, unit, peak = ("limits.max_acceleration", a_max, "m/s^2",
                                       max(eo.acceleration, en.acceleration))
        why = ("leaves no room for the blend" if math.isinf(need) else
               f"leaves the blend {need:.6g} s, more than the {TRANSITION_TIME_MAX:g} s allowed")
        raise ParamError(
            f"inconsistent parameters: no smooth transition from scenario '{old['scenario']}' "
            f"to '{new['scenario']}' within '{name}' = {limit!r} {unit}: the larger peak of the "
            f"two, {peak:.6g} {unit}, {why} (raise '{name}' first)")
    return max(float(new["transition_time"]), need)  # type: ignore[arg-type]


class ReferenceGenerator:
    """Reference command of one scenario; ``evaluate(t) -> (r, r', r'')``.

    A generator made by :meth:`transition_to` blends from the signal it came from to the new one
    (docs/ARCHITECTURE.md, "Transitions and limits").

    Parameters
    ----------
    params : Mapping
        A complete set of :data:`reference_gen.parameters.REFERENCE` values, validated here.

    Raises
    ------
    ParamError
        If a value is missing, wrong, out of range, or a rule of the group fails (stroke and
        limits, ``step.ramp_time > step.period / 2``, the excitation's ramp and band).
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
        #: the scenario vector this generator ends in (its own unless a transition)
        self.target = self.vector
        #: the running transition: (first sample, duration [s], first sample after it) or None
        self.transition: tuple[int, float, int] | None = None

    @property
    def sample_time(self) -> float:
        """``T`` [s]."""
        return self._T

    @property
    def transition_time(self) -> float:
        """``T_tr`` [s] of this generator's transition, 0.0 if it is none."""
        return 0.0 if self.transition is None else self.transition[1]

    @property
    def settled_from(self) -> int:
        """The first sample from which this generator is its target signal (0 without a
        transition): the earliest sample a next :meth:`transition_to` may start at."""
        return 0 if self.transition is None else self.transition[2]

    def warm_up(self) -> None:
        """Load (or compile) the compiled reference now, not at the first sample: a point and
        a block of one row (the node's blocks), thrown away."""
        kernel.reference_eval(self.vector, 0.0)
        self.block(0, 1)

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

    def prepare(self, params: Mapping[str, object]) -> "PreparedChange":
        """The costly part of :meth:`transition_to` ``(params, k0)`` for any ``k0``: the new
        generator and the transition's duration (None if there is none within the limits).

        Raises
        ------
        ParamError
            ``params`` invalid.
        """
        new = ReferenceGenerator(params)
        try:
            duration = transition_duration(self.params, new.params)
        except ParamError:
            duration = None
        return PreparedChange(self.params, new, duration)

    def transition_to(self, params: Mapping[str, object], k0: int,
                      prepared: "PreparedChange | None" = None) -> "ReferenceGenerator":
        """The generator that goes on from sample ``k0`` with the values ``params``.

        It equals this generator's target signal up to ``k0`` (``r_old``) and blends C2 into the
        new one, ``r = (1 - s) r_old + s r_new``, ``s = quintic_blend((t - k0 T) / T_tr)``, with
        ``T_tr`` = :func:`transition_duration`; from its :attr:`settled_from` on it is exactly
        ``ReferenceGenerator(params)``. Without a change of the signal (only limits,
        ``transition_time`` or another scenario's values changed) it is
        ``ReferenceGenerator(params)`` at once, the same signal as before.

        Raises
        ------
        ParamError
            ``params`` invalid, no transition within the limits, or ``k0`` before
            :attr:`settled_from` (a transition is running: the next change waits for its end).

        ``prepared`` (:meth:`prepare`, made from ``params`` while this generator ran, e.g. on
        another thread) saves building the new generator and its transition's duration here.
        """
        if prepared is not None and prepared.old is self.params:
            new, duration = prepared.new, prepared.duration
        else:
            new, duration = ReferenceGenerator(params), None
        if new._T != self._T:
            raise ParamError(f"'sample_time' cannot change ({self._T!r} -> {new._T!r} s)")
        k0 = int(k0)
        if k0 < self.settled_from:
            raise ParamError(f"a transition is running until sample {self.settled_from}: the "
                             f"next change starts there at the earliest (asked for {k0})")
        if duration is None:
            duration = transition_duration(self.params, new.params)  # self.params: its target's
        if duration == 0.0:
            return new
        t0 = k0 * self._T
        vector = kernel.pack_transition(t0, duration, self.target, new.target)
        new.vector = vector
        new.transition = (k0, duration, _first_sample_after(t0, vector[2], k0, duration, self._T))
        return new


class PreparedChange(NamedTuple):
    """What :meth:`ReferenceGenerator.transition_to` needs besides ``k0``, made ahead."""
    old: Mapping[str, object]  # the target values it was made against (``params`` of it)
    new: "ReferenceGenerator"
    duration: float | None  # None: transition_to meets the error itself


def _first_sample_after(t0: float, inv: float, k0: int, duration: float, T: float) -> int:
    """The first sample ``k`` whose blend argument ``(k T - t0) / T_tr`` is >= 1, computed as
    the kernel does."""
    k = k0 + max(1, int(duration / T) - 1)
    while (k * T - t0) * inv >= 1.0:
        k -= 1
    while (k * T - t0) * inv < 1.0:
        k += 1
    return k
