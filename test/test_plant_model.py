"""Tests of the plant core ``hydraulic_plant.model`` (Eqs. 1-4, RK4, end-stops, theta).

The reference right-hand side below is written again from the paper's equations with numpy, on
purpose without using ``model.py``'s code, and integrated with an equally plain RK4.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulic_plant.model import HydraulicPlant, PlantFault, Profile
from axis_common.physics_params import PROFILES
from hydraulic_plant.parameters import PLANT_CORE
from axis_common.paramspec import ParamError

pytestmark = pytest.mark.unit

DEFAULT = PLANT_CORE.preset("default")


def make_params(**changes):
    params = dict(DEFAULT)
    params.update({k.replace("__", "."): v for k, v in changes.items()})
    return params


# -- independent reference ------------------------------------------------------------------

def ref_profile(p, name, t):
    """offset + amplitude sin(omega t + phase) (Section 4)."""
    return p[f"{name}.offset"] + p[f"{name}.amplitude"] * np.sin(
        p[f"{name}.angular_frequency"] * t + p[f"{name}.phase"])


def sg(x):
    """Eq. (4)."""
    return 1.0 if x >= 0 else 0.0


def ref_rhs(p, t, x, u):
    """Eqs. (1)-(3) as printed, state x = [y, v, P1, P2] (numpy vector)."""
    y, v, P1, P2 = x
    m, A = p["load_mass"], p["piston_area"]
    Ps, Pr, kq, beta = p["supply_pressure"], p["return_pressure"], p["flow_gain"], p["bulk_modulus"]
    c1, c2, c3 = p["friction_shape_c1"], p["friction_shape_c2"], p["friction_shape_c3"]
    a1 = ref_profile(p, "viscous_friction", t)
    a2 = ref_profile(p, "coulomb_friction", t)
    a3 = ref_profile(p, "stribeck_friction", t)
    Ct = ref_profile(p, "internal_leakage", t)
    f = ref_profile(p, "load_force", t)
    Delta1 = ref_profile(p, "flow_disturbance_1", t)
    Delta2 = ref_profile(p, "flow_disturbance_2", t)
    V1 = p["chamber1_volume"] + A * y
    V2 = p["chamber2_volume"] - A * y
    q1 = kq * u * (sg(u) * np.sqrt(abs(Ps - P1)) + sg(-u) * np.sqrt(abs(P1 - Pr)))   # Eq. (3)
    q2 = kq * u * (sg(u) * np.sqrt(abs(P2 - Pr)) + sg(-u) * np.sqrt(abs(Ps - P2)))
    acc = (A * (P1 - P2) - a1 * v - a2 * np.tanh(c1 * v)
           - a3 * (np.tanh(c2 * v) - np.tanh(c3 * v)) + f) / m                      # Eq. (1)
    dP1 = beta / V1 * (-A * v - Ct * (P1 - P2) + Delta1 + q1)                       # Eq. (2)
    dP2 = beta / V2 * (A * v - Ct * (P2 - P1) + Delta2 - q2)
    return np.array([v, acc, dP1, dP2])


def ref_simulate(p, inputs, steps_per_sample):
    """Plain RK4, ``steps_per_sample`` equal steps per sample, u held; states at every t_k."""
    T = p["sample_time"]
    x = np.array([p["initial_position"], p["initial_velocity"],
                  p["initial_pressure_1"], p["initial_pressure_2"]], dtype=float)
    out = [x.copy()]
    h = T / steps_per_sample
    for k, u in enumerate(inputs):
        for j in range(steps_per_sample):
            t = k * T + j * h
            k1 = ref_rhs(p, t, x, u)
            k2 = ref_rhs(p, t + h / 2, x + h / 2 * k1, u)
            k3 = ref_rhs(p, t + h / 2, x + h / 2 * k2, u)
            k4 = ref_rhs(p, t + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def fast_simulate(p, inputs):
    plant = HydraulicPlant(p)
    out = [plant.state]
    for u in inputs:
        out.append(plant.step(u))
    return np.array(out)


DURATION = 0.2
T = DEFAULT["sample_time"]
N_SAMPLES = round(DURATION / T)
#: Nontrivial ZOH input with several sign changes (both valve branches of Eq. 3).
INPUTS = [0.05 * math.sin(2 * math.pi * 10 * k * T) + 0.03 * math.sin(2 * math.pi * 37 * k * T + 1.0)
          for k in range(N_SAMPLES)]
#: Error scales: 1 um, 1 mm/s, 1 kPa (far below what the controller tests resolve).
SCALE = np.array([1e-6, 1e-3, 1e3, 1e3])


@pytest.fixture(scope="module")
def reference_trajectory():
    # 64x finer than the default 2 substeps: its RK4 error is ~64^4 = 1.7e7 times smaller.
    return ref_simulate(DEFAULT, INPUTS, 64 * DEFAULT["integrator_substeps"])


def scaled_error(a, b):
    return float(np.max(np.abs(a - b) / SCALE))


# -- (a) integration accuracy ---------------------------------------------------------------

def test_input_changes_sign_and_moves_the_piston(reference_trajectory):
    assert min(INPUTS) < -0.05 and max(INPUTS) > 0.05
    assert np.ptp(reference_trajectory[:, 0]) > 1e-4       # > 0.1 mm of travel
    assert np.ptp(reference_trajectory[:, 2]) > 1e5        # > 0.1 MPa pressure swing


def test_rk4_matches_fine_independent_solution(reference_trajectory):
    fast = fast_simulate(DEFAULT, INPUTS)
    err = np.max(np.abs(fast - reference_trajectory), axis=0)
    # Default 2 substeps (h = 0.25 ms, omega_h h = 0.25) over 0.2 s; measured errors
    # 0.9 nm, 5.6 um/s, 15 Pa. Tolerances about 2x those: tight enough to catch a wrong stage
    # or weight (1 substep is already 100x worse), and physically negligible: 2 nm is 0.2 % of
    # the ~1 um steady tracking error the paper reports, 40 Pa is A * 40 Pa = 0.04 N of force
    # against the 300 N load.
    assert err[0] < 2e-9
    assert err[1] < 1.2e-5
    assert err[2] < 40.0 and err[3] < 40.0


@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_profiles_at_the_stage_instants_equal_their_sines(substeps):
    """The plant turns each profile's phase from t_k to the later stage instants by the
    angle-sum formula instead of a sine there: against the same RK4 with a sine at every stage
    instant (ref_simulate), every profile varying fast, with its own frequency and phase (one
    pair sharing both), the trajectories agree to rounding."""
    changes = {"integrator_substeps": substeps}
    for i, name in enumerate(PROFILES):
        mean = DEFAULT[f"{name}.offset"] or (1e-7 if "disturbance" in name else 50.0)
        changes[f"{name}__offset"] = mean
        changes[f"{name}__amplitude"] = 0.4 * abs(mean)
        changes[f"{name}__angular_frequency"] = 2 * math.pi * (3.0 + 7.3 * i)
        changes[f"{name}__phase"] = 0.3 + 0.9 * i
    changes["stribeck_friction__angular_frequency"] = changes["coulomb_friction__angular_frequency"]
    changes["stribeck_friction__phase"] = changes["coulomb_friction__phase"]
    p = make_params(**changes)
    fast = fast_simulate(p, INPUTS)
    # the plant's initial pressures balance the load force at t = 0: the reference starts there
    p["initial_pressure_1"], p["initial_pressure_2"] = fast[0, 2], fast[0, 3]
    ref = ref_simulate(p, INPUTS, substeps)
    assert scaled_error(fast, ref) < 1e-9  # 1 fm, 1 pm/s, 1 uPa: rounding (measured 5e-12)


def test_rk4_is_fourth_order(reference_trajectory):
    errors = {}
    for substeps in (2, 4, 8, 16):
        fast = fast_simulate(make_params(integrator_substeps=substeps), INPUTS)
        errors[substeps] = scaled_error(fast, reference_trajectory)
    # At 2 substeps (omega_h h = 0.25) RK4 is still pre-asymptotic and halving h gains more
    # than 16 (measured ~27); from 4 substeps on, halving h divides the error by 2^4 = 16.
    assert errors[2] / errors[4] > 14.0, errors
    assert 14.0 < errors[4] / errors[8] < 18.0, errors
    assert 14.0 < errors[8] / errors[16] < 18.0, errors


def test_same_inputs_give_bit_identical_runs():
    a = fast_simulate(DEFAULT, INPUTS[:100])
    b = fast_simulate(DEFAULT, INPUTS[:100])
    assert np.array_equal(a, b)
    plant = HydraulicPlant(DEFAULT)
    for u in INPUTS[:100]:
        plant.step(u)
    plant.reset()
    again = [plant.state] + [plant.step(u) for u in INPUTS[:100]]
    assert np.array_equal(np.array(again), a)


def test_step_equals_rk4_over_public_derivatives():
    """The fast inlined stages equal a plain RK4 over ``derivatives`` at the stage times."""
    params = make_params(integrator_substeps=3)
    plant = HydraulicPlant(params)
    T, S = params["sample_time"], 3
    h = T / S
    x = np.array(plant.state)
    for k, u in enumerate(INPUTS[:50]):
        tk = k * T
        for j in range(S):
            t0, tm, t1 = tk + j * h, tk + (j + 0.5) * h, tk + (j + 1) * h
            k1 = np.array(plant.derivatives(t0, *x, u))
            k2 = np.array(plant.derivatives(tm, *(x + 0.5 * h * k1), u))
            k3 = np.array(plant.derivatives(tm, *(x + 0.5 * h * k2), u))
            k4 = np.array(plant.derivatives(t1, *(x + h * k3), u))
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = np.array(plant.step(u))
        np.testing.assert_allclose(got, x, rtol=1e-13, atol=1e-18)
        assert plant.k == k + 1 and plant.t == (k + 1) * T


# -- (b) equilibrium ------------------------------------------------------------------------

def quiet_params(pressure=4e6):
    changes = {}
    for name in PROFILES:
        changes[f"{name}.offset"] = 0.0
        changes[f"{name}.amplitude"] = 0.0
    changes["initial_pressures"] = "parameters"
    changes["initial_pressure_1"] = pressure
    changes["initial_pressure_2"] = pressure
    return {**DEFAULT, **changes}


def test_rest_without_friction_disturbance_or_leakage_is_exact():
    plant = HydraulicPlant(quiet_params())
    start = plant.state
    for _ in range(2000):
        plant.step(0.0)
    assert plant.state == start
    assert plant.t == 2000 * T


def test_default_equilibrium_pressures_balance_the_load():
    plant = HydraulicPlant(DEFAULT)
    y, v, P1, P2 = plant.state
    dy, dv, dP1, dP2 = plant.derivatives(0.0, y, v, P1, P2, 0.0)
    assert dy == 0.0
    # residual force from the 1 mPa rounding of the declared pressures: |A dP| < 1e-6 N
    assert abs(dv) < 1e-7
    # A (P1 - P2) = -f(0) = -300 N
    assert DEFAULT["piston_area"] * (P1 - P2) == pytest.approx(-300.0, abs=1e-5)
    # pressures move only through Delta_i(0) = 0 and leakage: P' = -beta Ct (P1 - P2) / V
    beta, Ct, V0 = DEFAULT["bulk_modulus"], DEFAULT["internal_leakage.offset"], DEFAULT["chamber1_volume"]
    assert dP1 == pytest.approx(-beta * Ct * (P1 - P2) / V0, rel=1e-12)
    assert dP2 == pytest.approx(+beta * Ct * (P1 - P2) / V0, rel=1e-12)


# -- (c) faults and parameter errors --------------------------------------------------------

@pytest.mark.parametrize("vmin", [1e-7, 2e-6])
@pytest.mark.parametrize("u, chamber, sign", [(5.0, 2, 1.0), (-5.0, 1, -1.0)])
def test_end_stop_raises_plant_fault(u, chamber, sign, vmin):
    """The model's own end stop (the safety guard bypassed: ``advance``, as with the guard's
    limits out of the way)."""
    params = make_params(minimum_chamber_volume=vmin)
    plant = HydraulicPlant(params)
    with pytest.raises(PlantFault) as info:
        for _ in range(100_000):
            plant.advance(u)
    fault = info.value
    text = str(fault)
    assert f"chamber {chamber}" in text and "end-stop" in fault.cause
    assert f"t={fault.time:.9g} s" in text and "y=" in text
    T_s = params["sample_time"]
    assert plant.t < fault.time <= plant.t + T_s             # inside the failing sample
    assert plant.t > 0.005                                   # it did travel first
    # the state stays at the last good sample, finite and short of the limit
    A = params["piston_area"]
    limit = params["chamber1_volume"] / A - vmin / A         # |y| where V reaches vmin
    y = plant.state[0]
    assert all(math.isfinite(x) for x in plant.state)
    assert 0.9 * limit < sign * y < limit
    assert sign * fault.position >= limit * (1 - 1e-12)       # detected at the first crossing
    assert sign * fault.position < limit + 2e-3
    # faulted plant refuses to continue until reset
    with pytest.raises(PlantFault):
        plant.step(0.0)
    plant.reset()
    assert plant.fault is None and plant.k == 0
    plant.step(0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(bad):
    plant = HydraulicPlant(DEFAULT)
    plant.step(0.01)
    before = plant.state
    with pytest.raises(PlantFault) as info:
        plant.step(bad)
    assert "non-finite valve command" in str(info.value)
    assert info.value.time == 1 * T
    assert plant.state == before and plant.k == 1


@pytest.mark.parametrize("changes, name", [
    ({"load_mass": -1.0}, "load_mass"),
    ({"load_mass": 0.0}, "load_mass"),
    ({"initial_position": 0.05}, "initial_position"),
    ({"initial_position": -0.044}, "initial_position"),
    ({"integrator_substeps": 0}, "integrator_substeps"),
    ({"bulk_modulus": math.nan}, "bulk_modulus"),
    ({"flow_gain": "fast"}, "flow_gain"),
])
def test_invalid_params_are_refused_by_name(changes, name):
    with pytest.raises(ParamError, match=name):
        HydraulicPlant({**DEFAULT, **changes})


def test_missing_params_are_refused():
    params = dict(DEFAULT)
    del params["piston_area"]
    with pytest.raises(ParamError, match="piston_area"):
        HydraulicPlant(params)


def test_update_params_keeps_state_and_refuses_read_only():
    plant = HydraulicPlant(DEFAULT)
    for u in INPUTS[:20]:
        plant.step(u)
    state, k = plant.state, plant.k
    plant.update_params({"load_force.offset": 0.0})
    assert plant.state == state and plant.k == k
    assert plant.profile_values(0.0)["load_force"] == 0.0
    with pytest.raises(ParamError, match="sample_time"):
        plant.update_params({"sample_time": 1e-3})
    with pytest.raises(ParamError, match="load_mass"):
        plant.update_params({"load_mass": -3.0})
    assert plant.params["load_mass"] == DEFAULT["load_mass"]


# -- (d) right-hand side against a direct evaluation ----------------------------------------

def test_derivatives_match_equations_at_random_states():
    rng = np.random.default_rng(20250707)
    params = dict(DEFAULT)
    for name in PROFILES:   # random phases so that no profile term vanishes by accident
        params[f"{name}.phase"] = float(rng.uniform(-3, 3))
    plant = HydraulicPlant(params)
    signs = set()
    for _ in range(500):
        t = float(rng.uniform(0, 40))
        x = [float(rng.uniform(-0.04, 0.04)), float(rng.uniform(-0.2, 0.2)),
             float(rng.uniform(0, 1.1e7)), float(rng.uniform(0, 1.1e7))]
        u = float(rng.choice([-1, 1]) * rng.uniform(0, 2))
        signs.add(u > 0)
        got = plant.derivatives(t, *x, u)
        want = ref_rhs(params, t, x, u)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9)
    assert signs == {True, False}


def test_valve_branches_and_zero_input():
    plant = HydraulicPlant(quiet_params())
    P1, P2 = 3e6, 6e6
    A, beta, kq = DEFAULT["piston_area"], DEFAULT["bulk_modulus"], DEFAULT["flow_gain"]
    Ps, Pr = DEFAULT["supply_pressure"], DEFAULT["return_pressure"]
    V0 = DEFAULT["chamber1_volume"]
    _, _, d1, d2 = plant.derivatives(0.0, 0.0, 0.0, P1, P2, 0.5)
    assert d1 == pytest.approx(beta / V0 * kq * 0.5 * math.sqrt(Ps - P1), rel=1e-14)
    assert d2 == pytest.approx(-beta / V0 * kq * 0.5 * math.sqrt(P2 - Pr), rel=1e-14)
    _, _, d1, d2 = plant.derivatives(0.0, 0.0, 0.0, P1, P2, -0.5)
    assert d1 == pytest.approx(-beta / V0 * kq * 0.5 * math.sqrt(P1 - Pr), rel=1e-14)
    assert d2 == pytest.approx(beta / V0 * kq * 0.5 * math.sqrt(Ps - P2), rel=1e-14)
    assert plant.derivatives(0.0, 0.0, 0.0, P1, P2, 0.0)[2:] == (0.0, 0.0)
    # one sample of piston motion changes the volumes as V01 + A y, V02 - A y
    assert plant.chamber_volumes(0.01) == (V0 + A * 0.01, DEFAULT["chamber2_volume"] - A * 0.01)


def test_profile():
    p = Profile(2.0, 3.0, 4.0, 0.5)
    assert p(1.25) == 2.0 + 3.0 * math.sin(4.0 * 1.25 + 0.5)
    q = Profile.from_params(DEFAULT, "load_force")
    assert q(1.0) == pytest.approx(300.0 + 10.0 * math.sin(0.5 * math.pi))


# -- (e) true theta -------------------------------------------------------------------------

def test_true_theta_formula_and_eq10_consistency():
    rng = np.random.default_rng(7)
    p = DEFAULT
    plant = HydraulicPlant(p)
    m, A, beta = p["load_mass"], p["piston_area"], p["bulk_modulus"]
    c1, c2, c3 = p["friction_shape_c1"], p["friction_shape_c2"], p["friction_shape_c3"]
    kq, Ps, Pr = p["flow_gain"], p["supply_pressure"], p["return_pressure"]
    for _ in range(200):
        t = float(rng.uniform(0, 40))
        y, v = float(rng.uniform(-0.03, 0.03)), float(rng.uniform(-0.1, 0.1))
        P1, P2 = float(rng.uniform(1e6, 9e6)), float(rng.uniform(1e6, 9e6))
        u = float(rng.uniform(-1, 1))
        theta = np.array(plant.true_theta(t, y))
        V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
        D1 = ref_profile(p, "load_force", t) / m
        D2 = A * beta / m * (ref_profile(p, "flow_disturbance_1", t) / V1
                             - ref_profile(p, "flow_disturbance_2", t) / V2)
        want = [ref_profile(p, "viscous_friction", t), ref_profile(p, "coulomb_friction", t),
                ref_profile(p, "stribeck_friction", t), -D1,
                ref_profile(p, "internal_leakage", t), -D2]
        np.testing.assert_allclose(theta, want, rtol=1e-12)
        # Eq. (10)/(11): the simulated plant (Eq. 2) satisfies the regression exactly
        _, dv, dP1, dP2 = plant.derivatives(t, y, v, P1, P2, u)
        zeta3 = A * (P1 - P2) / m
        H1 = np.array([v / m, math.tanh(c1 * v) / m, (math.tanh(c2 * v) - math.tanh(c3 * v)) / m,
                       1.0, 0.0, 0.0])
        S1 = math.sqrt(abs(Ps - P1)) if u >= 0 else math.sqrt(abs(P1 - Pr))     # Eq. (7)
        S2 = math.sqrt(abs(P2 - Pr)) if u >= 0 else math.sqrt(abs(Ps - P2))
        G1 = kq * A * beta / m * (S1 / V1 + S2 / V2)                             # Eq. (9)
        G2 = beta * A * A * (1 / V1 + 1 / V2) * v / m
        G3 = beta * (1 / V1 + 1 / V2) * zeta3
        H2 = np.array([0.0, 0.0, 0.0, 0.0, G3, 1.0])
        assert dv == pytest.approx(zeta3 - theta @ H1, rel=1e-9, abs=1e-9)
        dzeta3 = A * (dP1 - dP2) / m
        assert dzeta3 == pytest.approx(G1 * u - G2 - theta @ H2, rel=1e-9, abs=1e-6)


def test_true_theta_sign_of_d2_is_not_the_printed_one():
    """With the paper's Delta2 = -Delta1 the printed D2 vanishes at y = 0; the true one does not."""
    plant = HydraulicPlant(DEFAULT)
    t = 0.5   # sin(pi t) = 1
    theta6 = plant.true_theta(t, 0.0)[5]
    A, beta = DEFAULT["piston_area"], DEFAULT["bulk_modulus"]
    m, V0 = DEFAULT["load_mass"], DEFAULT["chamber1_volume"]
    # -D2 = -(A beta / m)(Delta1 - Delta2)/V0 = -(A beta / m)(-2e-7)/V0
    assert theta6 == pytest.approx(A * beta / m * 2e-7 / V0, rel=1e-12)
    assert theta6 > 100.0


def test_equilibrium_start_holds_the_plants_own_load():
    """``initial_pressures = equilibrium`` (default): an axis whose load and supply differ from
    the nominal ones starts at rest, with P1 + P2 = Ps + Pr and A (P1 - P2) = -f(0)."""
    p = {**DEFAULT, "load_force.offset": 1500.0, "load_force.amplitude": 200.0,
         "load_force.phase": 0.5, "supply_pressure": 9e6}
    plant = HydraulicPlant(p)
    y, v, P1, P2 = plant.state
    f0 = 1500.0 + 200.0 * math.sin(0.5)
    assert P1 + P2 == pytest.approx(9e6 + DEFAULT["return_pressure"], abs=2e-3)
    assert p["piston_area"] * (P1 - P2) == pytest.approx(-f0, abs=1e-5)
    _, dv, _, _ = plant.derivatives(0.0, y, v, P1, P2, 0.0)
    assert abs(dv) < 1e-6  # m/s^2: only the 1 mPa rounding is left
    given = HydraulicPlant({**p, "initial_pressures": "parameters"}).state
    assert given[2:] == (DEFAULT["initial_pressure_1"], DEFAULT["initial_pressure_2"])


def test_equilibrium_start_that_needs_a_negative_pressure_is_refused():
    with pytest.raises(ParamError, match="initial_pressures = equilibrium needs a negative"):
        HydraulicPlant({**DEFAULT, "load_force.offset": 1e4})
    HydraulicPlant({**DEFAULT, "load_force.offset": 1e4, "initial_pressures": "parameters"})


def test_the_real_axis_state_and_live_changes():
    """``axis_state`` carries the real axis (docs/MODEL.md, "The real axis"); structural parts
    are read-only, the others change between steps, a dry run on a copy changes nothing, and a
    sensor bandwidth switched on live starts its filter at the current state."""
    import copy

    from axis_common.physics import AXIS_STATE

    plant = HydraulicPlant(make_params(supply__pump_flow=5e-4))
    x = plant.axis_state
    assert x.shape == (len(AXIS_STATE),) and tuple(x[:4]) == plant.state
    assert x[AXIS_STATE.index("supply_pressure")] == DEFAULT["supply_pressure"]
    for _ in range(20):
        plant.step(1.0)
    for name, value in (("valve.natural_frequency", 100.0), ("supply.pump_flow", 1e-4),
                        ("sensor.delay", 2)):
        with pytest.raises(ParamError, match="read-only"):
            plant.update_params({name: value})
    before = plant.axis_state
    copy.copy(plant).update_params({"sensor.bandwidth": 200.0, "oil.temperature": 60.0})
    assert not plant.lagged and np.array_equal(plant.axis_state, before)
    plant.update_params({"sensor.bandwidth": 200.0, "end_stop.stiffness": 1e8})
    assert plant.lagged and plant.measured() == plant.state
    plant.step(1.0)
    assert plant.measured() != plant.state  # lags behind the moving piston


def test_an_external_load_adds_to_the_load_profile_and_survives_a_parameter_change():
    values = PLANT_CORE.preset("default")
    pushed, moved = HydraulicPlant(values), HydraulicPlant(values)
    pushed.set_external_load(-250.0)
    moved.update_params({"load_force.offset": values["load_force.offset"] - 250.0})
    for k in range(400):
        if k == 200:  # a live change keeps the external load
            pushed.update_params({"bulk_modulus": 7e8})
            moved.update_params({"bulk_modulus": 7e8})
        assert pushed.step(0.2) == moved.step(0.2)
    assert pushed.external_load == -250.0
    plain = HydraulicPlant(values)
    for _ in range(400):
        plain.step(0.2)
    assert plain.state != pushed.state  # the load acted
    for bad in (math.nan, math.inf):
        with pytest.raises(ParamError, match="not finite"):
            pushed.set_external_load(bad)
