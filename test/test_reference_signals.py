"""Tests of ``reference_gen.signals``: exact derivatives, C2 blends, rest start, bounds."""
from __future__ import annotations

import math

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_common.stroke import SOFT_LIMIT as STROKE
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator, quintic_blend

pytestmark = pytest.mark.unit

DEFAULT = REFERENCE.preset("default")
EPS = np.finfo(float).eps


def gen(scenario, **changes):
    params = dict(DEFAULT, scenario=scenario)
    params.update({k.replace("__", "."): v for k, v in changes.items()})
    return ReferenceGenerator(params)


#: max |s^(n)(x)| on [0, 1], n = 0..4, for s = 10x^3 - 15x^4 + 6x^5
BLEND_MAX = (1.0, 1.875, 10 / math.sqrt(3), 60.0, 360.0)


def step_bound(span, ramp, n):
    """max |r^(n)| of a quintic ramp of height ``span`` over ``ramp`` s."""
    return abs(span) * BLEND_MAX[n] / ramp ** n


def faded_bound(comps, start, n):
    """Leibniz: max |(g q)^(n)| <= sum_k C(n, k) max|g^(k)| max|q^(n-k)|, q = sum a sin(w t)."""
    def q_max(j):
        return sum(a * (2 * math.pi * f) ** j for a, f in comps)
    return sum(math.comb(n, k) * BLEND_MAX[k] / start ** k * q_max(n - k) for k in range(n + 1))


MULTI = [(DEFAULT[f"multisine.amplitude_{i}"], DEFAULT[f"multisine.frequency_{i}"]) for i in (1, 2, 3)]

SCENARIOS = {
    # name: (generator, breakpoints in [0, horizon], horizon, bound |r'''|, bound |r''''|)
    "step": (lambda: gen("step", step__low=-0.005, step__high=0.015, step__period=4.0,
                         step__ramp_time=0.7),
             [n * 4.0 + b for n in range(3) for b in (0.0, 0.7, 2.0, 2.7)], 12.0,
             step_bound(0.02, 0.7, 3), step_bound(0.02, 0.7, 4)),
    "step_full_ramp": (lambda: gen("step", step__period=2.0, step__ramp_time=1.0),
                       [0.0, 1.0, 2.0, 3.0, 4.0], 6.0, step_bound(0.02, 1.0, 3),
                       step_bound(0.02, 1.0, 4)),
    "sine": (lambda: gen("sine", sine__amplitude=0.015, sine__frequency=0.8,
                         sine__offset=0.004, sine__start_time=1.5),
             [0.0, 1.5], 6.0, faded_bound([(0.015, 0.8)], 1.5, 3),
             faded_bound([(0.015, 0.8)], 1.5, 4)),
    "multisine": (lambda: gen("multisine", sine__start_time=0.6), [0.0, 0.6], 6.0,
                  faded_bound(MULTI, 0.6, 3), faded_bound(MULTI, 0.6, 4)),
    "constant": (lambda: gen("constant", constant__value=0.012), [0.0], 3.0, 0.0, 0.0),
}


def near(t, points, width):
    return any(abs(t - b) < width for b in points)


# -- the blend itself -----------------------------------------------------------------------

def test_quintic_blend_values_and_end_conditions():
    assert quintic_blend(0.0) == (0.0, 0.0, 0.0)
    assert quintic_blend(1.0) == (1.0, 0.0, 0.0)
    assert quintic_blend(-3.0) == (0.0, 0.0, 0.0) and quintic_blend(7.0) == (1.0, 0.0, 0.0)
    s, ds, dds = quintic_blend(0.5)
    assert s == 0.5 and ds == 30 * 0.25 * 0.25 and dds == 0.0
    for x in np.linspace(0.01, 0.99, 37):
        s, ds, dds = quintic_blend(float(x))
        assert s == pytest.approx(10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5, rel=1e-14)
        assert ds == pytest.approx(30 * x ** 2 - 60 * x ** 3 + 30 * x ** 4, rel=1e-12)
        assert dds == pytest.approx(60 * x - 180 * x ** 2 + 120 * x ** 3, rel=1e-10, abs=1e-13)


# -- exact derivatives against finite differences -------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_derivatives_match_central_differences(name):
    make, breaks, horizon, m3, m4 = SCENARIOS[name]
    ref = make()
    rng = np.random.default_rng(list(SCENARIOS).index(name) + 101)
    d = 1e-5
    # central-difference error <= d^2/6 max|f'''| + (rounding) 2 eps max|f| / d
    tol1 = d * d / 6 * m3 + 4 * EPS * STROKE / d + 1e-15
    tol2 = d * d / 6 * m4 + 4 * EPS * 1.0 / d + 1e-15
    checked = 0
    for t in rng.uniform(0.0, horizon, 400):
        t = float(t)
        if near(t, breaks, 3 * d):   # r''' jumps there; r'' FD of r' is only O(d) across it
            continue
        r, dr, ddr = ref.evaluate(t)
        rp, drp, _ = ref.evaluate(t + d)
        rm, drm, _ = ref.evaluate(t - d)
        assert (rp - rm) / (2 * d) == pytest.approx(dr, abs=tol1), t
        assert (drp - drm) / (2 * d) == pytest.approx(ddr, abs=tol2), t
        checked += 1
    assert checked > 390


@pytest.mark.parametrize("name", ["step", "sine", "multisine"])
def test_derivatives_are_not_trivially_zero(name):
    ref = SCENARIOS[name][0]()
    samples = np.array([ref.evaluate(float(t)) for t in np.linspace(0, 6, 6001)])
    assert np.max(np.abs(samples[:, 1])) > 1e-3
    assert np.max(np.abs(samples[:, 2])) > 1e-3


# -- continuity, rest start, bounds ---------------------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_c2_across_breakpoints(name):
    make, breaks, _, m3, _ = SCENARIOS[name]
    ref = make()
    e = 1e-9
    for b in breaks:
        left, right = np.array(ref.evaluate(b - e)), np.array(ref.evaluate(b + e))
        jump = np.abs(right - left)
        # a C2 signal moves by at most 2 e max|r^(i+1)| over [b - e, b + e]
        assert jump[0] < 1e-10 and jump[1] < 1e-8, (b, jump)
        assert jump[2] <= 2 * e * m3 * 1.01 + 1e-12, (b, jump)
    # a C1-only (cubic smoothstep) ramp would jump by 6 (H - L)/Tr^2 in r'' and fail above


def test_step_values_and_levels():
    ref = gen("step", step__low=-0.005, step__high=0.015, step__period=4.0, step__ramp_time=0.7)
    assert ref.evaluate(0.35) == pytest.approx((0.005, 0.02 * 1.875 / 0.7, 0.0), abs=1e-15)
    assert ref.evaluate(1.0) == (0.015, 0.0, 0.0)
    assert ref.evaluate(2.35) == pytest.approx((0.005, -0.02 * 1.875 / 0.7, 0.0), abs=1e-15)
    assert ref.evaluate(3.5) == (-0.005, 0.0, 0.0)
    assert ref.evaluate(4.0 + 1.0) == (0.015, 0.0, 0.0)   # periodic
    r = np.array([ref.evaluate(float(t))[0] for t in np.linspace(0, 12, 24001)])
    assert r.min() >= -0.005 - 1e-17 and r.max() <= 0.015 + 1e-17
    assert r.min() == -0.005 and r.max() == 0.015


def test_sine_values_after_fade_in():
    ref = gen("sine", sine__amplitude=0.015, sine__frequency=0.8, sine__offset=0.004,
              sine__start_time=1.5)
    w = 2 * math.pi * 0.8
    for t in (1.5, 2.0, 3.3, 17.0):
        r, dr, ddr = ref.evaluate(t)
        assert r == pytest.approx(0.004 + 0.015 * math.sin(w * t), abs=1e-16)
        assert dr == pytest.approx(0.015 * w * math.cos(w * t), abs=1e-15)
        assert ddr == pytest.approx(-0.015 * w * w * math.sin(w * t), abs=1e-14)
    # inside the fade-in: product with s(t/Ts) by hand
    t = 0.75
    g, dg, ddg = 0.5, 30 * 0.25 * 0.25 / 1.5, 0.0
    r, dr, ddr = ref.evaluate(t)
    q, dq, ddq = 0.015 * math.sin(w * t), 0.015 * w * math.cos(w * t), -0.015 * w * w * math.sin(w * t)
    assert (r, dr, ddr) == pytest.approx((0.004 + g * q, dg * q + g * dq, ddg * q + 2 * dg * dq + g * ddq),
                                         abs=1e-15)


def test_multisine_sum():
    ref = gen("multisine", sine__start_time=0.6)
    p = DEFAULT
    t = 5.25
    want = sum(p[f"multisine.amplitude_{i}"] * math.sin(2 * math.pi * p[f"multisine.frequency_{i}"] * t)
               for i in (1, 2, 3))
    assert ref.evaluate(t)[0] == pytest.approx(want, abs=1e-16)


@pytest.mark.parametrize("name", SCENARIOS)
def test_starts_at_rest(name):
    ref = SCENARIOS[name][0]()
    r0, dr0, ddr0 = ref.evaluate(0.0)
    assert dr0 == 0.0 and ddr0 == 0.0
    assert ref.evaluate(-1.0) == (r0, 0.0, 0.0)
    # first sample: r'' grows from 0 (no jump at t = 0+)
    _, dr1, ddr1 = ref.at_sample(1)
    assert abs(ddr1) < 1e-2 and abs(dr1) < 1e-5


@pytest.mark.parametrize("changes", [
    {"scenario": "sine", "sine.amplitude": 0.025, "sine.offset": -0.015, "sine.frequency": 1.2},
    {"scenario": "multisine", "multisine.amplitude_1": 0.02, "multisine.amplitude_2": 0.015,
     "multisine.amplitude_3": 0.005},
    {"scenario": "step", "step.low": -0.04, "step.high": 0.04},
])
def test_stays_within_stroke(changes):
    # limits wide enough for these fast signals (the defaults refuse some of them)
    wide = {"limits.max_velocity": 0.25, "limits.max_acceleration": 10.0}
    ref = ReferenceGenerator({**DEFAULT, **wide, **changes})
    r = np.array([ref.evaluate(float(t))[0] for t in np.linspace(0, 20, 40001)])
    assert np.max(np.abs(r)) <= STROKE + 1e-17
    assert np.max(np.abs(r)) > 0.9 * STROKE


def test_at_sample_uses_k_times_T():
    ref = gen("sine")
    T = DEFAULT["sample_time"]
    for k in (0, 1, 7, 12345, 79999):
        assert ref.at_sample(k) == ref.evaluate(k * T)



@pytest.mark.parametrize("name", SCENARIOS)
def test_a_block_is_its_samples_bit_for_bit(name):
    ref = SCENARIOS[name][0]()
    for k0, n in ((0, 50), (7, 1), (12345, 200), (79950, 50)):
        block = ref.block(k0, n)
        assert block.shape == (n, 3)
        assert block.tolist() == [list(ref.at_sample(k)) for k in range(k0, k0 + n)]


# -- parameter errors -----------------------------------------------------------------------

def test_ramp_longer_than_half_period_is_refused():
    with pytest.raises(ParamError) as info:
        gen("step", step__period=4.0, step__ramp_time=2.5)
    assert "step.ramp_time" in str(info.value) and "step.period" in str(info.value)
    gen("step", step__period=4.0, step__ramp_time=2.0)    # exactly half is fine


@pytest.mark.parametrize("changes, name", [
    ({"step.period": 0.0}, "step.period"),
    ({"step.ramp_time": -1.0}, "step.ramp_time"),
    ({"sine.start_time": 0.0}, "sine.start_time"),
    ({"scenario": "square"}, "scenario"),
    ({"step.high": 0.05}, "step.high"),             # beyond stroke.position_max
    ({"step.high": 1.5}, "step.high"),              # beyond its static range
])
def test_bad_values_are_refused_by_name(changes, name):
    with pytest.raises(ParamError, match=name.replace(".", r"\.")):
        ReferenceGenerator({**DEFAULT, **changes})
