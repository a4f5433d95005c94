"""The sensor model (hydraulic_plant.sensors) and the velocity observer (ppc_controller.velocity).

Behaviour against independent computations: a pure-Python SplitMix64 with its published
reference outputs, Box-Muller in Python floats, the closed-form discretisation of the nominal
load model, the observer's poles and its steady bias, and a sinusoidal motion with the
pressures of the nominal model.
"""
from __future__ import annotations

import ast
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from hydraulic_plant import sensors
from ppc_controller import velocity

pytestmark = pytest.mark.unit

T, M, AREA, A1 = 5e-4, 30.0, 904.778e-6, 4000.0
PHYSICAL = {"sample_time": T, "load_mass": M, "piston_area": AREA}
U64 = (1 << 64) - 1


def _sv(**changes) -> np.ndarray:
    values = {spec.name: spec.default for spec in sensors.SENSOR_SPECS}
    values.update({f"sensor.{k}": v for k, v in changes.items()})
    return sensors.pack(values)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & U64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & U64
    return z ^ (z >> 31)


def _normal(seed: int, k: int, channel: int) -> float:
    """The definition of docs/ARCHITECTURE.md, "Sensor noise", in Python integers and floats."""
    base, i = _mix64(seed), 4 * k + channel
    b1 = _mix64((base + (2 * i + 1) * 0x9E3779B97F4A7C15) & U64)
    b2 = _mix64((base + (2 * i + 2) * 0x9E3779B97F4A7C15) & U64)
    u1, u2 = ((b1 >> 11) + 1) * 2.0 ** -53, (b2 >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


# --- sensors ------------------------------------------------------------------------------

def test_sensor_declarations():
    names = [s.name for s in sensors.SENSOR_SPECS]
    assert tuple(names) == sensors.SENSOR_VECTOR[:len(names)]
    assert all(n.startswith("sensor.") for n in sensors.SENSOR_VECTOR)
    units = {s.name: s.unit for s in sensors.SENSOR_SPECS}
    assert units == {"sensor.position_resolution": "m", "sensor.position_noise_std": "m",
                     "sensor.velocity_noise_std": "m/s", "sensor.pressure_noise_std": "Pa",
                     "sensor.pressure_resolution": "Pa", "sensor.seed": "1",
                     "sensor.delay": "1", "sensor.bandwidth": "Hz"}
    for spec in sensors.SENSOR_SPECS:
        assert spec.default == 0 and spec.min == 0 and spec.max > 0 and spec.description
    assert isinstance(sensors.SENSOR_SPECS[names.index("sensor.seed")].default, int)
    with pytest.raises(ParamError, match="position_noise_std"):
        _sv(position_noise_std=-1.0)
    with pytest.raises(ParamError, match="missing"):
        sensors.pack({})
    with pytest.raises(ParamError, match="sample_time"):
        _sv(bandwidth=100.0)  # the filter's coefficients need T
    defaults = {s.name: s.default for s in sensors.SENSOR_SPECS}
    assert not sensors.enabled(defaults) and not sensors.lagged(defaults)
    assert not sensors.enabled(dict(defaults, **{"sensor.seed": 5}))
    noise = names[:names.index("sensor.seed")]
    for name in noise:
        assert sensors.enabled(dict(defaults, **{name: 1e-9}))
    for name in ("sensor.delay", "sensor.bandwidth"):
        assert sensors.lagged(dict(defaults, **{name: 1})) and not sensors.enabled(
            dict(defaults, **{name: 1}))
    off = _sv()
    assert not sensors.noise_on(off) and not sensors.lag_on(off)


def test_off_returns_the_inputs_bit_for_bit():
    sv = _sv(seed=12345)
    values = [0.0, -0.0, 1e-300, -5e-324, 0.1, -0.0123456789, 1e6, 4.95e6, 3.7e300,
              math.inf, -math.inf, math.nan]
    for k, x in enumerate(values):
        for out, x_in in zip(sensors.measure(sv, k, x, -x, x, x * 0.5),
                             (x, -x, x, x * 0.5)):
            assert _bits(out) == _bits(x_in)


def test_splitmix64_matches_its_reference_and_the_normal_its_definition():
    # Vigna's splitmix64.c from the state 1234567: the first five outputs
    ref = [6457827717110365317, 3203168211198807973, 9817491932198370423,
           4593380528125082431, 16408922859458223821]
    state = [1234567]
    for j, want in enumerate(ref, 1):
        assert _mix64((state[0] + j * 0x9E3779B97F4A7C15) & U64) == want
    for seed, j in ((0, 1), (7, 3), (2 ** 53, 10 ** 9)):
        assert int(sensors.splitmix64_output(seed, j)) == \
            _mix64((_mix64(seed) + j * 0x9E3779B97F4A7C15) & U64)
    for seed, k, c in ((0, 0, 0), (1, 1, 3), (99, 10 ** 7, 2), (2 ** 53, 123456789, 1)):
        assert sensors.standard_normal(seed, k, c) == pytest.approx(_normal(seed, k, c),
                                                                     rel=1e-13, abs=1e-15)


def test_noise_is_a_pure_function_of_seed_sample_and_channel():
    sv = _sv(position_noise_std=1e-6, velocity_noise_std=1e-3, pressure_noise_std=2e4, seed=42)
    forward = [sensors.measure(sv, k, 0.01, 0.02, 5e6, 4e6) for k in range(50)]
    backward = [sensors.measure(sv, k, 0.01, 0.02, 5e6, 4e6) for k in reversed(range(50))][::-1]
    assert [tuple(map(_bits, r)) for r in forward] == [tuple(map(_bits, r)) for r in backward]
    again = sensors.measure(_sv(position_noise_std=1e-6, velocity_noise_std=1e-3,
                                pressure_noise_std=2e4, seed=42), 17, 0.01, 0.02, 5e6, 4e6)
    assert tuple(map(_bits, again)) == tuple(map(_bits, forward[17]))
    other = sensors.measure(_sv(position_noise_std=1e-6, velocity_noise_std=1e-3,
                                pressure_noise_std=2e4, seed=43), 17, 0.01, 0.02, 5e6, 4e6)
    assert all(a != b for a, b in zip(other, forward[17]))
    n = [sensors.standard_normal(42, 17, c) for c in range(4)]
    assert len(set(n)) == 4  # the channels are distinct draws
    assert forward[17][0] == 0.01 + 1e-6 * n[0] and forward[17][3] == 4e6 + 2e4 * n[3]


def test_noise_statistics():
    count = 200_000
    sigma = np.array([1e-3, 1.0, 1e6, 1e6])
    sv = _sv(position_noise_std=1e-3, velocity_noise_std=1.0, pressure_noise_std=1e6, seed=2024)
    draws = np.array([sensors.measure(sv, k, 0.0, 0.0, 0.0, 0.0) for k in range(count)]) / sigma
    for c, name in enumerate(sensors.CHANNELS):
        x = draws[:, c]
        assert abs(x.mean()) < 4.0 / math.sqrt(count), name
        assert abs(x.std() - 1.0) < 0.01, name
        assert abs(np.mean(x[1:] * x[:-1])) < 4.0 / math.sqrt(count), name  # white
    corr = np.corrcoef(draws.T)
    assert np.all(np.abs(corr - np.eye(4)) < 4.0 / math.sqrt(count))  # independent channels
    assert abs(np.mean(np.abs(draws[:, 0]) > 1.959964) - 0.05) < 0.002  # Gaussian tails


def test_quantisation_to_multiples_after_the_noise():
    q_y, q_p = 1e-6, 1e3
    rng = np.random.default_rng(1)
    ys, ps = rng.uniform(-0.04, 0.04, 2000), rng.uniform(0.0, 1e7, 2000)
    sv = _sv(position_resolution=q_y, pressure_resolution=q_p)
    for k, (y, p) in enumerate(zip(ys, ps)):
        y_m, v_m, p1_m, p2_m = sensors.measure(sv, k, y, 0.25, p, p + 0.5 * q_p)
        assert v_m == 0.25
        for x, x_m, q in ((y, y_m, q_y), (p, p1_m, q_p), (p + 0.5 * q_p, p2_m, q_p)):
            n = round(x_m / q)
            assert abs(x_m / q - n) < 1e-9 and x_m == q * n
            assert abs(x_m - x) <= 0.5 * q * (1 + 1e-9)
    sv = _sv(position_resolution=q_y, position_noise_std=3e-6, pressure_noise_std=2e4,
             pressure_resolution=q_p, seed=9)
    y_m, _, p1_m, p2_m = sensors.measure(sv, 5, 0.012, 0.0, 5e6, 4e6)
    assert y_m == q_y * np.rint((0.012 + 3e-6 * _normal(9, 5, 0)) / q_y)
    assert p1_m == q_p * np.rint((5e6 + 2e4 * _normal(9, 5, 2)) / q_p)
    assert p2_m == q_p * np.rint((4e6 + 2e4 * _normal(9, 5, 3)) / q_p)


# --- velocity observer --------------------------------------------------------------------

def _ev(model: str = "pressure", bandwidth: float | None = None) -> np.ndarray:
    values = {"velocity_observer.model": model}
    if bandwidth is not None:
        values["velocity_observer.bandwidth"] = bandwidth
    return velocity.pack(values, PHYSICAL)


def _split(ev):
    return ev[:9].reshape(3, 3), ev[9:12], ev[12:15], ev[15:18]


def test_velocity_declarations():
    specs = {s.name: s for s in velocity.VELOCITY_SPECS}
    assert specs["velocity_source"].default == "measured"
    assert specs["velocity_source"].choices == ("measured", "estimated")
    assert specs["velocity_observer.bandwidth"].unit == "rad/s"
    assert specs["velocity_observer.viscous_friction"].default == A1
    assert len(velocity.ESTIMATOR_VECTOR) == _ev().size == 21
    assert np.array_equal(velocity.pack({}, PHYSICAL), _ev())

    class Gains:  # a law's frozen gains: attributes instead of keys
        sample_time, load_mass, piston_area = T, M, AREA
    assert np.array_equal(velocity.pack({}, Gains()), _ev())
    with pytest.raises(ParamError):
        velocity.pack({"velocity_observer.model": "magic"}, PHYSICAL)


def test_no_rclpy_in_the_cores():
    for module in (sensors, velocity):
        tree = ast.parse(Path(module.__file__).read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not any(name.split(".")[0] == "rclpy" for name in names)


def test_discretisation_is_the_closed_form_and_the_poles_are_placed():
    alpha, b = A1 / M, AREA / M
    e = math.exp(-alpha * T)
    Phi, G0, G1, _ = _split(_ev("pressure"))
    assert Phi[0, 1] == pytest.approx((1 - e) / alpha, rel=1e-12)
    assert Phi[1, 1] == pytest.approx(e, rel=1e-12)
    assert Phi[1, 2] == pytest.approx((1 - e) / alpha, rel=1e-12)
    assert Phi[0, 2] == pytest.approx((T - (1 - e) / alpha) / alpha, rel=1e-9)
    assert G0[1] == pytest.approx(b * (1 - e) / alpha, rel=1e-12)
    # first-order hold: the response to dP = s/T over one sample
    assert G1[1] == pytest.approx(b * (T - (1 - e) / alpha) / (alpha * T), rel=1e-9)
    assert np.allclose(Phi[2], [0.0, 0.0, 1.0]) and G0[2] == G1[2] == 0.0
    for model, n in (("pressure", 3), ("luenberger", 2), ("kinematic", 3)):
        for omega in (100.0, 800.0, 3000.0):
            Phi, _, _, K = _split(_ev(model, omega))
            err = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ Phi
            poles = np.linalg.eigvals(err[:n, :n])
            assert np.allclose(poles, math.exp(-omega * T), atol=1e-4), (model, omega, poles)
    Phi, G0, _, _ = _split(_ev("kinematic"))
    assert np.allclose(Phi, [[1, T, T * T / 2], [0, 1, T], [0, 0, 1]], rtol=1e-12)
    assert not G0.any()


def _sine_run(model, load_force=0.0, sv=None, seconds=4.0, bandwidth=None):
    """y = Y sin(W t) with the pressures of the nominal model (and a constant load force);
    the observer at ``bandwidth`` [rad/s] (default: the declared default)."""
    Y, W = 0.02, 2 * math.pi * 0.5
    t = np.arange(int(round(seconds / T))) * T
    y, v, a = Y * np.sin(W * t), Y * W * np.cos(W * t), -Y * W * W * np.sin(W * t)
    dP = (M * a + A1 * v - load_force) / AREA
    P1, P2 = 5.05e6 + 0.5 * dP, 5.05e6 - 0.5 * dP
    ev, es = _ev(model, bandwidth), velocity.initial_state(0.0)
    sv = _sv() if sv is None else sv
    v_hat = np.empty(t.size)
    for k in range(t.size):
        y_m, _, p1, p2 = sensors.measure(sv, k, y[k], v[k], P1[k], P2[k])
        v_hat[k] = velocity.estimate(ev, es, y_m, p1, p2)
    settled = t >= 0.1  # the observer starts at v_hat = 0 against 63 mm/s
    return (v_hat - v)[settled], ev


@pytest.mark.parametrize("model, bound", [("pressure", 1e-9), ("luenberger", 1e-7),
                                          ("kinematic", 1e-5)])
def test_observer_converges_on_a_nominal_sine(model, bound):
    # measured: pressure 2e-11, luenberger 4e-9 (first-order hold), kinematic 2.4e-6 m/s
    # (jerk Y W^3 = 0.6 mm/s^3 through a third-order observer), of a 63 mm/s peak
    err, _ = _sine_run(model)
    assert np.max(np.abs(err)) < bound


def test_the_disturbance_state_removes_the_load_force_bias():
    err, _ = _sine_run("pressure", load_force=300.0)
    assert np.max(np.abs(err)) < 1e-9
    err, ev = _sine_run("luenberger", load_force=300.0, bandwidth=800.0)
    # steady error of e_k = (I - K C)(Phi e_{k-1} + Phi[:, 2] D) for the constant D = f/m
    Phi, _, _, K = _split(ev)
    IKC = np.eye(2) - np.outer(K[:2], [1.0, 0.0])
    bias = np.linalg.solve(np.eye(2) - IKC @ Phi[:2, :2], IKC @ Phi[:2, 2] * (300.0 / M))
    assert bias[1] > 0.015  # 21 mm/s at 800 rad/s: as large as the motion's velocities
    assert np.allclose(err[-4000:], -bias[1], rtol=1e-6, atol=0)  # err = v_hat - v


def test_observer_with_quantised_position_and_noisy_pressures():
    sv = _sv(position_resolution=1e-6, pressure_noise_std=2e4, seed=3)
    err, _ = _sine_run("pressure", sv=sv)
    rms = float(np.sqrt(np.mean(err ** 2)))
    print(f"\nvelocity observer (pressure, default bandwidth), 1 um + 20 kPa: RMS error "
          f"{rms * 1e3:.3f} mm/s, max {np.max(np.abs(err)) * 1e3:.3f} mm/s")
    assert rms < 0.7e-3, f"RMS velocity error {rms * 1e3:.3f} mm/s (measured 0.47 mm/s)"
    assert abs(np.mean(err)) < 0.1e-3  # no bias from the noise


def test_start_at_rest_against_the_load_force_causes_no_transient():
    ev, es = _ev("pressure"), velocity.initial_state(0.001)
    dP = -300.0 / AREA  # A (P1 - P2) + f = 0
    for _ in range(2000):
        v_hat = velocity.estimate(ev, es, 0.001, 5.05e6 + 0.5 * dP, 5.05e6 - 0.5 * dP)
        assert abs(v_hat) < 1e-12
    assert es[2] == pytest.approx(300.0 / M, rel=1e-9)  # d_hat = f/m


def test_kernel_is_the_matrix_recursion():
    ev, es = _ev("pressure"), velocity.initial_state(0.0)
    Phi, G0, G1, K = _split(ev)
    rng = np.random.default_rng(5)
    x, dP_prev = None, None
    for k in range(200):
        y_m, p1, p2 = 1e-3 * rng.standard_normal(), 5e6 + 1e5 * rng.standard_normal(), 4e6
        v_hat = velocity.estimate(ev, es, y_m, p1, p2)
        dP = p1 - p2
        if x is None:  # start: zero nominal acceleration
            xb = np.array([0.0, 0.0, -AREA / M * dP])
        else:
            xb = Phi @ x + G0 * dP_prev + G1 * (dP - dP_prev)
        x, dP_prev = xb + K * (y_m - xb[0]), dP
        assert v_hat == pytest.approx(x[1], rel=1e-9, abs=1e-12)
        assert np.allclose(es[:3], x, rtol=1e-9, atol=1e-12)


# -- in the closed loop ------------------------------------------------------------------
def test_the_law_sees_the_measured_state_and_the_run_records_the_true_one():
    """simulate with the sensors on: the recorded y is the plant's (a replay of the plant
    with the recorded commands gives it), the law's z1 is the measured y - r, computed here
    from the recorded y with the sensor model's own formula."""
    from axis_runtime.config import resolve
    from axis_offline.simulation import simulate
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE

    sets = ["hydraulic_plant/sensor.position_resolution=1e-6",
            "hydraulic_plant/sensor.position_noise_std=2e-7", "hydraulic_plant/sensor.seed=9",
            "hydraulic_plant/sensor.pressure_noise_std=2e4"]
    config = resolve(controller="aappc", scenario="step", sets=sets)
    run = simulate(config, 0.2)
    assert run.ok, run.status
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    y_true = []
    for u in run["u"]:
        y_true.append(plant.state[0])
        plant.step(float(u))
    assert np.array_equal(np.array(y_true), run["y"])
    k = np.arange(run["y"].size)
    noise = np.array([sensors.standard_normal(9, int(i), 0) for i in k])
    y_m = 1e-6 * np.rint((run["y"] + 2e-7 * noise) / 1e-6)
    assert np.array_equal(run["z1"], y_m - run["r"])
    assert not np.array_equal(run["z1"], run["y"] - run["r"])
    assert run.metrics["max_abs_z1"] == np.abs(run["y"] - run["r"]).max()  # steady window: all
