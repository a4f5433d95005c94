"""Independent references for the sensors, the velocity observer and the sine references,
which were only compared with their own kernels (the loop's timing and the clamp:
test_independent_references.py).

Each part is written again here, in plain Python / numpy, from its documented equations
(docs/MODEL.md, docs/ARCHITECTURE.md, docs/PARAMETERS.md), without calling or copying the
compiled kernels, and compared with the product's path (``HydraulicPlant``,
``axis_offline.simulation.simulate``, ``ReferenceGenerator``):

3. the sensors: noise (SplitMix64 + Box-Muller from the seed), resolution, first-order lag and
   the measurement delay;
4. the velocity observer (pressure, luenberger, kinematic) as the law's velocity source;
6. the sine and multisine references with their derivatives (and finite differences).

The tolerance of every comparison is stated where it is made.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator

from independent_common import assert_within as _assert_within
from independent_common import config as _config, states as _states

pytestmark = pytest.mark.unit


# ---------------------------------------------------------------------------------------------
# 3. Sensors (docs/MODEL.md, "Sensors and the velocity estimate", "6. Sensor lag";
#    docs/ARCHITECTURE.md, "Sensor noise").
# ---------------------------------------------------------------------------------------------

U64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15  # SplitMix64's increment


def mix64(z: int) -> int:
    """Stafford's Mix13 (SplitMix64's output function), Python integers modulo 2^64."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & U64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & U64
    return z ^ (z >> 31)


def standard_normal(seed: int, k: int, c: int) -> float:
    """n_c of sample k: outputs 2i + 1, 2i + 2 (i = 4k + c) of SplitMix64 seeded with
    mix64(seed), u_1 = ((b >> 11) + 1) 2^-53, u_2 = (b >> 11) 2^-53, Box-Muller."""
    base, i = mix64(seed), 4 * k + c
    b1 = mix64((base + (2 * i + 1) * GOLDEN) & U64)
    b2 = mix64((base + (2 * i + 2) * GOLDEN) & U64)
    u1, u2 = ((b1 >> 11) + 1) * 2.0 ** -53, (b2 >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def quantise(x: float, q: float) -> float:
    """Q(x, q) = q rint(x / q), ties to even (Python's round); Q(x, 0) = x."""
    return q * round(x / q) if q else x


class SensorReference:
    """What the sensors report of the true states, sample by sample: per channel the
    first-order lag ``tau x_f' = x - x_f`` solved exactly for a signal linear between the
    samples, started at the first sample's value; then the noise of sample k and the
    resolution; then the delay of d samples (the first measurement before that)."""

    def __init__(self, p):
        self.sigma = [p["sensor.position_noise_std"], p["sensor.velocity_noise_std"],
                      p["sensor.pressure_noise_std"], p["sensor.pressure_noise_std"]]
        self.q = [p["sensor.position_resolution"], 0.0, p["sensor.pressure_resolution"],
                  p["sensor.pressure_resolution"]]
        self.seed, self.d, T = int(p["sensor.seed"]), int(p["sensor.delay"]), p["sample_time"]
        fc = p["sensor.bandwidth"]
        if fc:
            tau = 1.0 / (2.0 * math.pi * fc)
            # over [t_{k-1}, t_k] with x linear from x0 to x1 and a = exp(-T / tau):
            # x_f(t_k) = a x_f(t_{k-1}) + (1 - a) x0 + (x1 - x0) (1 - (tau / T)(1 - a))
            self.a = math.exp(-T / tau)
            self.g = 1.0 - (tau / T) * (1.0 - self.a)
        self.fc, self.k, self.filtered, self.previous, self.fifo = fc, 0, None, None, []

    def __call__(self, x):
        x = list(x)
        if self.filtered is None or not self.fc:
            self.filtered = x
        else:
            self.filtered = [self.a * f + (1.0 - self.a) * x0 + (x1 - x0) * self.g
                             for f, x0, x1 in zip(self.filtered, self.previous, x)]
        self.previous = x
        measured = [quantise(f + s * standard_normal(self.seed, self.k, c) if s else f, q)
                    for c, (f, s, q) in enumerate(zip(self.filtered, self.sigma, self.q))]
        self.k += 1
        if not self.d:
            return measured
        if not self.fifo:
            self.fifo = [measured] * self.d
        self.fifo.append(measured)
        return self.fifo.pop(0)


def _sensor_plant(n, **sensor):
    """(true states, measured states) of n samples of a plant with ``sensor.<name>`` values,
    driven by a 5 Hz command of 50 mV (motion of about 2 mm, pressures swinging by MPa)."""
    p = dict(PLANT_CORE.preset("default"))
    p.update({f"sensor.{name}": value for name, value in sensor.items()})
    plant = HydraulicPlant(p)
    T = p["sample_time"]
    true, measured = [], []
    for k in range(n):
        true.append(plant.state)
        measured.append(plant.measured())
        plant.step(0.05 * math.sin(2.0 * math.pi * 5.0 * k * T))
    return p, np.array(true), np.array(measured)


def _reference_measurements(p, true):
    sense = SensorReference(p)
    return np.array([sense(x) for x in true])


NOISY = dict(position_noise_std=2e-7, velocity_noise_std=1e-4, pressure_noise_std=2e4,
             seed=12345)
QUANTISED = dict(NOISY, position_resolution=1e-6, pressure_resolution=100.0)


@pytest.mark.parametrize("sensor", [NOISY, QUANTISED, dict(QUANTISED, seed=2 ** 53)],
                         ids=["noise", "noise+resolution", "largest-seed"])
def test_noise_and_resolution_are_the_documented_generator_bit_for_bit(sensor):
    """No lag: the documented arithmetic (x + sigma n, then q rint(x / q)) in the documented
    order, with the generator's integers exact in Python and the same two libm calls: the same
    bits (the docs promise the same noise bit for bit in every engine)."""
    p, true, measured = _sensor_plant(1500, **sensor)
    expected = _reference_measurements(p, true)
    assert np.array_equal(measured, expected)
    assert all(np.mean(measured[:, c] != true[:, c]) > 0.9 for c in range(4))  # all noisy
    if sensor.get("position_resolution"):
        q_y, q_p = sensor["position_resolution"], sensor["pressure_resolution"]
        assert np.abs(measured[:, 0] - np.round(measured[:, 0] / q_y) * q_y).max() < 1e-20
        assert np.abs(measured[:, 2:] - np.round(measured[:, 2:] / q_p) * q_p).max() == 0.0


def test_resolution_rounds_to_the_nearest_multiple_ties_to_even():
    """Ties are exact with a power-of-two resolution: k + 1/2 goes to the even one of k,
    k + 1 (2.5 q -> 2 q, 3.5 q -> 4 q, -2.5 q -> -2 q); anything else to the nearest."""
    q_y, q_p = 2.0 ** -20, 2.0 ** 6
    base_1, base_2 = 78124, 81250  # even multiples of q_p near the equilibrium pressures
    for offset, nearest in ((2.5, 2), (3.5, 4), (-2.5, -2), (2.4999, 2), (2.5001, 3)):
        p = dict(PLANT_CORE.preset("default"), initial_position=offset * q_y,
                 initial_pressures="parameters", initial_pressure_1=(base_1 + offset) * q_p,
                 initial_pressure_2=(base_2 - offset) * q_p)
        p["sensor.position_resolution"], p["sensor.pressure_resolution"] = q_y, q_p
        plant = HydraulicPlant(p)
        assert plant.state[0] == offset * q_y  # the tie reaches the sensor exactly
        assert plant.measured() == (nearest * q_y, 0.0, (base_1 + nearest) * q_p,
                                    (base_2 - nearest) * q_p)
        assert plant.measured() == tuple(quantise(x, q) for x, q in
                                         zip(plant.state, (q_y, 0.0, q_p, q_p)))


def test_noise_statistics_follow_the_documented_seeding():
    """20000 samples at rest: each channel's noise (measured - true) / sigma has mean 0 and
    standard deviation 1, Gaussian tails, no correlation between channels or samples; the
    same seed gives the same noise, another seed other noise. Bounds: 5 standard errors of
    each estimate (deterministic: the seed is fixed)."""
    n = 20000
    sigma = np.array([2e-7, 1e-4, 2e4, 2e4])
    sensor = dict(position_noise_std=2e-7, velocity_noise_std=1e-4, pressure_noise_std=2e4)
    p = dict(PLANT_CORE.preset("default"), **{f"sensor.{k}": v for k, v in sensor.items()})

    def noise(seed):
        plant = HydraulicPlant(dict(p, **{"sensor.seed": seed}))
        out = []
        for _ in range(n):
            out.append(np.subtract(plant.measured(), plant.state))
            plant.step(0.0)
        return np.array(out) / sigma

    e = noise(7)
    se = 1.0 / math.sqrt(n)
    assert np.all(np.abs(e.mean(axis=0)) < 5 * se)
    assert np.all(np.abs(e.std(axis=0) - 1.0) < 5 * se / math.sqrt(2.0))
    assert np.all(np.abs((e ** 4).mean(axis=0) - 3.0) < 5 * math.sqrt(96.0) * se)  # kurtosis
    beyond = (np.abs(e) > 2.0).mean(axis=0)  # 4.55 % of a normal beyond 2 sigma
    assert np.all(np.abs(beyond - 0.0455) < 5 * math.sqrt(0.0455 * 0.9545) * se)
    correlation = np.corrcoef(e.T)
    assert np.all(np.abs(correlation - np.eye(4)) < 5 * se)
    lag1 = [np.corrcoef(e[1:, c], e[:-1, c])[0, 1] for c in range(4)]
    assert np.all(np.abs(lag1) < 5 * se)
    # the generator's definition: (x + sigma n) - x is sigma n but for an ulp of x, over sigma
    # at most 5e-14 (the pressures)
    definition = np.array([[standard_normal(7, k, c) for c in range(4)] for k in range(200)])
    np.testing.assert_allclose(e[:200], definition, rtol=0, atol=1e-12)
    assert np.array_equal(noise(7)[:500], e[:500])
    other = noise(8)[:500]
    assert np.all(np.abs(np.corrcoef(other.ravel(), e[:500].ravel())[0, 1]) < 0.1)


#: the lag in another arithmetic order (the exact solution written out, not the product's
#: coefficients): about 10 ulps of each channel (y <= 2.2 mm: ulp 4e-19 m, v <= 11 mm/s:
#: 1.7e-18 m/s, P <= 5.4 MPa: 9.3e-10 Pa; measured 2-3 ulps), not growing (|a| < 1). A
#: bandwidth 1 % off moves the output by 1e-7 m, 6e-6 m/s, 2e2 Pa (asserted: >= 1e6 x).
LAG_ATOL = np.array([4e-18, 2e-17, 1e-8, 1e-8])


def test_first_order_lag_is_the_exact_solution_between_samples():
    p, true, measured = _sensor_plant(1500, bandwidth=150.0)
    expected = _reference_measurements(p, true)
    _assert_within(measured, expected, LAG_ATOL, "lag")
    off = _reference_measurements(dict(p, **{"sensor.bandwidth": 151.5}), true)
    assert np.all(np.abs(off - expected).max(axis=0) > 1e6 * LAG_ATOL)
    # the filter starts at the first sample's value, at rest
    assert np.array_equal(measured[0], true[0])


@pytest.mark.parametrize("delay", [1, 3])
def test_lag_noise_resolution_and_delay_in_the_documented_order(delay):
    """The whole chain: lag, then the noise of the sample the value was taken at and the
    resolution, then the FIFO. Quantised values are compared exactly: the lag's ulps move the
    rounding only within an ulp of a tie (not met: the comparison says so if it were)."""
    sensor = dict(QUANTISED, bandwidth=300.0, delay=delay)
    p, true, measured = _sensor_plant(1500, **sensor)
    expected = _reference_measurements(p, true)
    np.testing.assert_array_equal(measured[:, [0, 2, 3]], expected[:, [0, 2, 3]])
    np.testing.assert_allclose(measured[:, 1], expected[:, 1], rtol=0, atol=LAG_ATOL[1])
    # the published value of sample k is the one measured at k - d; the first before that
    undelayed = _reference_measurements(dict(p, **{"sensor.delay": 0}), true)
    np.testing.assert_array_equal(expected[delay:], undelayed[:-delay])
    assert all(np.array_equal(row, undelayed[0]) for row in expected[:delay])


# ---------------------------------------------------------------------------------------------
# 4. The velocity observer (docs/MODEL.md, "Sensors and the velocity estimate";
#    docs/ARCHITECTURE.md, "The velocity observer").
# ---------------------------------------------------------------------------------------------

def _phi(k: int, z: float) -> float:
    """phi_k(z) = sum_j z^j / (j + k)! (phi_0 = exp): the integrals of the exponential."""
    return sum(z ** j / math.factorial(j + k) for j in range(30))


class ObserverReference:
    """``y' = v, v' = b dP - a v + x_3, x_3' = 0`` (pressure: b = A/m, a = a_1/m, x_3 = d;
    luenberger: without x_3; kinematic: a = b = 0, x_3 the acceleration), discretised exactly
    with dP linear between the samples, in closed form with the phi functions (z = -a T):

        Phi = [[1, T phi_1, T^2 phi_2], [0, phi_0, T phi_1], [0, 0, 1]]
        Gamma_0 = b [T^2 phi_2, T phi_1, 0],   Gamma_1 = b [T^2 phi_3, T phi_2, 0]

    x_bar_k = Phi x_hat_{k-1} + Gamma_0 dP_{k-1} + Gamma_1 (dP_k - dP_{k-1}), corrected at
    once, x_hat_k = x_bar_k + K (y_k - y_bar_k). K makes det(z I - (I - K C) Phi) =
    (z - exp(-omega T))^n: that polynomial is affine in K (det(zI - Phi) + C Phi adj(zI - Phi)
    K), matched here at n points z (not Ackermann's formula). The start: the first measured
    position, at rest, x_3 with zero acceleration, no prediction. The nominal Coulomb and
    Stribeck friction at the last estimate are taken off dP as F(v_hat) / A."""

    def __init__(self, law):
        T, model = law["sample_time"], law["velocity_observer.model"]
        a = b = 0.0
        if model != "kinematic":
            a = law["velocity_observer.viscous_friction"] / law["load_mass"]
            b = law["piston_area"] / law["load_mass"]
        p0, p1, p2, p3 = (_phi(k, -a * T) for k in range(4))
        n = 2 if model == "luenberger" else 3
        self.Phi = np.array([[1.0, T * p1, T * T * p2], [0.0, p0, T * p1], [0.0, 0.0, 1.0]])[:n, :n]
        self.G0 = b * np.array([T * T * p2, T * p1, 0.0])[:n]
        self.G1 = b * np.array([T * T * p3, T * p2, 0.0])[:n]
        lam = math.exp(-law["velocity_observer.bandwidth"] * T)
        rows, rhs = [], []
        for z in (-1.0, 0.0, 2.0)[:n]:
            R = z * np.eye(n) - self.Phi
            det = np.linalg.det(R)
            rows.append(det * (self.Phi[0] @ np.linalg.inv(R)))
            rhs.append((z - lam) ** n - det)
        self.K = np.linalg.solve(np.array(rows), np.array(rhs))
        self.n, self.b, self.area = n, b, law["piston_area"]
        self.friction = (law["velocity_observer.coulomb_friction"],
                         law["velocity_observer.stribeck_friction"], law["friction_shape_c1"],
                         law["friction_shape_c2"], law["friction_shape_c3"])
        self.x = self.dP = None
        assert np.allclose(np.linalg.eigvals((np.eye(n) - np.outer(self.K, np.eye(n)[0]))
                                             @ self.Phi), lam, atol=1e-4)

    def __call__(self, y, p1, p2):
        a2, a3, c1, c2, c3 = self.friction
        vh = 0.0 if self.x is None else self.x[1]
        force = a2 * math.tanh(c1 * vh) + a3 * (math.tanh(c2 * vh) - math.tanh(c3 * vh))
        dP = (p1 - force / self.area) - p2
        if self.x is None:  # y_m at rest, zero acceleration: b dP + x_3 = a v = 0
            x_bar = np.array([y, 0.0, -self.b * dP])[:self.n]
        else:
            x_bar = self.Phi @ self.x + self.G0 * self.dP + self.G1 * (dP - self.dP)
        self.x, self.dP = x_bar + self.K * (y - x_bar[0]), dP
        return self.x[1]


#: the doc's example sensors (docs/MODEL.md): a 1 um encoder, 20 kPa pressure noise
EXAMPLE_SENSORS = ["hydraulic_plant/sensor.position_resolution=1e-6",
                   "hydraulic_plant/sensor.pressure_noise_std=2e4", "hydraulic_plant/sensor.seed=1"]


@pytest.mark.parametrize("model,friction,sensors", [
    ("pressure", 0.0, False), ("pressure", 100.0, False), ("pressure", 0.0, True),
    ("luenberger", 0.0, False), ("kinematic", 0.0, False), ("kinematic", 0.0, True)])
def test_estimated_velocity_the_law_gets_is_the_documented_observer(model, friction, sensors):
    """simulate with ``velocity_source = estimated`` and the PID, whose diagnostic z2 = v - r'
    holds the velocity the law got: it equals the reference observer fed with the measured
    state (the recorded true state through the sensor reference above)."""
    sets = ["ppc_controller/velocity_source=estimated",
            f"ppc_controller/velocity_observer.model={model}",
            f"ppc_controller/velocity_observer.coulomb_friction={friction}",
            f"ppc_controller/velocity_observer.stribeck_friction={friction}"]
    config = _config(sets=sets + (EXAMPLE_SENSORS if sensors else []))
    run = simulate(config, 0.3)
    assert run.ok, run.status
    measured = _reference_measurements(PLANT_CORE.select(config.plant), _states(run))
    observer = ObserverReference(config.controller)
    expected = np.array([observer(y, p1, p2) for y, _, p1, p2 in measured])
    got = run["z2"] + run["r_dot"]  # v to an ulp of r' (2e-18 m/s)
    # the same linear recursion with other coefficients' rounding (series and a linear solve
    # against the product's exponential and Ackermann): measured 1.1e-15 m/s against |v| up
    # to 40 mm/s; a bandwidth or a discretisation off moves it by 1e-4 m/s
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    assert np.abs(got - run["v"]).max() > 1e-5  # the law got the estimate, not v


def test_measured_velocity_source_passes_v_through():
    run = simulate(_config(), 0.1)
    np.testing.assert_allclose(run["z2"] + run["r_dot"], run["v"], rtol=0, atol=1e-17)


# ---------------------------------------------------------------------------------------------
# 6. Sine and multisine references (docs/ARCHITECTURE.md, "The reference formulas").
# ---------------------------------------------------------------------------------------------

def _blend(x: float) -> tuple[float, float, float]:
    """s, s', s'' of s = 10 x^3 - 15 x^4 + 6 x^5, clamped outside [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5, 30 * x ** 2 * (1 - x) ** 2,
            60 * x * (1 - x) * (1 - 2 * x))


def faded_sines(t: float, offset: float, components, start: float):
    """(r, r', r'') of r = c + g q, q = sum a_i sin(w_i t), g = s(t / Ts) (1 from Ts on), by
    the product rule; for t < 0 the value at rest at t = 0. Scalar, with libm's sin and cos."""
    t = max(float(t), 0.0)
    g, dg, ddg = _blend(t / start)
    dg, ddg = dg / start, ddg / start ** 2
    q = dq = ddq = 0.0
    for a, f in components:
        w = 2.0 * math.pi * f
        q = q + a * math.sin(w * t)
        dq = dq + a * w * math.cos(w * t)
        ddq = ddq - a * w * w * math.sin(w * t)
    return offset + g * q, dg * q + g * dq, ddg * q + 2 * dg * dq + g * ddq


SINE = dict(scenario="sine", **{"sine.amplitude": 0.015, "sine.frequency": 0.8,
                                "sine.offset": 0.004, "sine.start_time": 1.5})
#: the multisine's own three components, the sine's fade-in; sine.offset is not its centre
MULTI = dict(scenario="multisine", **{"sine.start_time": 0.6, "sine.offset": 0.004,
                                      "multisine.amplitude_2": 0.004,
                                      "multisine.frequency_3": 3.1})


def _generator(values):
    p = dict(REFERENCE.preset("default"))
    p.update(values)
    return ReferenceGenerator(p), p


def _components(p):
    if p["scenario"] == "sine":
        return p["sine.offset"], [(p["sine.amplitude"], p["sine.frequency"])]
    return 0.0, [(p[f"multisine.amplitude_{i}"], p[f"multisine.frequency_{i}"]) for i in (1, 2, 3)]


@pytest.mark.parametrize("values", [SINE, MULTI], ids=["sine", "multisine"])
def test_sine_references_are_the_documented_formulas(values):
    """r, r', r'' at every sample of 40 s (the block the node publishes) and at instants off
    the grid (t < 0, the fade-in's end) against the formulas."""
    gen, p = _generator(values)
    offset, comps = _components(p)
    T, start, n = p["sample_time"], p["sine.start_time"], 80000
    got = gen.block(0, n)
    expected = np.array([faded_sines(k * T, offset, comps, start) for k in range(n)])
    faded = np.arange(n) * T < start
    # after the fade-in the formula is c + sum a_i sin(w_i t), sum a_i w_i cos, -sum a_i w_i^2
    # sin: the same operations in the same order with the same libm calls, so the same bits
    assert np.array_equal(got[~faded], expected[~faded])
    # during it the blend's argument and its 1/Ts, 1/Ts^2 are rounded otherwise (t / Ts
    # against t (1 / Ts)) and the product rule sums terms of up to 0.5 m/s^2: a few ulps of
    # each signal's peak (measured 3e-15 of it at most)
    peak = np.abs(expected).max(axis=0)
    _assert_within(got[faded], expected[faded], 1e-14 * peak, "fade-in")
    for t in (-0.3, 0.0, 1e-4, start - 1e-9, start, 12.345, 39.9):
        _assert_within(gen.evaluate(t), faded_sines(t, offset, comps, start), 1e-14 * peak,
                       f"t = {t}")
    assert gen.evaluate(-0.3) == (offset, 0.0, 0.0) == gen.evaluate(0.0)  # at rest at c
    assert gen.at_sample(12345) == tuple(got[12345])
    assert np.abs(got[:, 0] - offset).max() <= sum(a for a, _ in comps)


@pytest.mark.parametrize("values", [SINE, MULTI], ids=["sine", "multisine"])
def test_sine_reference_derivatives_are_those_of_r_by_finite_differences(values):
    """Central differences of the product's own r and r' over 6 s (fade-in and after):
    |D_h r - r'| <= h^2 / 6 max|r'''| + 4 eps max|r| / h (Taylor's remainder and the
    rounding of the difference), and the same one order up."""
    gen, p = _generator(values)
    offset, comps = _components(p)
    start, h = p["sine.start_time"], 1e-4
    ts = np.linspace(1e-3, 6.0, 1201)
    rows = np.array([[gen.evaluate(t + dt) for dt in (-h, 0.0, h)] for t in ts])  # (n, 3, 3)
    # max |r'''| and |r''''| by Leibniz: sum_k C(n, k) max|g^(k)| max|q^(n-k)|, with max|s^(k)|
    # = 1, 1.875, 10/sqrt(3), 60, 360 on [0, 1]
    blend_max = (1.0, 1.875, 10 / math.sqrt(3), 60.0, 360.0)

    def bound(order):
        q = [sum(a * (2 * np.pi * f) ** j for a, f in comps) for j in range(order + 1)]
        return sum(math.comb(order, k) * blend_max[k] / start ** k * q[order - k]
                   for k in range(order + 1))

    eps = np.finfo(float).eps
    tolerances = []
    for i, order in ((0, 3), (1, 4)):  # r -> r' (bound r'''), r' -> r'' (bound r'''')
        central = (rows[:, 2, i] - rows[:, 0, i]) / (2 * h)
        tolerances.append(h * h / 6 * bound(order) + 4 * eps * np.abs(rows[:, :, i]).max() / h)
        assert np.abs(central - rows[:, 1, i + 1]).max() <= tolerances[-1]
    # the bound is tight enough to see a missing term: the fade-in's g' q in r' alone is far
    # above it
    fading = ts[ts < start]
    g_dot_q = [_blend(t / start)[1] / start * faded_sines(t, 0.0, comps, 1e-12)[0] for t in fading]
    assert np.abs(g_dot_q).max() > 100 * tolerances[0]
