"""The ``excitation`` reference (identification experiments): a slow step-like part plus a
faded band multisine with Schroeder phases.

* The kernel's r, r', r'' are the formulas of docs/ARCHITECTURE.md ("The reference formulas"),
  evaluated here independently with numpy on a time grid; r' is the derivative of r and r''
  that of r' (central differences); with the band off it is the step, bit for bit.
* ``envelope()`` bounds every sample over a long horizon and is not loose by more than 2x on
  the default; a reference beyond the stroke or a limit, an inverted band, a band above the
  Nyquist frequency and a ramp longer than half the period are refused with the reason.
* Live changes from and to the excitation are C2 at sample resolution and keep the limits.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from reference_gen.parameters import REFERENCE, envelope, faded_peaks
from reference_gen.signals import ReferenceGenerator

pytestmark = pytest.mark.unit

#: the default limits refuse the excitation (here 1 m/s^2 per sine: peak |r''| 5.7 m/s^2;
#: the default 5 m/s^2 asks 19.2): raised here
WIDE = {"limits.max_acceleration": 10.0}
#: the preset with a band of 1 m/s^2 per sine, the level these cases were written for
DEFAULT = {**REFERENCE.preset("default"), "excitation.band_acceleration": 1.0}
T = DEFAULT["sample_time"]
EPS = np.finfo(float).eps
TWO_PI = 2.0 * math.pi
#: max |s^(n)| on [0, 1] of s = 10x^3 - 15x^4 + 6x^5, n = 0..4
S_MAX = (1.0, 1.875, 10.0 / math.sqrt(3.0), 60.0, 360.0)


def values(limits=WIDE, **changes) -> dict:
    """The default set with scenario excitation, ``limits``, and ``a__b=v`` as ``a.b = v``."""
    out = {**DEFAULT, "scenario": "excitation", **limits}
    out.update({k.replace("__", "."): v for k, v in changes.items()})
    return out


# -- the formulas, independently (numpy) --------------------------------------------------

def blend(x):
    """s, s', s'' of the quintic blend at ``x`` clipped to [0, 1] (arrays)."""
    x = np.clip(x, 0.0, 1.0)
    return (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5, 30 * x ** 2 * (1 - x) ** 2,
            60 * x * (1 - x) * (1 - 2 * x))


def band(p):
    """(a_i, w_i, phi_i) arrays: log-spaced frequencies, Schroeder phases, capped amplitudes."""
    n = p["excitation.components"]
    f = np.geomspace(p["excitation.band_low"], p["excitation.band_high"], n)
    w = TWO_PI * f
    i = np.arange(1, n + 1)
    a = np.minimum(p["excitation.band_acceleration"] / w ** 2, p["excitation.band_amplitude_max"])
    return a, w, -np.pi * i * (i - 1) / n


def expected(p, t):
    """(r, r', r'') at the times ``t`` (>= 0): the step shape as a rise minus a fall, plus
    g(t) sum a_i sin(w_i t + phi_i) with the fade-in g = s(t / Ts) (product rule)."""
    t = np.asarray(t, dtype=float)
    low, high = p["excitation.low"], p["excitation.high"]
    period, ramp = p["excitation.period"], p["excitation.ramp_time"]
    span = high - low
    tau = np.mod(t, period)
    rise, fall = blend(tau / ramp), blend((tau - 0.5 * period) / ramp)
    slow = [low + span * (rise[0] - fall[0]), span / ramp * (rise[1] - fall[1]),
            span / ramp ** 2 * (rise[2] - fall[2])]
    a, w, phi = band(p)
    arg = np.outer(t, w) + phi
    q = np.sin(arg) @ a
    dq = np.cos(arg) @ (a * w)
    ddq = -(np.sin(arg) @ (a * w * w))
    ts = p["excitation.start_time"]
    g, dg, ddg = blend(t / ts)
    dg, ddg = dg / ts, ddg / ts ** 2
    return np.stack([slow[0] + g * q, slow[1] + dg * q + g * dq,
                     slow[2] + ddg * q + 2 * dg * dq + g * ddq], axis=1)


def derivative_bound(p, n) -> float:
    """max |r^(n)| (n >= 1): the ramp's peak plus Leibniz on g q (sums of maxima)."""
    span, ramp = abs(p["excitation.high"] - p["excitation.low"]), p["excitation.ramp_time"]
    a, w, _ = band(p)
    ts = p["excitation.start_time"]
    q = [float(np.sum(a * w ** j)) for j in range(n + 1)]
    return span * S_MAX[n] / ramp ** n + sum(math.comb(n, k) * S_MAX[k] / ts ** k * q[n - k]
                                             for k in range(n + 1))


CASES = {
    "default": values(),
    "one_component": values(excitation__components=1, excitation__band_low=5.0,
                            excitation__band_high=5.0),
    "sixteen_wide": values(excitation__components=16, excitation__band_low=0.5,
                           excitation__band_high=150.0, excitation__band_acceleration=0.5),
    "inverted_slow_long_fade": values(excitation__low=0.015, excitation__high=-0.005,
                                      excitation__period=5.0, excitation__ramp_time=1.5,
                                      excitation__start_time=3.0),
    "uncapped": values(excitation__band_amplitude_max=0.01, excitation__band_acceleration=0.2,
                       excitation__start_time=0.3),
}


@pytest.mark.parametrize("name", CASES)
def test_the_kernel_is_the_formulas(name):
    p = CASES[name]
    gen = ReferenceGenerator(p)
    n = 80000  # 40 s: fade-in, ramps, holds, several periods
    got = gen.block(0, n)
    want = expected(p, np.arange(n) * T)
    scale = np.max(np.abs(want), axis=0)
    assert np.all(scale > 0.0)
    err = np.max(np.abs(got - want), axis=0)
    assert np.all(err <= 1e-10 * scale), (err, scale)
    # rest start at the low level, and the first sample barely moves
    assert gen.evaluate(0.0) == (p["excitation.low"], 0.0, 0.0)
    assert gen.evaluate(-1.0) == (p["excitation.low"], 0.0, 0.0)
    assert abs(gen.at_sample(1)[2]) < 1e-2
    # a block is its samples one by one
    assert gen.block(12345, 300).tolist() == [list(gen.at_sample(k)) for k in range(12345, 12645)]


def test_the_band_is_there_and_the_slow_part_is_the_step_bit_for_bit():
    p = CASES["default"]
    a, w, phi = band(p)
    assert len(a) == 8 and w[0] == pytest.approx(TWO_PI * 2.0) and w[-1] == pytest.approx(TWO_PI * 40.0)
    assert a[0] == p["excitation.band_amplitude_max"]              # capped at low frequencies
    assert a[-1] == pytest.approx(1.0 / w[-1] ** 2)                # 1 m/s^2 at high ones
    rows = ReferenceGenerator(p).block(0, 20000)
    assert np.max(np.abs(rows[:, 2])) > 3.0                          # the band's accelerations
    off = ReferenceGenerator(values(excitation__band_acceleration=0.0))
    step = ReferenceGenerator({**p, "scenario": "step", "step.low": 0.0, "step.high": 0.02,
                               "step.period": 8.0, "step.ramp_time": 2.0})
    for k0 in (0, 17001):
        assert off.block(k0, 20000).tobytes() == step.block(k0, 20000).tobytes()


@pytest.mark.parametrize("name", CASES)
def test_derivatives_match_central_differences(name):
    p = CASES[name]
    gen = ReferenceGenerator(p)
    period, ramp = p["excitation.period"], p["excitation.ramp_time"]
    # r''' jumps at the ramps' ends and at the end of the fade-in
    breaks = [m * period + b for m in range(4) for b in (0.0, ramp, period / 2, period / 2 + ramp)]
    breaks.append(p["excitation.start_time"])
    m3, m4 = derivative_bound(p, 3), derivative_bound(p, 4)
    d = 1e-5
    tol1 = d * d / 6 * m3 + 4 * EPS * 0.05 / d + 1e-15
    tol2 = d * d / 6 * m4 + 4 * EPS * derivative_bound(p, 1) / d + 1e-15
    rng = np.random.default_rng(list(CASES).index(name) + 7)
    checked = 0
    for t in rng.uniform(0.0, 4 * period, 400):
        t = float(t)
        if any(abs(t - b) < 3 * d for b in breaks):
            continue
        _, dr, ddr = gen.evaluate(t)
        rp, drp, _ = gen.evaluate(t + d)
        rm, drm, _ = gen.evaluate(t - d)
        assert (rp - rm) / (2 * d) == pytest.approx(dr, abs=tol1), t
        assert (drp - drm) / (2 * d) == pytest.approx(ddr, abs=tol2), t
        checked += 1
    assert checked > 390


# -- the envelope -------------------------------------------------------------------------

@pytest.mark.parametrize("name", CASES)
def test_the_envelope_bounds_every_sample_over_a_long_horizon(name):
    p = CASES[name]
    e = envelope(p)
    rows = ReferenceGenerator(p).block(0, 200000)  # 100 s
    r, dr, ddr = rows.T
    assert e.low - 1e-17 <= r.min() and r.max() <= e.high + 1e-17, (r.min(), r.max(), e)
    assert np.max(np.abs(dr)) <= e.velocity * (1 + 1e-12), (np.max(np.abs(dr)), e)
    assert np.max(np.abs(ddr)) <= e.acceleration * (1 + 1e-12), (np.max(np.abs(ddr)), e)
    # never looser than the coarse Leibniz sums derived here
    assert e.velocity <= derivative_bound(p, 1) * (1 + 1e-12)
    assert e.acceleration <= derivative_bound(p, 2) * (1 + 1e-12)
    a = band(p)[0]
    lo, hi = sorted((p["excitation.low"], p["excitation.high"]))
    assert (e.low, e.high) == pytest.approx((lo - a.sum(), hi + a.sum()), rel=1e-12)
    if name == "default":  # not loose by more than 2x
        assert r.min() <= 0.5 * e.low and r.max() >= 0.5 * e.high, (r.min(), r.max(), e)
        assert np.max(np.abs(dr)) >= 0.5 * e.velocity, (np.max(np.abs(dr)), e)
        assert np.max(np.abs(ddr)) >= 0.5 * e.acceleration, (np.max(np.abs(ddr)), e)


def test_the_fade_in_bound_holds_with_the_phases():
    """A fast fade-in of a band whose Schroeder phases put q(0) far from 0: the bound of the
    sines (q(0) = 0, |q(t)| <= a1 t) would be beaten several times over; the excitation's
    carries |q(0)| and holds, and is not loose here."""
    p = values(limits={"limits.max_velocity": 100.0, "limits.max_acceleration": 1e6},
               excitation__components=3, excitation__band_low=0.5, excitation__band_high=1.5,
               excitation__band_amplitude_max=0.004, excitation__band_acceleration=100.0,
               excitation__start_time=0.005, excitation__low=0.0, excitation__high=0.0)
    a, w, phi = band(p)
    assert np.all(a == 0.004) and abs(float(np.sum(a * np.sin(phi)))) > 3e-3
    e = envelope(p)
    rows = ReferenceGenerator(p).block(0, 100)  # the fade-in: 10 samples
    peak_v, peak_a = np.max(np.abs(rows[:, 1])), np.max(np.abs(rows[:, 2]))
    assert peak_v <= e.velocity and peak_a <= e.acceleration, (peak_v, peak_a, e)
    assert peak_v >= 0.5 * e.velocity and peak_a >= 0.5 * e.acceleration, (peak_v, peak_a, e)
    v0, a0 = faded_peaks(float(a.sum()), float(np.sum(a * w)), float(np.sum(a * w * w)), 0.005)
    assert peak_v > 2.0 * v0 and peak_a > 2.0 * a0


# -- refusals -----------------------------------------------------------------------------

def refusal(p) -> str:
    with pytest.raises(ParamError) as info:
        ReferenceGenerator(p)
    text = str(info.value)
    assert "\n" not in text, text
    return text


def test_the_default_excitation_is_refused_by_the_default_acceleration_limit():
    text = refusal(values(limits={}))
    assert text.startswith("inconsistent parameters: scenario 'excitation' asks for |r''| up to")
    for want in ("'excitation.band_acceleration' = 1.0 m/s^2", "'excitation.components' = 8",
                 "'limits.max_acceleration' = 1.5 m/s^2"):
        assert want in text, (want, text)
    # accepted once an experiment raises the limit over the bound
    need = envelope(values()).acceleration
    assert 3.0 < need < 6.0
    ReferenceGenerator(values(limits={"limits.max_acceleration": 6.0}))
    # the refusal is not only the bound's conservatism: the samples pass 1.5 m/s^2
    assert np.max(np.abs(ReferenceGenerator(values()).block(0, 20000)[:, 2])) > 1.5


@pytest.mark.parametrize("changes, words", [
    ({"excitation__band_low": 50.0, "excitation__band_high": 40.0},
     ["'excitation.band_low' = 50.0 Hz", "'excitation.band_high' = 40.0 Hz"]),
    ({"sample_time": 0.01, "excitation__band_high": 60.0},
     ["'excitation.band_high' = 60.0 Hz", "Nyquist frequency 50 Hz", "'sample_time' = 0.01 s"]),
    ({"excitation__period": 3.0, "excitation__ramp_time": 2.0},
     ["'excitation.ramp_time' = 2.0 s", "'excitation.period' = 3.0 s"]),
    ({"excitation__high": 0.039},
     ["'excitation.high' = 0.039 m", "'stroke.position_max' = 0.04 m"]),
    ({"excitation__ramp_time": 0.1},
     ["|r'| up to", "'excitation.ramp_time' = 0.1 s", "'limits.max_velocity' = 0.15 m/s"]),
])
def test_an_inconsistent_excitation_is_refused_with_the_reason(changes, words):
    text = refusal(values(**changes))
    assert text.startswith("inconsistent parameters:"), text
    for want in words:
        assert want in text, (want, text)


@pytest.mark.parametrize("changes, name", [
    ({"excitation.components": 0}, "excitation.components"),
    ({"excitation.components": 17}, "excitation.components"),
    ({"excitation.band_low": 0.0}, "excitation.band_low"),
    ({"excitation.band_high": 250.0}, "excitation.band_high"),
    ({"excitation.band_acceleration": -1.0}, "excitation.band_acceleration"),
    ({"excitation.start_time": 0.0}, "excitation.start_time"),
])
def test_bad_values_are_refused_by_name(changes, name):
    with pytest.raises(ParamError, match=name.replace(".", r"\.")):
        ReferenceGenerator({**values(), **changes})


def test_band_edges_are_accepted():
    ReferenceGenerator(values(excitation__band_low=40.0, excitation__band_high=40.0))
    ReferenceGenerator(values(sample_time=0.01, excitation__band_high=49.0))


# -- live changes ---------------------------------------------------------------------------

def jerk_bound(p) -> float:
    """max |r'''| of a step or an excitation (independent, coarse)."""
    if p["scenario"] == "constant":
        return 0.0
    if p["scenario"] == "step":
        return abs(p["step.high"] - p["step.low"]) * S_MAX[3] / p["step.ramp_time"] ** 3
    return derivative_bound(p, 3)


def rate_bounds(p) -> tuple[float, float, float, float]:
    """(low, high, max |r'|, max |r''|), from the envelope (tested above)."""
    e = envelope(p)
    return e.low, e.high, e.velocity, e.acceleration


def blend_jerk_bound(old, new, duration) -> float:
    """max |r'''| of r_o + s d: (1-s) r_o''' + s r_n''' + 3 s' d'' + 3 s'' d' + s''' d."""
    lo_o, hi_o, v_o, a_o = rate_bounds(old)
    lo_n, hi_n, v_n, a_n = rate_bounds(new)
    d = max(hi_n - lo_o, hi_o - lo_n)
    return (max(jerk_bound(old), jerk_bound(new)) + 3 * S_MAX[1] / duration * (a_o + a_n)
            + 3 * S_MAX[2] / duration ** 2 * (v_o + v_n) + S_MAX[3] / duration ** 3 * d)


def assert_c2(rows, jerk) -> None:
    """C2 at sample resolution (the idea of test_safety's check, with bounds from ``jerk`` >=
    |r'''|): Taylor residuals r_{k+1} - r_k - T r'_k - T^2/2 r''_k <= T^3/6 J,
    r'_{k+1} - r'_k - T r''_k <= T^2/2 J, |r''_{k+1} - r''_k| <= T J (plus rounding)."""
    r, dr, ddr = rows.T
    j = jerk * 1.001
    res0 = np.abs(r[1:] - r[:-1] - T * dr[:-1] - 0.5 * T * T * ddr[:-1])
    res1 = np.abs(dr[1:] - dr[:-1] - T * ddr[:-1])
    res2 = np.abs(ddr[1:] - ddr[:-1])
    assert np.all(res0 <= T ** 3 / 6 * j + 8 * EPS * np.max(np.abs(r))), np.max(res0)
    assert np.all(res1 <= T * T / 2 * j + 8 * EPS * np.max(np.abs(dr))), np.max(res1)
    assert np.all(res2 <= T * j + 8 * EPS * np.max(np.abs(ddr))), np.max(res2)


STEP = {**DEFAULT, **WIDE}
CHANGES = {
    # name: (old, new, k0): at the steepest point of the step's ramp; mid-band, mid-fade
    "step_to_excitation": (STEP, values(), 1000),
    "excitation_to_step": (values(), STEP, 9000),
    "excitation_mid_fade_to_constant": (values(), {**STEP, "scenario": "constant",
                                                   "constant.value": -0.03}, 1000),
    "excitation_to_weaker_band": (values(), values(excitation__band_acceleration=0.3,
                                                   excitation__components=5), 12345),
}


@pytest.mark.parametrize("name", CHANGES)
def test_a_live_change_from_or_to_the_excitation_is_c2_and_within_the_limits(name):
    old, new, k0 = CHANGES[name]
    new = dict(new, transition_time=0.2)
    gen = ReferenceGenerator(old).transition_to(new, k0)
    assert gen.transition is not None and gen.transition_time >= 0.2
    start = k0 - 400
    rows = gen.block(start, gen.settled_from - start + 400)
    jerk = blend_jerk_bound(old, new, gen.transition_time)
    assert_c2(rows, jerk)
    # within the stroke and the limits over the blend
    assert new["stroke.position_min"] <= rows[:, 0].min() <= rows[:, 0].max() <= new["stroke.position_max"]
    assert np.max(np.abs(rows[:, 1])) <= new["limits.max_velocity"] * (1 + 1e-12)
    assert np.max(np.abs(rows[:, 2])) <= new["limits.max_acceleration"] * (1 + 1e-12)
    # the old signal before k0, the new one from settled_from on, bit for bit
    assert gen.block(start, 401).tobytes() == ReferenceGenerator(old).block(start, 401).tobytes()
    end = gen.settled_from
    assert gen.block(end, 2000).tobytes() == ReferenceGenerator(new).block(end, 2000).tobytes()
    # no jump in continuous time at either end of the blend
    for t in (k0 * T, k0 * T + gen.transition_time):
        left, right = np.array(gen.evaluate(t - 1e-9)), np.array(gen.evaluate(t + 1e-9))
        assert np.all(np.abs(right - left) <= [1e-9, 1e-8, 2e-9 * jerk * 1.01 + 1e-12]), (t, right - left)
    # a plain switch at k0 would fail the same check
    switched = np.vstack([ReferenceGenerator(old).block(start, k0 - start),
                          ReferenceGenerator(new).block(k0, len(rows) - (k0 - start))])
    with pytest.raises(AssertionError):
        assert_c2(switched, jerk)
