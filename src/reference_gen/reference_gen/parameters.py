"""Declaration of every reference-generator parameter (docs/PARAMETERS.md).

The paper calls its commands only "step-like" (Case 1) and "sine-like" (Case 2); the formulas
are this project's choice (docs/ARCHITECTURE.md, "The reference formulas"). Main entries:
:data:`REFERENCE`, :data:`REFERENCE_NODE`, :func:`envelope` (range of ``r`` and upper bounds of
``|r'|``, ``|r''|`` of the active scenario, what the rules check against the stroke and the
limits: docs/ARCHITECTURE.md, "Transitions and limits"). No numpy, no numba.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from axis_common.paramspec import ParamGroup, ParamSpec
from axis_common.common_params import SAMPLE_TIME, RUN_ID, WAIT_FOR_SUBSCRIBER
from axis_common.stroke import STROKE_LIMITS, stroke_rule

__all__ = ["REFERENCE_SPECS", "REFERENCE", "NODE_SPECS", "REFERENCE_NODE", "POSITION_RANGE",
           "TRANSITION_TIME_MAX", "BLEND_PEAK_1", "BLEND_PEAK_2", "Envelope", "envelope",
           "faded_peaks", "EXCITATION_COMPONENTS_MAX", "BAND_FREQUENCY_MAX", "excitation_band",
           "ramp_fits_period", "excitation_ramp_fits_period", "band_in_order",
           "band_below_nyquist", "inside_stroke", "within_velocity", "within_acceleration"]

#: static bound of every position parameter [m]; the real bound is the stroke limits (rules)
POSITION_RANGE = 1.0
#: longest transition after a live change [s] (``transition_time`` and the limits' need)
TRANSITION_TIME_MAX = 1e3
#: max |s'| and max |s''| of the quintic blend s on [0, 1] (at x = 1/2 and x = 1/2 +- sqrt(3)/6)
BLEND_PEAK_1 = 1.875
BLEND_PEAK_2 = 10.0 / math.sqrt(3.0)
#: most sines in the excitation's band (``excitation.components``; the kernel's vector holds them)
EXCITATION_COMPONENTS_MAX = 16
#: static bound of the excitation's band [Hz] (the rule: below the Nyquist frequency, too)
BAND_FREQUENCY_MAX = 200.0

_P = POSITION_RANGE
REFERENCE_SPECS = (
    SAMPLE_TIME,
    ParamSpec("scenario", "step", "", "Reference command shape",
              choices=("step", "sine", "constant", "multisine", "excitation")),
    # step-like (Case 1)
    ParamSpec("step.low", 0.0, "m", "Step-like command: lower level", min=-_P, max=_P),
    ParamSpec("step.high", 0.02, "m", "Step-like command: upper level", min=-_P, max=_P),
    ParamSpec("step.period", 8.0, "s", "Step-like command: period of one low-high-low cycle",
              min=0.0, min_exclusive=True, max=1e4),
    ParamSpec("step.ramp_time", 1.0, "s",
              "Step-like command: duration of each smooth (quintic, C2) transition",
              min=0.0, min_exclusive=True, max=1e4),
    # sine-like (Case 2)
    ParamSpec("sine.amplitude", 0.01, "m", "Sine-like command: amplitude", min=0.0, max=_P),
    ParamSpec("sine.frequency", 0.5, "Hz", "Sine-like command: frequency", min=0.0, max=100.0),
    ParamSpec("sine.offset", 0.0, "m", "Sine-like command: centre position", min=-_P, max=_P),
    ParamSpec("sine.start_time", 1.0, "s",
              "Sine-like command: duration of the smooth (C2) amplitude fade-in from rest",
              min=0.0, min_exclusive=True, max=1e4),
    # constant
    ParamSpec("constant.value", 0.0, "m", "Constant command", min=-_P, max=_P),
    # multi-sine: sum of three sines, same fade-in as the sine-like command
    ParamSpec("multisine.amplitude_1", 0.005, "m", "Multi-sine: amplitude of component 1", min=0.0, max=_P),
    ParamSpec("multisine.frequency_1", 0.2, "Hz", "Multi-sine: frequency of component 1", min=0.0, max=100.0),
    ParamSpec("multisine.amplitude_2", 0.003, "m", "Multi-sine: amplitude of component 2", min=0.0, max=_P),
    ParamSpec("multisine.frequency_2", 0.7, "Hz", "Multi-sine: frequency of component 2", min=0.0, max=100.0),
    ParamSpec("multisine.amplitude_3", 0.001, "m", "Multi-sine: amplitude of component 3", min=0.0, max=_P),
    ParamSpec("multisine.frequency_3", 2.3, "Hz", "Multi-sine: frequency of component 3", min=0.0, max=100.0),
    # identification experiments: a slow step-like part plus a band multisine
    ParamSpec("excitation.low", 0.0, "m",
              "Excitation: lower level of its slow step-like part (holds show leakage), where r "
              "starts at rest (the default is the plant's default initial_position, 0 m; "
              "another level needs the plant started there, or the loop begins with that "
              "error)",
              min=-_P, max=_P),
    ParamSpec("excitation.high", 0.02, "m",
              "Excitation: upper level of its slow step-like part", min=-_P, max=_P),
    ParamSpec("excitation.period", 8.0, "s",
              "Excitation: period of one low-high-low cycle of its slow part",
              min=0.0, min_exclusive=True, max=1e4),
    ParamSpec("excitation.ramp_time", 2.0, "s",
              "Excitation: duration of each smooth (quintic, C2) ramp of its slow part (slow "
              "ramps show friction at low speeds)", min=0.0, min_exclusive=True, max=1e4),
    ParamSpec("excitation.components", 8, "1",
              "Excitation: number of sines in its band, log-spaced from band_low to band_high "
              "with Schroeder phases -pi i (i - 1) / N (1: band_low alone)",
              min=1, max=EXCITATION_COMPONENTS_MAX),
    ParamSpec("excitation.band_low", 2.0, "Hz", "Excitation: lowest frequency of its band",
              min=0.0, min_exclusive=True, max=BAND_FREQUENCY_MAX),
    ParamSpec("excitation.band_high", 40.0, "Hz",
              "Excitation: highest frequency of its band (below the Nyquist frequency of "
              "sample_time)", min=0.0, min_exclusive=True, max=BAND_FREQUENCY_MAX),
    ParamSpec("excitation.band_acceleration", 5.0, "m/s^2",
              "Excitation: acceleration amplitude of each sine of its band, a_i = min(this / "
              "(2 pi f_i)^2, band_amplitude_max); 0 turns the band off. The default (8 sines: "
              "r'' up to 19.2 m/s^2, pressure swings well above 20 kPa of sensor noise) is "
              "beyond the default limits.max_acceleration (1.5 m/s^2) and refused: an "
              "identification experiment raises that limit explicitly",
              min=0.0, max=1e4),
    ParamSpec("excitation.band_amplitude_max", 5e-4, "m",
              "Excitation: largest amplitude of a sine of its band (caps the low frequencies)",
              min=0.0, max=_P),
    ParamSpec("excitation.start_time", 1.0, "s",
              "Excitation: duration of the smooth (C2) fade-in of its band from rest",
              min=0.0, min_exclusive=True, max=1e4),
    # what a reference may ask of the axis, and how a live change gets there
    *STROKE_LIMITS,
    ParamSpec("limits.max_velocity", 0.15, "m/s",
              "Largest |r'| a reference may ask for: a scenario whose peak |r'| (upper bound, "
              "fade-in included) is above it is refused, and a live change's transition stays "
              "within it (the default: the envelope's references need 0.10 m/s)",
              min=0.0, min_exclusive=True, max=100.0),
    ParamSpec("limits.max_acceleration", 1.5, "m/s^2",
              "Largest |r''| a reference may ask for: a scenario whose peak |r''| (upper "
              "bound, fade-in included) is above it is refused, and a live change's "
              "transition stays within it (the default: the envelope's references need "
              "0.82 m/s^2; with 10 m/s^2 a 0.2 s blend from step to sine made the default "
              "AAPPC leave its chi_2 bound under the realtime timing)",
              min=0.0, min_exclusive=True, max=1e6),
    ParamSpec("transition_time", 0.5, "s",
              "Shortest duration of the smooth (quintic, C2) blend from the running reference "
              "to the new one after a live parameter change (longer when the velocity and "
              "acceleration limits require it)",
              min=0.0, min_exclusive=True, max=TRANSITION_TIME_MAX),
)


# ----------------------------------------------------------------------------- envelope
@dataclass(frozen=True)
class Envelope:
    """What the active scenario asks for: ``r`` in ``[low, high]`` [m], ``|r'| <= velocity``
    [m/s], ``|r''| <= acceleration`` [m/s^2] at every ``t`` (upper bounds, docs/ARCHITECTURE.md,
    "Transitions and limits"); ``range_text`` / ``rate_text`` name the parameters behind them."""

    low: float
    high: float
    velocity: float
    acceleration: float
    range_text: str
    rate_text: str


# s, s', s'' of the quintic blend, ascending coefficients
_S = (0.0, 0.0, 0.0, 10.0, -15.0, 6.0)
_S1 = (0.0, 0.0, 30.0, -60.0, 30.0)
_S2 = (0.0, 60.0, -180.0, 120.0)


def _poly(c: Sequence[float], x: float) -> float:
    out = 0.0
    for a in reversed(c):
        out = out * x + a
    return out


def _derivative(c: Sequence[float]) -> list[float]:
    return [i * c[i] for i in range(1, len(c))]


def _roots(c: Sequence[float], a: float, b: float) -> list[float]:
    """Real roots of the polynomial ``c`` in ``[a, b]``: the roots of its derivative cut the
    interval into monotone pieces, each bisected to the last bit."""
    c = list(c)
    while c and c[-1] == 0.0:
        c.pop()
    if len(c) <= 1:
        return []
    if len(c) == 2:
        x = -c[0] / c[1]
        return [x] if a <= x <= b else []
    points = [a, *_roots(_derivative(c), a, b), b]
    out = []
    for lo, hi in zip(points, points[1:]):
        f_lo, f_hi = _poly(c, lo), _poly(c, hi)
        if f_lo == 0.0:
            out.append(lo)
            continue
        if f_lo * f_hi > 0.0:
            continue
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if (_poly(c, mid) > 0.0) == (f_lo > 0.0):
                lo = mid
            else:
                hi = mid
        out.append(hi if _poly(c, hi) == 0.0 else lo)
    return out


def _max_on(c: Sequence[float], a: float, b: float) -> float:
    """Maximum of the polynomial ``c`` on ``[a, b]`` (end points and critical points)."""
    return max(_poly(c, x) for x in (a, b, *_roots(_derivative(c), a, b)))


def _combine(*terms: tuple[float, Sequence[float]]) -> list[float]:
    out = [0.0] * max(len(c) for _, c in terms)
    for k, c in terms:
        for i, a in enumerate(c):
            out[i] += k * a
    return out


@functools.lru_cache(maxsize=4096)  # pure; a parameter check asks up to three times per set
def faded_peaks(a0: float, a1: float, a2: float, start: float,
                q0: float = 0.0) -> tuple[float, float]:
    """Upper bounds of ``|r'|`` and ``|r''|`` of ``g(t) q(t)``, ``g = s(t / start)`` for
    ``t < start`` and 1 after, where ``q = sum a_i sin(w_i t + phi_i)``: ``|q| <= a0``,
    ``|q'| <= a1``, ``|q''| <= a2``, and ``|q(t)| <= min(a0, q0 + a1 t)`` (``q0 >= |q(0)|``; 0
    without phases).

    By the product rule and the triangle inequality, with ``x = t / start`` and
    ``m(x) = min(a0, q0 + a1 start x)``: ``|r'| <= m(x) s'(x) / start + a1 s(x)`` and
    ``|r''| <= m(x) |s''(x)| / start^2 + 2 a1 s'(x) / start + a2 s(x)``; their maxima over
    ``x`` in [0, 1] (exact, piece by piece on polynomials: ``m`` bends at ``(a0 - q0) / (a1
    start)``, ``s''`` is >= 0 on [0, 1/2], <= 0 after) bound ``r'``, ``r''`` during the
    fade-in, and at ``x = 1`` they are ``a1``, ``a2``, the bounds after it.
    """
    bend = min(1.0, max(0.0, a0 - q0) / (a1 * start)) if a1 > 0.0 else 1.0
    x_s1 = [0.0, *_S1]  # x s'(x)
    x_s2 = [0.0, *_S2]  # x s''(x)
    rise = ((q0 / start, _S1),) if q0 else ()  # the q0 part of m(x) before the bend
    velocity = max(_max_on(_combine((a1, x_s1), (a1, _S), *rise), 0.0, bend),
                   _max_on(_combine((a0 / start, _S1), (a1, _S)), bend, 1.0))
    rest = ((2.0 * a1 / start, _S1), (a2, _S))
    cuts = sorted({0.0, bend, 0.5, 1.0})
    acceleration = 0.0
    for lo, hi in zip(cuts, cuts[1:]):
        sign = 1.0 if hi <= 0.5 else -1.0
        if hi <= bend:
            q_terms = ((sign * a1 / start, x_s2),
                       *(((sign * q0 / (start * start), _S2),) if q0 else ()))
        else:
            q_terms = ((sign * a0 / (start * start), _S2),)
        acceleration = max(acceleration, _max_on(_combine(*q_terms, *rest), lo, hi))
    return velocity, acceleration


def excitation_band(values: Mapping[str, object]) -> list[tuple[float, float, float]]:
    """``(a_i [m], f_i [Hz], phi_i [rad])`` of the excitation's band, ``i = 1..N``:
    ``f_i = f_lo (f_hi / f_lo)^((i - 1) / (N - 1))`` (``f_1 = f_lo``, ``f_N = f_hi``; N = 1:
    ``f_lo``), Schroeder phases ``phi_i = -pi i (i - 1) / N``, ``a_i = min(A / (2 pi f_i)^2,
    a_max)`` (``A = excitation.band_acceleration``, ``a_max =
    excitation.band_amplitude_max``). The one computation, for the kernel and the envelope."""
    n = int(values["excitation.components"])  # type: ignore[call-overload]
    f_lo, f_hi = float(values["excitation.band_low"]), float(values["excitation.band_high"])  # type: ignore[arg-type]
    accel = float(values["excitation.band_acceleration"])  # type: ignore[arg-type]
    a_max = float(values["excitation.band_amplitude_max"])  # type: ignore[arg-type]
    out = []
    for i in range(1, n + 1):
        if i == 1:
            f = f_lo
        elif i == n:
            f = f_hi
        else:
            f = f_lo * (f_hi / f_lo) ** ((i - 1) / (n - 1))
        w = 2.0 * math.pi * f
        out.append((min(accel / (w * w), a_max), f, -math.pi * i * (i - 1) / n))
    return out


def envelope(values: Mapping[str, object]) -> Envelope:
    """The :class:`Envelope` of the scenario ``values["scenario"]`` selects.

    * step: ``r`` in ``[min(L, H), max(L, H)]``, ``|r'| <= 1.875 |H - L| / Tr``,
      ``|r''| <= (10 / sqrt(3)) |H - L| / Tr^2`` (the peaks of the quintic ramp, reached);
    * sine / multisine: ``r`` in ``c +- sum a_i`` (``c = 0`` for multisine), rates from
      :func:`faded_peaks` with ``a0 = sum a_i``, ``a1 = sum a_i w_i``, ``a2 = sum a_i w_i^2``;
    * excitation: the step's bounds of its slow part plus the band's: ``r`` in ``[min(L, H) -
      a0, max(L, H) + a0]``, rates the step's plus :func:`faded_peaks` of the band (``a0 = sum
      a_i``, ``a1 = sum a_i w_i``, ``a2 = sum a_i w_i^2``, ``q0 = |sum a_i sin(phi_i)|``);
    * constant: ``r = constant.value``, no motion.
    """
    v = values
    scenario = v["scenario"]
    if scenario == "excitation":
        return _excitation_envelope(v)
    if scenario == "step":
        low, high, ramp = float(v["step.low"]), float(v["step.high"]), float(v["step.ramp_time"])  # type: ignore[arg-type]
        span = abs(high - low)
        return Envelope(min(low, high), max(low, high), BLEND_PEAK_1 * span / ramp,
                        BLEND_PEAK_2 * span / (ramp * ramp),
                        f"'step.low' = {low!r} m, 'step.high' = {high!r} m",
                        f"'step.low' = {low!r} m, 'step.high' = {high!r} m, "
                        f"'step.ramp_time' = {ramp!r} s")
    if scenario == "constant":
        value = float(v["constant.value"])  # type: ignore[arg-type]
        return Envelope(value, value, 0.0, 0.0, f"'constant.value' = {value!r} m", "")
    start = float(v["sine.start_time"])  # type: ignore[arg-type]
    if scenario == "sine":
        offset = float(v["sine.offset"])  # type: ignore[arg-type]
        a, f = float(v["sine.amplitude"]), float(v["sine.frequency"])  # type: ignore[arg-type]
        comps = [(a, f)]
        range_text = f"'sine.offset' = {offset!r} m +- 'sine.amplitude' = {a!r} m"
        rate_text = f"'sine.amplitude' = {a!r} m, 'sine.frequency' = {f!r} Hz"
    else:
        offset = 0.0
        comps = [(float(v[f"multisine.amplitude_{i}"]), float(v[f"multisine.frequency_{i}"]))  # type: ignore[arg-type]
                 for i in (1, 2, 3)]
        range_text = ("+- ('multisine.amplitude_1' + 'multisine.amplitude_2' + "
                      "'multisine.amplitude_3') = +- ("
                      + " + ".join(repr(a) for a, _ in comps) + ") m")
        rate_text = ", ".join(f"'multisine.amplitude_{i}' = {a!r} m, 'multisine.frequency_{i}' = "
                              f"{f!r} Hz" for i, (a, f) in enumerate(comps, 1))
    two_pi = 2.0 * math.pi
    a0 = sum(a for a, _ in comps)
    a1 = sum(a * two_pi * f for a, f in comps)
    a2 = sum(a * (two_pi * f) ** 2 for a, f in comps)
    velocity, acceleration = faded_peaks(a0, a1, a2, start)
    return Envelope(offset - a0, offset + a0, velocity, acceleration, range_text,
                    f"{rate_text}, fade-in 'sine.start_time' = {start!r} s")


def _excitation_envelope(v: Mapping[str, object]) -> Envelope:
    low, high = float(v["excitation.low"]), float(v["excitation.high"])  # type: ignore[arg-type]
    ramp, start = float(v["excitation.ramp_time"]), float(v["excitation.start_time"])  # type: ignore[arg-type]
    span = abs(high - low)
    band = excitation_band(v)
    two_pi = 2.0 * math.pi
    a0 = sum(a for a, _, _ in band)
    a1 = sum(a * two_pi * f for a, f, _ in band)
    a2 = sum(a * (two_pi * f) ** 2 for a, f, _ in band)
    q0 = min(a0, abs(sum(a * math.sin(phi) for a, _, phi in band)))
    velocity, acceleration = faded_peaks(a0, a1, a2, start, q0)
    slow = f"'excitation.low' = {low!r} m, 'excitation.high' = {high!r} m"
    names = ("band_low", "band_high", "components", "band_acceleration", "band_amplitude_max")
    units = ("Hz", "Hz", "", "m/s^2", "m")
    band_text = ", ".join(f"'excitation.{n}' = {v['excitation.' + n]!r}" + (f" {u}" if u else "")
                          for n, u in zip(names, units))
    return Envelope(min(low, high) - a0, max(low, high) + a0,
                    BLEND_PEAK_1 * span / ramp + velocity,
                    BLEND_PEAK_2 * span / (ramp * ramp) + acceleration,
                    f"{slow} +- the band's sum of amplitudes {a0:.6g} m ({band_text})",
                    f"{slow}, 'excitation.ramp_time' = {ramp!r} s; {band_text}, fade-in "
                    f"'excitation.start_time' = {start!r} s")


# ----------------------------------------------------------------------------- rules
def _ramp_fits(values: Mapping[str, object], prefix: str) -> str | None:
    ramp, period = values[f"{prefix}.ramp_time"], values[f"{prefix}.period"]
    if ramp > 0.5 * period:  # type: ignore[operator]
        return (f"inconsistent parameters: '{prefix}.ramp_time' = {ramp!r} s must be at most "
                f"half of '{prefix}.period' = {period!r} s (one rise and one fall per period)")
    return None


def ramp_fits_period(values: Mapping[str, object]) -> str | None:
    """Rule ``step.ramp_time <= step.period / 2`` in :class:`ParamGroup` rule form.

    Returns an error message naming both parameters, or ``None``.
    """
    return _ramp_fits(values, "step")


def excitation_ramp_fits_period(values: Mapping[str, object]) -> str | None:
    """Rule ``excitation.ramp_time <= excitation.period / 2`` (its slow part, as the step)."""
    return _ramp_fits(values, "excitation")


def band_in_order(values: Mapping[str, object]) -> str | None:
    """Rule ``excitation.band_low <= excitation.band_high``."""
    low, high = values["excitation.band_low"], values["excitation.band_high"]
    if low > high:  # type: ignore[operator]
        return (f"inconsistent parameters: 'excitation.band_low' = {low!r} Hz must be at most "
                f"'excitation.band_high' = {high!r} Hz (the band's lowest and highest "
                f"frequency)")
    return None


def band_below_nyquist(values: Mapping[str, object]) -> str | None:
    """Rule ``excitation.band_high < 1 / (2 sample_time)`` (the Nyquist frequency)."""
    high, T = values["excitation.band_high"], values["sample_time"]
    nyquist = 0.5 / T  # type: ignore[operator]
    if not high < nyquist:  # type: ignore[operator]
        return (f"inconsistent parameters: 'excitation.band_high' = {high!r} Hz must be below "
                f"the Nyquist frequency {nyquist:.6g} Hz of 'sample_time' = {T!r} s")
    return None


def inside_stroke(values: Mapping[str, object]) -> str | None:
    """Rule: the active scenario's ``r`` stays in ``[stroke.position_min, stroke.position_max]``."""
    e = envelope(values)
    low, high = values["stroke.position_min"], values["stroke.position_max"]
    if e.low < low or e.high > high:  # type: ignore[operator]
        return (f"inconsistent parameters: scenario '{values['scenario']}' moves r over "
                f"[{e.low:.6g}, {e.high:.6g}] m ({e.range_text}), outside the stroke limits "
                f"'stroke.position_min' = {low!r} m .. 'stroke.position_max' = {high!r} m")
    return None


def within_velocity(values: Mapping[str, object]) -> str | None:
    """Rule: the active scenario's peak ``|r'|`` (:func:`envelope`) <= ``limits.max_velocity``."""
    e, limit = envelope(values), values["limits.max_velocity"]
    if e.velocity > limit:  # type: ignore[operator]
        return (f"inconsistent parameters: scenario '{values['scenario']}' asks for |r'| up to "
                f"{e.velocity:.6g} m/s ({e.rate_text}), beyond 'limits.max_velocity' = "
                f"{limit!r} m/s")
    return None


def within_acceleration(values: Mapping[str, object]) -> str | None:
    """Rule: the active scenario's peak ``|r''|`` (:func:`envelope`) <=
    ``limits.max_acceleration``."""
    e, limit = envelope(values), values["limits.max_acceleration"]
    if e.acceleration > limit:  # type: ignore[operator]
        return (f"inconsistent parameters: scenario '{values['scenario']}' asks for |r''| up to "
                f"{e.acceleration:.6g} m/s^2 ({e.rate_text}), beyond 'limits.max_acceleration' "
                f"= {limit!r} m/s^2")
    return None


REFERENCE = ParamGroup("reference_gen", REFERENCE_SPECS,
                       rules=(stroke_rule, ramp_fits_period, excitation_ramp_fits_period,
                              band_in_order, band_below_nyquist, inside_stroke, within_velocity,
                              within_acceleration),
                       title="Reference generator")

NODE_SPECS = (
    ParamSpec("lead_samples", 200, "1",
              "Publish the reference this many samples ahead of the plant's progress (keeps the "
              "reference off the critical path; at least the plant's clock_divider). A reference "
              "parameter change shows after this lead (200 = 0.1 s at 2 kHz)",
              min=1, max=100000, read_only=True),
    ParamSpec("reference_batch", 50, "1",
              "Samples (rows) per /axis/reference message", min=1, max=10000, read_only=True),
    ParamSpec("follow", "clock", "",
              "How the node follows the plant's progress: clock = /clock (published every "
              "clock_divider samples; lead_samples must be >= clock_divider), state = "
              "/axis/state (one more reader on the lockstep topic, read every 5 ms)",
              choices=("clock", "state"), read_only=True),
    WAIT_FOR_SUBSCRIBER,
    RUN_ID,
)

REFERENCE_NODE = ParamGroup("reference_gen", REFERENCE.specs + NODE_SPECS, rules=REFERENCE.rules,
                            title="Reference generator node")
