"""Safety of the reference: a live change never makes r jump, and the axis's limits hold.

* A change goes through the C2 blend of ``ReferenceGenerator.transition_to``: r, r', r'' are
  continuous at sample resolution (Taylor checks with a third-derivative bound derived here, not
  from the code under test), also at the change and at the end of the transition; the old
  behaviour (switching at k0) fails the same check.
* |r'|, |r''| stay within ``limits.max_velocity`` / ``limits.max_acceleration`` and r within
  the stroke over every transition between pairs of scenarios and values, with worst cases (a
  change at the steepest point of a ramp, sine to step, step to a constant at the other end of
  the stroke).
* A reference outside the stroke or beyond a limit is refused with a one-line reason, by the
  core, at a node's start (status 2) and live (the request fails, the running values stay).
* An unchanged generator is bit for bit the formulas of docs/ARCHITECTURE.md ("The reference
  formulas"), recomputed here in plain Python.
"""
from __future__ import annotations

import itertools
import math
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from reference_gen.parameters import REFERENCE, REFERENCE_NODE, envelope
from reference_gen.signals import ReferenceGenerator, transition_duration

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parent.parent
#: the tests' limits: wider than the defaults (0.15 m/s, 1.5 m/s^2), so that the fast signals
#: that probe the bounds are accepted
LIMITS = {"limits.max_velocity": 0.25, "limits.max_acceleration": 10.0}
D = {**REFERENCE.preset("default"), **LIMITS}
T = D["sample_time"]
EPS = np.finfo(float).eps
TWO_PI = 2.0 * math.pi
#: max |s^(n)| on [0, 1] of s = 10x^3 - 15x^4 + 6x^5, n = 0..3
S_MAX = (1.0, 1.875, 10.0 / math.sqrt(3.0), 60.0)


def values(**changes) -> dict:
    return {**D, **{k.replace("__", "."): v for k, v in changes.items()}}


# -- independent bounds (Leibniz, sums of maxima: coarser than the code's, never tighter) ----

def bounds(p) -> tuple[float, float, tuple[float, float, float, float]]:
    """(low, high, (max|r'|, max|r''|, max|r'''|, unused)) of a value set, derived here."""
    sc = p["scenario"]
    if sc == "constant":
        return p["constant.value"], p["constant.value"], (0.0, 0.0, 0.0, 0.0)
    if sc == "step":
        span, ramp = abs(p["step.high"] - p["step.low"]), p["step.ramp_time"]
        return (min(p["step.low"], p["step.high"]), max(p["step.low"], p["step.high"]),
                tuple(span * S_MAX[n] / ramp ** n for n in (1, 2, 3)) + (0.0,))
    if sc == "sine":
        comps, c = [(p["sine.amplitude"], p["sine.frequency"])], p["sine.offset"]
    else:
        comps, c = [(p[f"multisine.amplitude_{i}"], p[f"multisine.frequency_{i}"])
                    for i in (1, 2, 3)], 0.0
    ts = p["sine.start_time"]
    q = [sum(a * (TWO_PI * f) ** j for a, f in comps) for j in range(4)]
    m = tuple(sum(math.comb(n, k) * S_MAX[k] / ts ** k * q[n - k] for k in range(n + 1))
              for n in (1, 2, 3))
    return c - q[0], c + q[0], m + (0.0,)


def blend_jerk_bound(p_old, p_new, duration) -> float:
    """max |r'''| of r_o + s d: (1-s) r_o''' + s r_n''' + 3 s' d'' + 3 s'' d' + s''' d."""
    lo_o, hi_o, (v_o, a_o, j_o, _) = bounds(p_old)
    lo_n, hi_n, (v_n, a_n, j_n, _) = bounds(p_new)
    d = max(hi_n - lo_o, hi_o - lo_n)
    return (max(j_o, j_n) + 3 * S_MAX[1] / duration * (a_o + a_n)
            + 3 * S_MAX[2] / duration ** 2 * (v_o + v_n) + S_MAX[3] / duration ** 3 * d)


def taylor_violations(rows: np.ndarray, jerk: float) -> dict[str, float]:
    """The worst ratio of each sample-to-sample Taylor residual to its bound from a C2 signal
    with |r'''| <= jerk (> 1: a jump, or r''' above the bound):
    r_{k+1} - r_k - T r'_k - T^2/2 r''_k <= T^3/6 J, r'_{k+1} - r'_k - T r''_k <= T^2/2 J,
    r''_{k+1} - r''_k <= T J (plus rounding)."""
    r, dr, ddr = rows[:, 0], rows[:, 1], rows[:, 2]
    res0 = np.abs(r[1:] - r[:-1] - T * dr[:-1] - 0.5 * T * T * ddr[:-1])
    res1 = np.abs(dr[1:] - dr[:-1] - T * ddr[:-1])
    res2 = np.abs(ddr[1:] - ddr[:-1])
    j = jerk * 1.001
    return {"r": float(np.max(res0 / (T ** 3 / 6 * j + 8 * EPS * np.max(np.abs(r))))),
            "r'": float(np.max(res1 / (T * T / 2 * j + 8 * EPS * np.max(np.abs(dr)) + 1e-300))),
            "r''": float(np.max(res2 / (T * j + 8 * EPS * np.max(np.abs(ddr)) + 1e-300)))}


# -- value sets and transitions ----------------------------------------------------------

SETS = {
    "step": values(),
    "step_wide_fast": values(step__low=-0.04, step__high=0.04, step__ramp_time=0.75),
    "step_top": values(step__low=0.02, step__high=0.04, step__ramp_time=0.2, step__period=2.0),
    "sine": values(scenario="sine"),
    "sine_fast": values(scenario="sine", sine__amplitude=0.03, sine__frequency=1.1,
                        sine__offset=-0.005, sine__start_time=1.0),
    "multisine": values(scenario="multisine"),
    "multisine_big": values(scenario="multisine", multisine__amplitude_1=0.02,
                            multisine__frequency_1=0.3, multisine__amplitude_2=0.01,
                            multisine__frequency_2=1.0, multisine__amplitude_3=0.005,
                            multisine__frequency_3=1.5, sine__start_time=1.0),
    "const_low": values(scenario="constant", constant__value=-0.04),
    "const_high": values(scenario="constant", constant__value=0.04),
}
#: where a change lands: t = 0, the steepest point of the default ramp (0.5 s) and of the wide
#: one (0.375 s), inside the fade-ins, the steepest point of a fall (4.5 s), later
K0 = (0, 750, 1000, 600, 9000, 12345)


def window(gen: ReferenceGenerator, k0: int, margin: int = 200) -> tuple[int, np.ndarray]:
    start = max(0, k0 - margin)
    return start, gen.block(start, gen.settled_from - start + margin)


def test_the_defaults_and_the_presets_pass_every_rule():
    for group in (REFERENCE, REFERENCE_NODE):
        for preset in ("default", "paper"):
            group.validate(group.preset(preset))
    for p in SETS.values():
        ReferenceGenerator(p)


def test_the_config_files_pass_the_rules():
    """config/default.yaml and config/paper.yaml (the studies' ranges: checked by hand, see
    the report; load_spec validates every run, too slow here)."""
    from axis_runtime import config

    for preset in ("default", "paper"):
        ReferenceGenerator(REFERENCE.select(config.resolve(preset).reference))
        from_file = config.resolve("default", REPO / "config" / f"{preset}.yaml")
        ReferenceGenerator(REFERENCE.select(from_file.reference))


@pytest.mark.parametrize("name", ["step", "step_wide_fast", "sine", "sine_fast", "multisine",
                                  "multisine_big"])
def test_the_envelope_bounds_every_sample_and_is_tight(name):
    p = SETS[name]
    e = envelope(p)
    rows = ReferenceGenerator(p).block(0, 40000)
    peak = np.max(np.abs(rows), axis=0)
    assert e.low - 1e-17 <= rows[:, 0].min() and rows[:, 0].max() <= e.high + 1e-17
    assert peak[1] <= e.velocity * (1 + 1e-12) and peak[2] <= e.acceleration * (1 + 1e-12)
    # tight: the exact peak for a ramp, within the fade-in terms for the sines
    tight = {"step": 0.999, "sine": 0.7, "multisine": 0.5}[p["scenario"]]
    assert peak[1] >= tight * e.velocity and peak[2] >= tight * e.acceleration, (peak, e)
    # and never looser than the coarse Leibniz sums derived here
    _, _, (v, a, _, _) = bounds(p)
    assert e.velocity <= v * (1 + 1e-12) and e.acceleration <= a * (1 + 1e-12)


def test_a_change_is_c2_at_sample_resolution_and_a_switch_is_not():
    old, new = SETS["step"], SETS["sine_fast"]
    k0 = 1000  # the steepest point of the ramp
    gen = ReferenceGenerator(old).transition_to(new, k0)
    duration = gen.transition_time
    assert duration >= D["transition_time"]
    jerk = blend_jerk_bound(old, new, duration)
    start, rows = window(gen, k0)
    worst = taylor_violations(rows, jerk)
    assert max(worst.values()) <= 1.0, worst
    # the old behaviour: the new generator from k0 on, a jump at k0
    switched = np.vstack([ReferenceGenerator(old).block(start, k0 - start),
                          ReferenceGenerator(new).block(k0, len(rows) - (k0 - start))])
    assert taylor_violations(switched, jerk)["r"] > 100.0
    # before k0: the old signal; at and after settled_from: the new one, bit for bit
    plain_old, plain_new = ReferenceGenerator(old), ReferenceGenerator(new)
    assert gen.block(start, k0 - start + 1).tobytes() == plain_old.block(start, k0 - start + 1).tobytes()
    end = gen.settled_from
    assert gen.block(end, 500).tobytes() == plain_new.block(end, 500).tobytes()
    # a block of the blend is its samples one by one (one compiled call)
    assert gen.block(k0 - 3, 800).tolist() == [list(gen.at_sample(k)) for k in range(k0 - 3, k0 + 797)]
    assert (end - 1) * T < k0 * T + duration <= end * T + 1e-12
    # in continuous time at both ends of the blend
    for t in (k0 * T, k0 * T + duration):
        left, right = np.array(gen.evaluate(t - 1e-9)), np.array(gen.evaluate(t + 1e-9))
        assert np.all(np.abs(right - left) <= [1e-9, 1e-8, 2e-9 * jerk * 1.01 + 1e-12]), (t, right - left)


def test_every_transition_is_c2_and_within_the_limits():
    """All ordered pairs of SETS, each change at every K0, fast transition_time so the limits
    set the duration."""
    v_max, a_max = D["limits.max_velocity"], D["limits.max_acceleration"]
    lo, hi = D["stroke.position_min"], D["stroke.position_max"]
    worst = {"r": 0.0, "r'": 0.0, "r''": 0.0}
    peak_v = peak_a = 0.0
    count = 0
    for (a, p_old), (b, p_new) in itertools.product(SETS.items(), repeat=2):
        if a == b:
            continue
        p_new = dict(p_new, transition_time=0.01)
        for k0 in K0:
            gen = ReferenceGenerator(p_old).transition_to(p_new, k0)
            start, rows = window(gen, k0)
            r, dr, ddr = rows.T
            assert lo <= r.min() and r.max() <= hi, (a, b, k0)
            assert np.max(np.abs(dr)) <= v_max * (1 + 1e-12), (a, b, k0, np.max(np.abs(dr)))
            assert np.max(np.abs(ddr)) <= a_max * (1 + 1e-12), (a, b, k0, np.max(np.abs(ddr)))
            for key, x in taylor_violations(rows, blend_jerk_bound(p_old, p_new,
                                                                    gen.transition_time)).items():
                worst[key] = max(worst[key], x)
            blend = rows[k0 - start:gen.settled_from - start]
            peak_v = max(peak_v, np.max(np.abs(blend[:, 1])))
            peak_a = max(peak_a, np.max(np.abs(blend[:, 2])))
            count += 1
    assert count == 72 * len(K0)
    assert max(worst.values()) <= 1.0, worst
    # the worst cases come close to the limits: the bounds are not vacuous
    assert peak_v > 0.75 * v_max and peak_a > 0.1 * a_max, (peak_v, peak_a)


@pytest.mark.parametrize("old, new, k0", [
    ("step", "step_wide_fast", 1000),   # at the steepest point of the ramp, to a steep step
    ("sine", "step", 3000),
    ("step_top", "const_low", 600),     # steepest point of a fast ramp to the far end
])
def test_worst_cases_need_a_longer_transition_and_keep_the_limits(old, new, k0):
    p_old, p_new = SETS[old], dict(SETS[new], transition_time=0.01)
    tight = dict(p_new, **{"limits.max_velocity": 0.21, "limits.max_acceleration": 3.0})
    for p in (p_new, tight):
        gen = ReferenceGenerator(p_old).transition_to(p, k0)
        _, rows = window(gen, k0)
        assert gen.transition_time > 0.01
        assert np.max(np.abs(rows[:, 1])) <= p["limits.max_velocity"] * (1 + 1e-12)
        assert np.max(np.abs(rows[:, 2])) <= p["limits.max_acceleration"] * (1 + 1e-12)
    # the duration is the derived one: the velocity term for a big move with little room
    if old == "step":
        room = 0.25 - max(envelope(p_old).velocity, envelope(p_new).velocity)
        assert transition_duration(p_old, p_new) == pytest.approx(1.875 * 0.06 / room, rel=1e-12)


def test_a_change_during_a_transition_waits_for_its_end():
    first = ReferenceGenerator(SETS["step"]).transition_to(SETS["sine"], 1000)
    with pytest.raises(ParamError, match="transition is running until sample"):
        first.transition_to(SETS["const_high"], first.settled_from - 1)
    k = first.settled_from
    second = first.transition_to(SETS["const_high"], k)
    # what a node publishes: the first generator up to k, the second from k on
    rows = np.vstack([first.block(500, k - 500), second.block(k, second.settled_from + 200 - k)])
    jerk = max(blend_jerk_bound(SETS["step"], SETS["sine"], first.transition_time),
               blend_jerk_bound(SETS["sine"], SETS["const_high"], second.transition_time))
    assert max(taylor_violations(rows, jerk).values()) <= 1.0
    # the second blend starts where the first ended, from the sine
    assert second.block(k, 1).tobytes() == ReferenceGenerator(SETS["sine"]).block(k, 1).tobytes()
    assert second.transition[0] == k and second.settled_from > k


def test_no_transition_when_the_signal_does_not_change():
    gen = ReferenceGenerator(SETS["step"])
    for change in ({"limits.max_velocity": 0.3}, {"transition_time": 2.0},
                   {"sine.amplitude": 0.02}):
        after = gen.transition_to({**SETS["step"], **change}, 777)
        assert after.transition is None and after.settled_from == 0
        assert after.block(0, 3000).tobytes() == gen.block(0, 3000).tobytes()


# -- refusals ---------------------------------------------------------------------------

def refusal(**changes) -> str:
    with pytest.raises(ParamError) as info:
        ReferenceGenerator(values(**changes))
    text = str(info.value)
    assert "\n" not in text and text.startswith("inconsistent parameters:"), text
    return text


@pytest.mark.parametrize("changes, names", [
    ({"step__high": 0.05}, ["'step.high' = 0.05 m", "'stroke.position_max' = 0.04 m"]),
    ({"step__low": -0.045}, ["'step.low' = -0.045 m", "'stroke.position_min' = -0.04 m"]),
    ({"scenario": "sine", "sine__offset": 0.035, "sine__amplitude": 0.01},
     ["'sine.offset' = 0.035 m", "'sine.amplitude' = 0.01 m", "'stroke.position_max' = 0.04 m"]),
    ({"scenario": "multisine", "multisine__amplitude_1": 0.02, "multisine__amplitude_2": 0.015,
      "multisine__amplitude_3": 0.01},
     ["'multisine.amplitude_1'", "'multisine.amplitude_3'", "(0.02 + 0.015 + 0.01)",
      "'stroke.position_min' = -0.04 m"]),
    ({"scenario": "constant", "constant__value": -0.05},
     ["'constant.value' = -0.05 m", "'stroke.position_min' = -0.04 m"]),
    ({"step__high": 0.04, "step__ramp_time": 0.2},
     ["|r'| up to 0.375 m/s", "'step.ramp_time' = 0.2 s", "'limits.max_velocity' = 0.25 m/s"]),
    ({"scenario": "sine", "sine__amplitude": 0.02, "sine__frequency": 3.0},
     ["|r'|", "'sine.frequency' = 3.0 Hz", "'limits.max_velocity' = 0.25 m/s"]),
    ({"step__high": 0.001, "step__ramp_time": 0.01},
     ["|r''| up to 57.735 m/s^2", "'step.ramp_time' = 0.01 s",
      "'limits.max_acceleration' = 10.0 m/s^2"]),
    ({"scenario": "sine", "sine__amplitude": 0.02, "sine__frequency": 1.0, "sine__start_time": 0.04},
     ["|r''|", "'sine.start_time' = 0.04 s", "'limits.max_acceleration' = 10.0 m/s^2"]),
    ({"limits__max_velocity": 0.03},   # below the running default step's 0.0375 m/s
     ["|r'| up to 0.0375 m/s", "'limits.max_velocity' = 0.03 m/s"]),
    ({"stroke__position_min": 0.04}, ["'stroke.position_min'", "'stroke.position_max'"]),
])
def test_a_reference_beyond_the_stroke_or_a_limit_is_refused_with_the_reason(changes, names):
    text = refusal(**changes)
    for name in names:
        assert name in text, (name, text)


def test_the_refused_fade_in_does_ask_too_much():
    """The refused sine of the list above, built with the limit relaxed: its samples do pass
    10 m/s^2 (the refusal is not only the bound's conservatism)."""
    p = values(scenario="sine", sine__amplitude=0.02, sine__frequency=1.0, sine__start_time=0.04,
               limits__max_acceleration=100.0)
    rows = ReferenceGenerator(p).block(0, 400)
    assert np.max(np.abs(rows[:, 2])) > 10.0


def test_a_transition_with_no_room_is_refused_with_the_reason():
    old = values(scenario="sine", sine__amplitude=0.03, sine__frequency=1.0)
    at_limit = dict(old, **{"limits.max_velocity": envelope(old).velocity})
    gen = ReferenceGenerator(at_limit)  # allowed: the peak equals the limit
    with pytest.raises(ParamError) as info:
        gen.transition_to(dict(at_limit, **{"sine.amplitude": 0.02}), 5000)
    text = str(info.value)
    assert "\n" not in text and text.startswith("inconsistent parameters: no smooth transition")
    assert "'limits.max_velocity'" in text


# -- an unchanged generator is today's formulas, bit for bit ----------------------------

def _quintic(x):
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    xm = 1.0 - x
    x2 = x * x
    return (x2 * x * (10.0 + x * (6.0 * x - 15.0)), 30.0 * x2 * xm * xm,
            60.0 * x * xm * (1.0 - 2.0 * x))


def formula(p, t):
    """docs/ARCHITECTURE.md, "The reference formulas", in the kernel's order of operations."""
    sc = p["scenario"]
    if sc == "constant":
        return p["constant.value"], 0.0, 0.0
    if sc == "step":
        low, high, period, ramp = p["step.low"], p["step.high"], p["step.period"], p["step.ramp_time"]
        span = high - low
        if t <= 0.0:
            return low, 0.0, 0.0
        tau = math.fmod(t, period)
        half = 0.5 * period
        if tau < ramp:
            x, sign, base = tau / ramp, 1.0, low
        elif tau < half:
            return high, 0.0, 0.0
        elif tau < half + ramp:
            x, sign, base = (tau - half) / ramp, -1.0, high
        else:
            return low, 0.0, 0.0
        s, ds, dds = _quintic(x)
        return base + sign * span * s, sign * (span / ramp) * ds, sign * (span / (ramp * ramp)) * dds
    if sc == "sine":
        offset, comps = p["sine.offset"], [(p["sine.amplitude"], p["sine.frequency"])]
    else:
        offset = 0.0
        comps = [(p[f"multisine.amplitude_{i}"], p[f"multisine.frequency_{i}"]) for i in (1, 2, 3)]
    start = p["sine.start_time"]
    if t <= 0.0:
        return offset, 0.0, 0.0
    q = dq = ddq = 0.0
    for a, f in comps:
        w = TWO_PI * f
        q += a * math.sin(w * t)
        dq += a * w * math.cos(w * t)
        ddq -= a * w * w * math.sin(w * t)
    if t >= start:
        return offset + q, dq, ddq
    g, dg, ddg = _quintic(t * (1.0 / start))
    dg *= 1.0 / start
    ddg *= 1.0 / (start * start)
    return offset + g * q, dg * q + g * dq, ddg * q + 2.0 * dg * dq + g * ddq


@pytest.mark.parametrize("name", ["step", "step_top", "sine_fast", "multisine_big", "const_low"])
def test_an_unchanged_generator_is_the_formulas_bit_for_bit(name):
    p = SETS[name]
    gen = ReferenceGenerator(p)
    for k0, n in ((0, 6000), (17001, 3000)):
        want = np.array([formula(p, k * T) for k in range(k0, k0 + n)])
        assert gen.block(k0, n).tobytes() == want.tobytes()


# -- real node processes ----------------------------------------------------------------

def _node(tmp_path: Path, name: str, params: dict, domain_id: int) -> tuple[subprocess.Popen, Path]:
    """``ros2 run reference_gen reference_node --ros-args --params-file FILE`` in its own
    process (leased domain, localhost discovery), output in ``tmp_path/name.log``."""
    import yaml
    from ros_helpers import resolve_executable

    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"/**/reference_gen": {"ros__parameters": {**LIMITS,
                                                                             **params}}}))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    log = tmp_path / f"{name}.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([resolve_executable("reference_gen", "reference_node"),
                                 "--ros-args", "--params-file", str(path), "-r",
                                 f"__ns:=/{name}"], env=env, stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return proc, log


@pytest.mark.graph
def test_a_node_refuses_a_bad_reference_at_start(tmp_path, ros_domain_id):
    from axis_common.ros_params import EXIT_BAD_PARAMETERS

    cases = {"stroke": ({"step.high": 0.05}, ["'step.high' = 0.05 m", "'stroke.position_max'"]),
             "rate": ({"scenario": "sine", "sine.frequency": 5.0},
                      ["'sine.frequency' = 5.0 Hz", "'limits.max_velocity' = 0.25 m/s"])}
    procs = {n: _node(tmp_path, n, p, ros_domain_id) for n, (p, _) in cases.items()}
    for name, (proc, log) in procs.items():
        assert proc.wait(timeout=60) == EXIT_BAD_PARAMETERS, log.read_text()
        text = log.read_text()
        assert "Traceback" not in text
        line = next(x for x in text.splitlines() if "inconsistent parameters:" in x)
        for want in cases[name][1]:
            assert want in line, text


@pytest.mark.graph
def test_a_running_node_refuses_live_and_blends_an_accepted_change(tmp_path, ros_domain_id):
    """A reference node paced by this process's sample clock: refused sets leave the values;
    two accepted changes, the second set during the first's transition (so it waits), give the
    published r, r', r'' of ``transition_to`` twice, bit for bit: C2 and within the limits."""
    import rclpy
    import yaml
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from axis_common.contract import REFERENCE as TOPIC
    from axis_common.transport import lockstep_qos
    from axis_runtime.param_cli import wait_until_answering

    ns = "ref_live"
    proc, log = _node(tmp_path, ns, {"run_id": "safety"}, ros_domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = Node("reference_safety_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    rows: dict[int, list[float]] = {}
    width = TOPIC.width
    node.create_subscription(
        Float64MultiArray, f"/{ns}/{TOPIC.name}",
        lambda m: rows.update({int(m.data[i]): list(m.data[i:i + width])
                               for i in range(0, len(m.data), width)}), lockstep_qos(1000))
    clock = node.create_publisher(Clock, f"/{ns}/sample_clock", lockstep_qos(100))
    k = -50  # the plant's progress this process fakes

    def call(future):
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), log.read_text()
        return future.result()

    def set_(changes: dict):
        """``ros2 param set`` of all ``changes`` at once; its one result."""
        params = [Parameter(n, value=yaml.safe_load(repr(v) if isinstance(v, float) else v))
                  for n, v in changes.items()]
        return call(client.set_parameters_atomically(params)).result

    def advance(to_k: int) -> None:
        """The sample clock up to ``to_k``, then wait until the reference of it is in."""
        nonlocal k
        while k < to_k:
            k += 50
            clock.publish(Clock(clock=Time(nanoseconds=round(k * T * 1e9)).to_msg()))
            executor.spin_once(timeout_sec=0.002)
        deadline = time.monotonic() + 20.0
        while max(rows, default=-1) < to_k + 100:
            assert time.monotonic() < deadline, log.read_text()
            executor.spin_once(timeout_sec=0.02)

    def advance_until(text: str) -> None:
        deadline = time.monotonic() + 30.0
        while text not in log.read_text():
            assert time.monotonic() < deadline, log.read_text()
            advance(k + 50)

    def advance_until_revision(revision: int) -> None:
        """Until a published row carries ``revision`` (the data, not the log: log lines are
        written by the node's side thread, a few ms after the change is applied)."""
        i_rev, deadline = TOPIC.index("param_revision"), time.monotonic() + 30.0
        while not any(row[i_rev] >= revision for row in rows.values()):
            assert time.monotonic() < deadline, log.read_text()
            advance(k + 50)

    first = {"scenario": "constant", "constant.value": -0.04}  # mid-ramp to the far end
    second = {"constant.value": 0.03}
    try:
        client = AsyncParameterClient(node, f"/{ns}/reference_gen")
        assert wait_until_answering(client, executor, 30.0), log.read_text()
        for changes, want in (
                ({"step.high": 0.05}, ["'step.high' = 0.05 m", "'stroke.position_max' = 0.04 m"]),
                ({"step.ramp_time": 0.1}, ["'step.ramp_time' = 0.1 s", "'limits.max_velocity'"]),
                ({"step.high": 0.001, "step.ramp_time": 0.01},
                 ["|r''| up to 57.735 m/s^2", "'limits.max_acceleration' = 10.0 m/s^2"]),
                ({"limits.max_velocity": 0.03}, ["|r'| up to 0.0375 m/s",
                                                 "'limits.max_velocity' = 0.03 m/s"])):
            result = set_(changes)
            assert not result.successful, changes
            assert result.reason.startswith("inconsistent parameters:"), result.reason
            assert "\n" not in result.reason and all(w in result.reason for w in want), result.reason
        got = call(client.get_parameters(["step.high", "step.ramp_time", "limits.max_velocity"]))
        assert [v.double_value for v in got.values] == [0.02, 1.0, 0.25]
        # the limit at the running step's peak (accepted: the signal stays), then a change
        # whose blend has no room: refused by the node's transition check, then the limit back
        assert set_({"limits.max_velocity": 0.0375}).successful
        result = set_({"step.high": 0.015})
        assert not result.successful and result.reason.startswith(
            "inconsistent parameters: no smooth transition"), result.reason
        assert "'limits.max_velocity' = 0.0375 m/s" in result.reason, result.reason
        assert set_({"limits.max_velocity": 0.25}).successful

        advance(800)  # the default ramp is steepest at sample 1000, what the change meets
        assert set_(first).successful
        advance_until_revision(3)
        advance(k + 200)
        assert set_(second).successful  # during the first transition: it waits
        advance_until("revision 4) applied")
        advance(k + 2500)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    text = log.read_text()
    applied = re.findall(r"parameter change \(revision (\d)\) applied from sample (\d+)", text)
    # revisions 1 and 2 (the limit there and back) were taken together before the first block:
    # the signal stayed; then the two changes
    assert [rev for rev, _ in applied] == ["2", "3", "4"], text
    assert "the reference signal is unchanged" in text and text.count("smooth transition of") == 2
    at = [int(x) for _, x in applied[1:]]
    ks = sorted(rows)
    assert ks == list(range(ks[-1] + 1)), "a sample is missing"
    data = np.array([rows[i] for i in ks])
    i_r = TOPIC.index("r")
    published = data[:, i_r:i_r + 3]
    revision = data[:, TOPIC.index("param_revision")]
    index = np.arange(len(ks))
    assert np.array_equal(revision, 2.0 + (index >= at[0]) + (index >= at[1]))
    # the replica: the core's transitions at the logged samples
    p0 = REFERENCE.select({**REFERENCE_NODE.preset("default"), **LIMITS})
    p1, p2 = {**p0, **first}, {**p0, **first, **second}
    one = ReferenceGenerator(p0).transition_to(p1, at[0])
    assert at[0] < 1000 + 200 and one.settled_from <= at[1] < one.settled_from + 200, (at, one.transition)
    two = one.transition_to(p2, at[1])
    replica = np.vstack([ReferenceGenerator(p0).block(0, at[0]), one.block(at[0], at[1] - at[0]),
                         two.block(at[1], len(published) - at[1])])
    assert published.tobytes() == replica.tobytes()
    assert one.block(0, at[1]).tobytes() == replica[:at[1]].tobytes()  # one: p0 before at[0]
    assert ks[-1] >= two.settled_from
    assert np.max(np.abs(published[:, 1])) <= 0.25 and np.max(np.abs(published[:, 2])) <= 10.0
    jerk = max(blend_jerk_bound(p0, p1, one.transition_time),
               blend_jerk_bound(p1, p2, two.transition_time))
    assert max(taylor_violations(published, jerk).values()) <= 1.0
