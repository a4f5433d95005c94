"""The real axis (axis_common.physics.axis_step, hydraulic_plant.sensors.sense), each part
against a computation that does not use the model's code: the spool's frequency response
against the second-order transfer function, the supply's mass balance against the gas law,
the end-stop rebound against the closed-form spring-damper impact, the cavitation floor and the
chamber's oil mass, the air-oil bulk modulus against a numerical derivative of the mixture's
volume, Walther's law against its straight line, the sensor delay and bandwidth against the
continuous first-order lag. docs/MODEL.md, "The real axis".
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from axis_common import physics
from axis_common.jit import compiled
from axis_common.paramspec import ParamError
from axis_common.physics_params import PROFILES
from axis_common.physics_real import REAL_AXIS, walther_viscosity
from hydraulic_plant import sensors
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE

pytestmark = pytest.mark.unit

DEFAULT = PLANT_CORE.preset("default")
T = 5e-4
Y, V, P1, P2, XS, VS, PS, VC1, VC2, QP, QR, QS, FC = range(len(physics.AXIS_STATE))


def values(quiet: bool = False, **changes) -> dict:
    """A validated plant value set (``a__b`` means ``a.b``); ``quiet``: every profile 0."""
    out = dict(DEFAULT)
    if quiet:
        for name in PROFILES:
            out[f"{name}.offset"] = out[f"{name}.amplitude"] = 0.0
    out.update({k.replace("__", "."): v for k, v in changes.items()})
    return PLANT_CORE.validate(out)


def kernel(quiet: bool = False, **changes):
    """``(values, vector, initial axis state)``."""
    v = values(quiet, **changes)
    p = physics.pack(v)
    return v, p, physics.initial_state(v, p)


def run(p, x, commands, sample_time=T, record=(Y,)):
    """Step ``x`` with each command; the recorded entries after every sample."""
    step = compiled(physics.axis_step)
    out = np.empty((len(commands), len(record)))
    for k, u in enumerate(commands):
        code, _t = step(p, x, float(u), k * sample_time)
        assert code == physics.OK, (code, k)
        out[k] = x[list(record)]
    return out


def _bits(values) -> list[bytes]:
    return [struct.pack("<d", float(x)) for x in values]


# -- off by default ----------------------------------------------------------------------------

def test_every_part_is_declared_and_off_by_default():
    for spec in REAL_AXIS:
        assert spec.unit is not None and spec.description and "." in spec.name
        assert spec.name in PLANT_CORE
    p = physics.pack(DEFAULT)
    assert p[physics.REAL] == 0.0 and p.size == len(physics.PLANT_VECTOR)
    assert physics.PLANT_VECTOR[physics.GUARD - 1] == physics.REAL_VECTOR[-1]  # guard last
    for name in ("sensor.delay", "sensor.bandwidth"):
        assert PLANT_CORE[name].default == 0
    assert not sensors.lagged(DEFAULT)


def test_off_is_plant_step_bit_for_bit():
    v, p, x = kernel()
    rest = x[4:].copy()
    rng = np.random.default_rng(3)
    y, vel, a, b = x[:4]
    step = compiled(physics.axis_step)
    for k, u in enumerate(rng.uniform(-3.0, 3.0, 300)):
        code, t = step(p, x, u, k * T)
        ref = physics.plant_step(p, y, vel, a, b, u, k * T)
        assert (code, t) == ref[:2]
        assert _bits(x[:4]) == _bits(ref[2:])
        y, vel, a, b = ref[2:]
    assert _bits(x[4:]) == _bits(rest)


def test_the_real_kernel_with_neutral_parts_is_the_ideal_one():
    """The flag forced on, every part neutral: the paper's Eqs. (1)-(4) again (the drops
    stay positive, where the signed root equals Eq. (3))."""
    v, p, x = kernel()
    forced = p.copy()
    forced[physics.REAL] = 1.0
    x_ideal = x.copy()
    commands = 2.0 * np.sin(np.arange(400) * 0.02)
    got = run(forced, x, commands, record=(Y, V, P1, P2))
    ref = run(p, x_ideal, commands, record=(Y, V, P1, P2))
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)


# -- 1. the servo valve -----------------------------------------------------------------------

@pytest.mark.parametrize("zeta, ratio", [(0.7, 1.0), (0.3, 1.0), (0.7, 0.5)])
def test_spool_frequency_response_is_the_second_order_one(zeta, ratio):
    """The spool driven by a sine at ``ratio * f_n`` (held over each sample at its midpoint
    value, which leaves the fundamental without the hold's delay): the steady gain and phase
    fitted to the simulated spool equal ``1 / (1 - r^2 + 2 j zeta r)`` within 2 % (at f_n:
    1 / (2 zeta), -90 deg)."""
    dt, fn = 2e-5, 150.0
    v, p, x = kernel(sample_time=dt, integrator_substeps=1, valve__natural_frequency=fn,
                     valve__damping_ratio=zeta)
    w = 2.0 * math.pi * fn * ratio
    n = 10000
    t = (np.arange(n) + 1) * dt
    spool = run(p, x, np.sin(w * (np.arange(n) + 0.5) * dt), dt, record=(XS,))[:, 0]
    steady = t > 0.1 + 1e-12  # 15 whole periods at 150 Hz after 66 time constants
    basis = np.column_stack([np.sin(w * t[steady]), np.cos(w * t[steady])])
    a, b = np.linalg.lstsq(basis, spool[steady], rcond=None)[0]
    expected = 1.0 / (1.0 - ratio ** 2 + 2j * zeta * ratio)
    assert math.hypot(a, b) == pytest.approx(abs(expected), rel=0.02)
    assert math.atan2(b, a) == pytest.approx(np.angle(expected), rel=0.02)
    assert math.hypot(a, b) == pytest.approx(abs(expected), rel=1e-4)  # what it achieves


def test_spool_travel_and_rate_limits():
    v, p, x = kernel(valve__natural_frequency=100.0, valve__damping_ratio=0.2,
                     valve__position_limit=4.0, valve__rate_limit=3000.0,
                     integrator_substeps=4)
    out = run(p, x, [20.0] * 40 + [-20.0] * 40, record=(XS, VS))
    assert out[:, 0].max() == 4.0 and out[:, 0].min() == -4.0  # held at the travel limit
    assert np.abs(out[:, 1]).max() <= 3000.0
    rise = np.diff(out[:, 0]) / T
    assert np.abs(rise).max() <= 3000.0 * (1 + 1e-12)
    assert np.abs(rise).max() > 0.99 * 3000.0  # the rate limit is reached


def test_overlap_and_underlap_flows():
    """valve_flows against the four metering edges written out here."""
    kq, Ps, Pr, a, b = 7.937e-8, 10e6, 0.1e6, 6e6, 4e6
    _, dead, _ = kernel(valve__overlap=0.5)
    assert physics.valve_flows(dead, 0.4, a, b, Ps) == (0.0, 0.0, 0.0)
    q1, q2, qs = physics.valve_flows(dead, 1.0, a, b, Ps)
    assert q1 == pytest.approx(kq * 0.5 * math.sqrt(Ps - a), rel=1e-14)
    assert q2 == pytest.approx(kq * 0.5 * math.sqrt(b - Pr), rel=1e-14)
    assert qs == pytest.approx(q1, rel=1e-14)
    _, under, _ = kernel(valve__overlap=-0.2)
    q1, q2, qs = physics.valve_flows(under, 0.0, a, b, Ps)
    assert q1 == pytest.approx(kq * 0.2 * (math.sqrt(Ps - a) - math.sqrt(a - Pr)), rel=1e-12)
    assert q2 == pytest.approx(kq * 0.2 * (math.sqrt(b - Pr) - math.sqrt(Ps - b)), rel=1e-12)
    assert qs == pytest.approx(kq * 0.2 * (math.sqrt(Ps - a) + math.sqrt(Ps - b)), rel=1e-12)
    _, ideal, _ = kernel(valve__natural_frequency=100.0)  # critical centre: Eq. (3)
    q1, q2, _ = physics.valve_flows(ideal, -2.0, a, b, Ps)
    assert q1 == pytest.approx(kq * -2.0 * math.sqrt(a - Pr), rel=1e-14)
    assert q2 == pytest.approx(kq * -2.0 * math.sqrt(Ps - b), rel=1e-14)


# -- 2. end stops ---------------------------------------------------------------------------

def _rebound(m: float, k: float, c: float, v0: float) -> float:
    """Exit speed of a mass hitting a spring-damper at v0 that separates when the force
    ``k d + c d'`` falls to 0 (closed form of the under-damped impact; bisection)."""
    if c == 0.0:
        return v0
    wn, zeta = math.sqrt(k / m), c / (2.0 * math.sqrt(k * m))
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    d = lambda t: v0 / wd * math.exp(-zeta * wn * t) * math.sin(wd * t)  # noqa: E731
    dd = lambda t: v0 * math.exp(-zeta * wn * t) * (math.cos(wd * t)  # noqa: E731
                                                     - zeta * wn / wd * math.sin(wd * t))
    lo, hi = math.pi / (2.0 * wd), math.pi / wd
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if k * d(mid) + c * dd(mid) > 0.0 else (lo, mid)
    return -dd(lo)


@pytest.mark.parametrize("damping", [0.0, 2.19e4, 5e4])
def test_end_stop_rebound_and_no_energy_created(damping):
    """A piston at 0.3 m/s into the lower stop, nothing else acting (no friction, load,
    valve; an oil of 1 kPa bulk modulus): it comes back at the closed-form rebound speed of the
    spring-damper (within 0.5 % at the default substeps, which the kernel cuts finer near a
    stop), never faster than it came (no energy created); the reported contact force is
    k d - c v at the sample instant."""
    v, p, x = kernel(True, bulk_modulus=1e3, initial_pressures="parameters",
                     initial_pressure_1=1e5, initial_pressure_2=1e5, initial_position=-0.0415,
                     initial_velocity=-0.3, end_stop__stiffness=1e8,
                     end_stop__damping=damping)
    stop = (v["end_stop.dead_volume"] - v["chamber1_volume"]) / v["piston_area"]
    assert stop == pytest.approx(-0.041778, abs=1e-6)
    out = run(p, x, [0.0] * 40, record=(Y, V, FC))
    inside = out[:, 0] < stop
    assert inside.any() and out[-1, 0] > stop
    k_d = 1e8 * (stop - out[inside, 0]) - damping * out[inside, 1]
    np.testing.assert_allclose(out[inside, 2], np.maximum(k_d, 0.0), rtol=1e-12)
    assert np.all(out[~inside, 2] == 0.0)
    exit_speed = out[-1, 1]
    assert exit_speed == pytest.approx(_rebound(30.0, 1e8, damping, 0.3), rel=0.005)
    assert 0.5 * 30.0 * exit_speed ** 2 <= 0.5 * 30.0 * 0.3 ** 2 * (1 + 1e-9)


def test_end_stop_off_is_the_fault_on_is_the_contact():
    """The valve open at -5 V drives the piston down (no guard: ``advance``): off, the plant
    faults at minimum_chamber_volume; on, the piston rests on the stop, whose force then
    balances the chambers and the load, A (P2 - P1) - f."""
    plant = HydraulicPlant(values())
    with pytest.raises(Exception, match="end-stop: chamber 1"):
        for _ in range(400):
            plant.advance(-5.0)
    plant = HydraulicPlant(values(end_stop__stiffness=1e8))
    for _ in range(2000):
        plant.advance(-5.0)
    x, f = plant.axis_state, plant.profile_values(plant.t)["load_force"]
    assert plant.fault is None and x[Y] < -0.0417 and abs(x[V]) < 1e-4
    assert x[FC] == pytest.approx(DEFAULT["piston_area"] * (x[P2] - x[P1]) - f, rel=0.01)


# -- 3. supply ------------------------------------------------------------------------------

def test_supply_mass_balance_sag_and_recovery():
    """Pump flow in = valve flow out + relief flow + the oil stored (line compressibility
    V_l dP/beta, accumulator V_a [(p0/P_0)^(1/n) - (p0/P)^(1/n)] by the gas law), to 1e-9 of
    the pumped volume; the supply sags under a demand above the pump's flow and recovers to
    P_cr + Q_p / K_r."""
    qp, va, p0, n = 1e-4, 5e-4, 6e6, 1.4
    v, p, x = kernel(supply__pump_flow=qp, supply__accumulator_volume=va,
                     supply__accumulator_precharge=p0, supply__polytropic_exponent=n)
    k = np.arange(4000)
    commands = np.where(k < 2000, 1.5 * np.sin(2 * math.pi * 5.0 * k * T), 0.0)
    ps = run(p, x, commands, record=(PS,))[:, 0]
    assert ps[:2000].min() < 8.5e6  # sags under the valve's draw
    assert ps[-1] == pytest.approx(9.5e6 + qp / 1e-9, rel=2e-3)  # recovered: P_cr + Q_p/K_r
    beta, ps0 = v["bulk_modulus"], v["supply_pressure"]
    stored = (v["supply.line_volume"] * (x[PS] - ps0) / beta
              + va * ((p0 / ps0) ** (1 / n) - (p0 / x[PS]) ** (1 / n)))
    assert x[QP] == pytest.approx(qp * 4000 * T, rel=1e-12) and x[QR] > 0.0
    assert abs(x[QP] - x[QR] - x[QS] - stored) < 1e-9 * x[QP]


# -- 4. cavitation and air ------------------------------------------------------------------

@pytest.mark.parametrize("cavitation", [False, True])
def test_cavitation_floor_and_the_oil_kept(cavitation):
    """Chamber 1 stretched by the piston (valve closed, no leakage): without the part its
    pressure goes negative (the paper's oil in tension), with it the pressure never falls below
    the vapour pressure and a cavity opens; either way the chamber's oil (V_1 - V_c)
    exp(P_1 / beta) is kept (5e-6)."""
    v, p, x = kernel(True, initial_pressures="parameters", initial_pressure_1=1e6,
                     initial_pressure_2=1e6, initial_velocity=0.3, oil__cavitation=cavitation)
    out = run(p, x, [0.0] * 400, record=(Y, P1, VC1))
    if cavitation:
        assert out[:, 1].min() >= v["oil.vapour_pressure"] and out[:, 2].max() > 1e-7
    else:
        assert out[:, 1].min() < 0.0 and out[:, 2].max() == 0.0
    oil = (v["chamber1_volume"] + v["piston_area"] * out[:, 0] - out[:, 2]) * np.exp(
        out[:, 1] / v["bulk_modulus"])
    start = v["chamber1_volume"] * math.exp(1e6 / v["bulk_modulus"])
    np.testing.assert_allclose(oil, start, rtol=5e-6)


def test_air_oil_bulk_modulus_is_the_mixtures():
    """beta_eff(P) = -V dP/dV of oil (bulk modulus beta) with free air (isothermal, air
    fraction e at 1 atm), by a central difference of the mixture's volume."""
    v, p, _ = kernel(oil__air_fraction=0.01)
    beta, e, atm = v["bulk_modulus"], 0.01, 101325.0

    def volume(P):
        return np.exp(-(P - atm) / beta) + e * atm / P  # oil + air per unit oil at 1 atm

    for P in (2e4, 1e5, 1e6, 1e7):
        dP = 1e-4 * P
        expected = -volume(P) * 2 * dP / (volume(P + dP) - volume(P - dP))
        assert physics.bulk_modulus_at(p, P) == pytest.approx(expected, rel=1e-6)
    assert physics.bulk_modulus_at(p, 1e7) > 0.9 * beta > 10 * physics.bulk_modulus_at(p, 1e5)
    assert physics.bulk_modulus_at(p, 1.0) == physics.bulk_modulus_at(p, 2e3)  # the floor


# -- 5. temperature -------------------------------------------------------------------------

def test_walther_line_and_the_factors():
    nu40, nu100 = 46e-6, 6.8e-6
    assert walther_viscosity(40.0, nu40, nu100) == pytest.approx(nu40, rel=1e-12)
    assert walther_viscosity(100.0, nu40, nu100) == pytest.approx(nu100, rel=1e-12)
    temps = np.array([-10.0, 0.0, 20.0, 60.0, 80.0, 120.0])
    nus = np.array([walther_viscosity(t, nu40, nu100) for t in temps])
    # ASTM D341: straight in (log10 T [K], log10 log10(nu [mm^2/s] + 0.7))
    X = np.log10(np.r_[313.15, 373.15, temps + 273.15])
    W = np.log10(np.log10(np.r_[46.0, 6.8, nus * 1e6] + 0.7))
    residual = W - np.polyval(np.polyfit(X[:2], W[:2], 1), X)
    assert np.abs(residual).max() < 1e-12
    assert np.all(np.diff(nus) < 0) and 100e-6 < nus[2] < 160e-6  # VG 46 at 20 C
    v40, p40, x = kernel()
    v80, p80, _ = kernel(oil__temperature=80.0)
    f = walther_viscosity(80.0, nu40, nu100) / nu40
    i = physics.PLANT_VECTOR.index
    assert p80[i("oil.viscosity_factor")] == pytest.approx(f, rel=1e-14)
    assert p80[i("oil.bulk_modulus_factor")] == 1.0 - 0.004 * 40.0
    assert p40[i("oil.viscosity_factor")] == 1.0 and p40[i("oil.bulk_modulus_factor")] == 1.0
    state = x.copy()
    state[V], state[P1], state[P2] = 0.02, 6e6, 4e6
    hot = physics.axis_rates(p80, 0.0, state, 0.0)
    cold = p40.copy()
    cold[physics.REAL] = 1.0
    ref = physics.axis_rates(cold, 0.0, state, 0.0)
    a1, ct = v40["viscous_friction.offset"], v40["internal_leakage.offset"]
    assert hot[V] - ref[V] == pytest.approx(-a1 * (f - 1.0) * 0.02 / 30.0, rel=1e-6)
    def net(leakage):  # the valve closed: piston and leakage only
        return -v40["piston_area"] * 0.02 - leakage * 2e6

    V1 = v40["chamber1_volume"]
    assert hot[P1] == pytest.approx(0.84 * 700e6 * net(ct / f) / V1, rel=1e-9)
    assert ref[P1] == pytest.approx(700e6 * net(ct) / V1, rel=1e-9)


# -- 6. sensors -----------------------------------------------------------------------------

def test_sensor_delay_is_the_true_state_d_samples_earlier():
    plant = HydraulicPlant(values(sensor__delay=3))
    states, measured = [plant.state], [plant.measured()]
    for k in range(60):
        plant.step(2.0 * math.sin(0.05 * k))
        states.append(plant.state)
        measured.append(plant.measured())
    for k, m in enumerate(measured):
        assert m == states[max(0, k - 3)]


def test_sensor_bandwidth_is_the_first_order_lag():
    """The filter's response to a ramp from rest is the continuous t - tau (1 - exp(-t/tau))
    at every sample (it is exact for signals linear between samples); a sine at f_c comes out
    with gain 1/sqrt(2) and phase -45 deg (within 0.3 %)."""
    fc = 50.0
    sv = sensors.pack(dict(values(sensor__bandwidth=fc)))
    tau = 1.0 / (2 * math.pi * fc)
    ss = sensors.new_lag_state(sv)
    sense = compiled(sensors.sense)
    for k in range(200):
        t = k * T
        y_m = sense(sv, ss, k, t, 0.0, 0.0, 0.0)[0]
        assert y_m == pytest.approx(t - tau * (1 - math.exp(-t / tau)), rel=1e-9, abs=1e-15)
    ss = sensors.new_lag_state(sv)
    w = 2 * math.pi * fc
    t = np.arange(4000) * T
    out = np.array([sense(sv, ss, k, 0.0, math.sin(w * tk), 0.0, 0.0)[1]
                    for k, tk in enumerate(t)])
    steady = t > 0.1
    basis = np.column_stack([np.sin(w * t[steady]), np.cos(w * t[steady])])
    a, b = np.linalg.lstsq(basis, out[steady], rcond=None)[0]
    assert math.hypot(a, b) == pytest.approx(1 / math.sqrt(2), rel=3e-3)
    assert math.degrees(math.atan2(b, a)) == pytest.approx(-45.0, rel=3e-3)


def test_sense_without_lag_is_measure_bit_for_bit():
    sv = sensors.pack(dict(values(sensor__position_noise_std=1e-6, sensor__seed=7,
                                  sensor__pressure_resolution=1e3)))
    ss = sensors.new_lag_state(sv)
    for k in range(20):
        state = (0.001 * k, 0.01, 5e6 + k, 4e6 - k)
        assert _bits(sensors.sense(sv, ss, k, *state)) == _bits(sensors.measure(sv, k, *state))


# -- bad input ------------------------------------------------------------------------------

@pytest.mark.parametrize("changes, text", [
    ({"valve.natural_frequency": -5.0}, "'valve.natural_frequency' = -5.0 Hz must be > 0"),
    ({"valve.natural_frequency": 150.0, "valve.damping_ratio": 0.0},
     "'valve.damping_ratio' = 0.0 must be > 0"),
    ({"valve.natural_frequency": 150.0, "valve.damping_ratio": -0.5},
     "'valve.damping_ratio' = -0.5 must be > 0"),
    ({"end_stop.stiffness": 1e8, "end_stop.dead_volume": 1e-7},
     "'end_stop.dead_volume' = 1e-07 m^3 must exceed minimum_chamber_volume"),
])
def test_inconsistent_parts_are_refused(changes, text):
    with pytest.raises(ParamError, match="inconsistent parameters") as info:
        HydraulicPlant(dict(DEFAULT, **changes))
    assert text in str(info.value)


@pytest.mark.parametrize("changes, need", [
    ({"valve.natural_frequency": 2000.0}, 13),   # 2 pi 2000 Hz * 0.5 ms / 0.5 = 12.6
    ({"valve.natural_frequency": 300.0, "valve.damping_ratio": 3.0}, 11),  # the fast real pole
    ({"end_stop.stiffness": 1e9}, 6),            # sqrt(1e9 / 30 kg) = 5774 rad/s
    ({"supply.pump_flow": 5e-4, "supply.line_volume": 1e-4}, 7),  # K_r beta / V_l = 7000 1/s
])
def test_a_part_too_fast_for_the_substeps_says_the_limit_and_the_substeps(changes, need):
    with pytest.raises(ParamError) as info:
        HydraulicPlant(dict(DEFAULT, **changes))
    text = str(info.value)
    assert text.startswith("inconsistent parameters") and "too fast for the integrator" in text
    assert "> 0.5" in text and f"integrator_substeps >= {need}" in text
    HydraulicPlant(dict(DEFAULT, integrator_substeps=need, **changes))  # the advice works


# -- the kernel's own subdivision, and one implementation on every path -----------------------

def test_a_drained_dead_volume_at_the_stop_is_resolved():
    """Resting on the lower stop with the valve open at -5 V, chamber 1 (2 cm^3 of dead
    volume) drains to tank through the valve: a rate of ~1e5 1/s that the kernel resolves by
    cutting its substeps, so the rest state is the same at 2 and 32 substeps: still, chamber
    1 near the return pressure, the stop holding the chambers' force and the load."""
    rest = []
    for substeps in (2, 32):
        plant = HydraulicPlant(values(end_stop__stiffness=1e8, integrator_substeps=substeps))
        for _ in range(1000):
            plant.advance(-5.0)
        rest.append(plant.axis_state)
        assert physics.stiffest_rate(plant.vector, plant.axis_state, -5.0) > 1e5
    a, b = rest
    assert abs(a[V]) < 1e-6 and abs(a[Y] - b[Y]) < 1e-9
    assert a[P1] < 0.2e6 and a[P2] == pytest.approx(b[P2], rel=1e-6)
    assert a[FC] == pytest.approx(b[FC], rel=1e-6)


def _real_sets(delay: int) -> list[str]:
    sets = {"valve.natural_frequency": 150.0, "valve.overlap": 0.02, "end_stop.stiffness": 1e8,
            "supply.pump_flow": 5e-4, "supply.accumulator_volume": 5e-4,
            "oil.cavitation": True, "oil.air_fraction": 0.002, "oil.temperature": 50.0,
            "sensor.delay": delay, "sensor.bandwidth": 400.0,
            "sensor.position_resolution": 1e-6, "sensor.seed": 3}
    return [f"hydraulic_plant/{k}={str(v).lower() if isinstance(v, bool) else v}"
            for k, v in sets.items()]


def test_simulator_plant_and_batch_agree_bit_for_bit_with_every_part_on():
    """The compiled loop (simulate) and the batch engine step the same kernel as
    HydraulicPlant: a replay of the recorded commands through the plant gives the recorded
    states bit for bit, the law saw the plant's lagged measurement, and a batch of two lanes
    with different sensor delays gives each lane's single-run metrics."""
    from axis_offline.batch import run_batch
    from axis_offline.simulation import simulate
    from axis_runtime.config import resolve

    configs = [resolve(controller="pid", scenario="step", sets=_real_sets(d)) for d in (1, 3)]
    runs = [simulate(c, 0.3) for c in configs]
    for config, run_ in zip(configs, runs):
        assert run_.ok, run_.status
        plant = HydraulicPlant(PLANT_CORE.select(config.plant))
        y, y_m = [], []
        for u in run_["u"]:
            y.append(plant.state[Y])
            y_m.append(plant.measured()[Y])
            plant.step(float(u))
        assert _bits(y) == _bits(run_["y"])
        assert np.array_equal(np.array(y_m) - run_["r"], run_["z1"])
    for run_, result in zip(runs, run_batch(configs, 0.3)):
        assert result["status"] == "ok"
        assert result["metrics"]["max_abs_z1"] == run_.metrics["max_abs_z1"]
        # a sum, accumulated in another order (as test_batch compares it)
        assert result["metrics"]["rms_z1"] == pytest.approx(run_.metrics["rms_z1"], rel=1e-12)
