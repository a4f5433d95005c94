"""Independent references for the loop's timing and the law's clamp, which were only compared
with their own kernels (the sensors, observer and references: test_independent_signals.py).

Each part is written again here, in plain Python / numpy, from its documented equations
(docs/MODEL.md, docs/CONTROLLER.md, docs/ARCHITECTURE.md and the paper), without calling or
copying the compiled kernels, and compared with the product's path
(``axis_offline.simulation.simulate``, ``Predictor``, the law of ``make_law``):

1. the command delay: the plant steps with the command of sample k - d (0 V first);
2. the delay predictor: the state of t_{k+1} by RK4 of Eqs. (1)-(3) on the nominal model, the
   load force and the valve's flow scale learned on line;
5. ``bound_policy = clamp``: chi_i held at +-(1 - 1e-6) in the law, reported as measured.

The plant's right-hand side and RK4 (``test_plant_model.ref_rhs``, ``reference_loop._rk4``),
the PID (``test_pid.Reference``) and the AAPPC equations (``test_control_law.Direct``) are the
suite's existing independent references (the pattern of test_closed_loop.py). The tolerance of
every comparison is stated where it is made.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import reference_loop
from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.law import ControllerFault, named_diagnostics
from ppc_controller.parameters import CONTROLLER_CORE
from ppc_controller.predictor import Predictor
from ppc_controller.registry import core_group, make_law
from reference_loop import _rk4, initial_state, step_reference
from test_plant_model import ref_rhs
from test_control_law import Direct
from test_pid import Reference as PidReference

from independent_common import assert_within as _assert_within
from independent_common import config as _config, states as _states

pytestmark = pytest.mark.unit

#: the law's nominal model (LAW_INPUTS' physical values, docs/CONTROLLER.md "The interface")
PHYSICAL_NAMES = ("load_mass", "piston_area", "supply_pressure", "return_pressure",
                  "chamber1_volume", "chamber2_volume", "bulk_modulus", "flow_gain",
                  "friction_shape_c1", "friction_shape_c2", "friction_shape_c3")


# ---------------------------------------------------------------------------------------------
# 1. Command delay (docs/MODEL.md, "Between the controller and the valve"): the command
#    computed from the state of sample k is applied from k + d on, 0 V before the first d.
# ---------------------------------------------------------------------------------------------

DELAY_SAMPLES = 400  # 0.2 s: the first part of the step's rise, the PID moving the axis


def _delayed(u: np.ndarray, d: int) -> np.ndarray:
    """The commands the plant applies at samples 0..n-1 under a delay of d samples."""
    return np.concatenate([np.zeros(d), u[:len(u) - d]]) if d else u.copy()


@pytest.fixture(scope="module")
def delay_runs():
    runs = {}
    for d in (0, 1, 2, 3):
        config = _config(sets=[f"hydraulic_plant/command_delay={d}"])
        runs[d] = (config, simulate(config, DELAY_SAMPLES * config.controller["sample_time"]))
    return runs


#: per-sample tolerance of one RK4 sample, numpy against the compiled step (the same RK4, the
#: right-hand side summed in another order): about 10 ulps of each state (y <= 1.2 mm: ulp
#: 2.2e-19 m; v <= 21 mm/s: 3.5e-18 m/s; P <= 5.3 MPa: 9.3e-10 Pa; measured at most 2 ulps).
#: A command one sample off moves the next state by >= 2e-9 m, 1e-5 m/s, 1e3 Pa (asserted:
#: >= 1e6 x the tolerance).
ONE_STEP_ATOL = np.array([1e-17, 1e-16, 1e-8, 1e-8])


@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_each_sample_steps_the_plant_with_the_command_of_sample_k_minus_d(delay_runs, d):
    """Replay every sample of the run with an independent RK4 of Eqs. (1)-(3): from the
    recorded true state x_k with the command the law computed at k - d (0 V for k < d) the
    next recorded state x_{k+1} follows; with k - d +- 1 it does not."""
    config, run = delay_runs[d]
    assert run.ok, run.status
    p = PLANT_CORE.select(config.plant)
    T = p["sample_time"]
    X, u = _states(run), run["u"]
    assert len(u) == DELAY_SAMPLES

    def worst(shift):
        applied = _delayed(u, shift)
        return np.max([np.abs(_rk4(p, k * T, X[k], applied[k]) - X[k + 1])
                       for k in range(len(u) - 1)], axis=0)

    assert np.all(worst(d) <= ONE_STEP_ATOL), worst(d)
    for wrong in (d - 1, d + 1):
        if wrong >= 0:
            assert np.all(worst(wrong) >= 1e6 * ONE_STEP_ATOL), (wrong, worst(wrong))


def _pid_loop_with_fifo(plant_params, law_params, samples, d):
    """reference_loop's straightforward PID loop with the plant's FIFO in between:
    (y, u) with u the commands computed, the plant driven by ``u[k - d]`` (0 V first)."""
    pid = PidReference(law_params)
    T = law_params["sample_time"]
    x = initial_state(plant_params)
    fifo = [0.0] * d
    ys, us = [], []
    for k in range(samples):
        r, rd, rdd = step_reference(k * T, acceleration=True)
        u = pid.step(x[0], x[1], r, rd, rdd)[0]
        ys.append(x[0])
        us.append(u)
        fifo.append(u)
        x = _rk4(plant_params, k * T, x, fifo.pop(0))
    return np.array(ys), np.array(us)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_delayed_closed_loop_equals_a_numpy_loop_with_the_fifo(delay_runs, d):
    """The whole delayed loop (PID, step reference) against the numpy loop with a FIFO."""
    config, run = delay_runs[d]
    y, u = _pid_loop_with_fifo(PLANT_CORE.select(config.plant),
                               CONTROLLER_CORE.select(config.controller), DELAY_SAMPLES, d)
    # different operation order only, over 0.2 s of a stable loop (measured 1.3e-17 m and
    # 1.8e-14 V against 1.2 mm and 79 mV); the run without the delay differs by 2-9 um
    np.testing.assert_allclose(run["y"], y, rtol=0, atol=1e-15)
    np.testing.assert_allclose(run["u"], u, rtol=0, atol=1e-12)
    undelayed = delay_runs[0][1]
    assert np.abs(undelayed["y"] - y).max() > 1e-7


# ---------------------------------------------------------------------------------------------
# 2. The delay predictor (docs/CONTROLLER.md, "The controller's front end", item 2, and "The
#    realtime timing", "The flow scale").
# ---------------------------------------------------------------------------------------------

class PredictorReference:
    """The documented prediction, in numpy.

    The state ``measurement_delay + delay_compensation`` samples on, by RK4 of Eqs. (1)-(3)
    (``reference_loop._rk4`` over ``test_plant_model.ref_rhs``) on the nominal model: the
    law's physical values, the plant defaults' constant Section 4 parts (every sine amplitude
    0), the load force ``f_hat`` (from Table 1's 300 N, ``f_hat += gain m (v_k - v_hat_k) / T``
    with ``v_hat_k`` the velocity the last prediction gave) and ``k_q`` times the flow scale
    ``s``. Two samples predicted: the command before the last, then the last. With
    ``delay_compensation_start = at_rest`` the first state sets ``f_hat`` so that Eq. (1)
    gives it no acceleration: ``f_hat -= m v'`` once (``ref_rhs`` with 0 V).

    The flow scale: per sample and chamber ``f`` = the pressure change the command in flight
    made in the model (prediction minus the prediction with 0 V, brought to scale 1 by
    dividing by the scale it was predicted with) and ``m`` = the measured pressure minus that
    0 V prediction; ``s`` = the least-squares ratio of the sample-to-sample differences
    ``dm`` to ``df``, ``s = N / D`` with ``N = lambda N + dm . df``, ``D = lambda D + df . df``,
    ``lambda = 1 - rate df.df / (df.df + (0.01 P_s)^2)``, the start ``N = D = (0.01 P_s)^2`` (1
    with the weight of one quiet sample), kept within [0.5, 2]."""

    def __init__(self, law):
        self.T, self.m = law["sample_time"], law["load_mass"]
        self.gain = law["delay_compensation_gain"]
        self.at_rest = law["delay_compensation_start"] == "at_rest"
        self.rate = law["delay_compensation_adaptation"]
        self.steps = int(law["delay_compensation"]) + int(law["measurement_delay"])
        model = dict(PLANT_CORE.preset("default"))
        for name in [n for n in model if n.endswith(".amplitude")]:
            model[name] = 0.0
        model.update({name: law[name] for name in PHYSICAL_NAMES})
        model["sample_time"] = self.T
        self.model, self.kq0 = model, law["flow_gain"]
        self.f, self.s = model["load_force.offset"], 1.0
        self.quiet = (0.01 * law["supply_pressure"]) ** 2
        self.num = self.den = self.quiet
        self.u_last = self.u_before = 0.0
        self.v_pred = self.p_pred = self.p_unforced = self.last = None

    def _step(self, x, u):
        p = dict(self.model)
        p["load_force.offset"], p["flow_gain"] = self.f, self.kq0 * self.s
        return _rk4(p, 0.0, x, u)  # every profile is constant: t does not matter

    def predict(self, y, v, p1, p2):
        x = np.array([y, v, p1, p2])
        if self.v_pred is None and self.at_rest:  # the first state, held at rest
            p = dict(self.model)
            p["load_force.offset"], p["flow_gain"] = self.f, self.kq0 * self.s
            self.f -= self.m * ref_rhs(p, 0.0, x, 0.0)[1]
        if self.v_pred is not None:
            self.f += self.gain * self.m * (v - self.v_pred) / self.T
            if self.rate and self.p_unforced is not None:
                self._learn(np.array([p1, p2]))
            else:
                self.last = None
        x1 = self._step(x, self.u_before if self.steps == 2 else self.u_last)
        self.v_pred, self.p_pred = x1[1], x1[2:]
        self.p_unforced = self._step(x, 0.0)[2:] if self.rate else None
        if self.steps == 2:
            x1 = self._step(x1, self.u_last)
        return x1

    def _learn(self, p):
        f = (self.p_pred - self.p_unforced) / self.s
        m = p - self.p_unforced
        last, self.last = self.last, (f, m)
        if last is None:  # the first pair: nothing to difference against
            return
        df, dm = f - last[0], m - last[1]
        ff = df @ df
        lam = 1.0 - self.rate * ff / (ff + self.quiet)
        self.num = lam * self.num + dm @ df
        self.den = lam * self.den + ff
        self.s = min(max(self.num / self.den, 0.5), 2.0)

    def sent(self, u):
        self.u_before, self.u_last = self.u_last, u


#: a plant the nominal model does not know: k_q 1.2 x (9.5e-8 / 7.937e-8), a 600 N load
UNKNOWN_PLANT = ["hydraulic_plant/flow_gain=9.5e-8", "hydraulic_plant/load_force.offset=600.0"]
#: predictions: RK4 of the same model, numpy against compiled (another summation order), with
#: f_hat and s carried over 800 samples: a few ulps of each state (measured: 4e-19 m,
#: 3e-17 m/s, 1.9e-9 Pa). A one-sample error in the command used moves a prediction by
#: 1e3-1e5 Pa; a load force off by 1 N moves v by T/m = 1.7e-5 m/s.
PREDICTION_ATOL = np.array([1e-17, 1e-15, 1e-8, 1e-8])


@pytest.mark.parametrize("compensation,measurement", [(1, 0), (0, 1), (1, 1)])
def test_predictor_predicts_with_the_documented_model_and_learns_as_documented(
        compensation, measurement):
    """Open loop: the plant (k_q and load unknown to the model) driven by an exciting command
    with the timing the predictor assumes (command k acts from k + compensation on, the state
    arrives ``measurement`` samples late); the product's Predictor and the reference get the
    same states and commands and must agree on every prediction, the load force and the scale."""
    config = _config(sets=UNKNOWN_PLANT + [f"ppc_controller/delay_compensation={compensation}",
                                           f"ppc_controller/measurement_delay={measurement}"])
    law = config.controller
    T, n = law["sample_time"], 800
    rng = np.random.default_rng(1)
    u = 0.3 * np.sin(2 * np.pi * 15.0 * T * np.arange(n)) + 0.2 * rng.uniform(-1.0, 1.0, n)
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    states = []
    for k in range(n):
        states.append(plant.state)
        plant.step(u[k - compensation] if k >= compensation else 0.0)
    product, reference = Predictor(law), PredictorReference(law)
    assert product.enabled and product.lead == compensation
    for k in range(n):
        x = states[max(0, k - measurement)]
        predicted = np.array(product.predict(k * T, *x))
        _assert_within(predicted, reference.predict(*x), PREDICTION_ATOL, f"sample {k}")
        learned = product.estimates()
        # carried sums: a few ulps of 600 N and of the scale, against a learned change of
        # 1e2 N and 0.2
        assert learned["load_force"] == pytest.approx(reference.f, rel=1e-13, abs=0)
        assert learned["flow_scale"] == pytest.approx(reference.s, rel=1e-13, abs=0)
        product.sent(float(u[k]))
        reference.sent(float(u[k]))
    # the run exercises what it checks: the scale approaches the plant's 1.197, the load moved
    assert abs(reference.s - 9.5e-8 / 7.937e-8) < 0.01
    assert abs(reference.f - 300.0) > 100.0


def test_predictor_without_adaptation_keeps_the_nominal_valve():
    """Adaptation 0 ("predict with the nominal k_q"): the scale stays exactly 1 while the load
    force is still learned, as the reference does."""
    config = _config(sets=UNKNOWN_PLANT + ["ppc_controller/delay_compensation=1",
                                           "ppc_controller/delay_compensation_adaptation=0.0"])
    law = config.controller
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    product, reference = Predictor(law), PredictorReference(law)
    for k in range(100):
        x = plant.state
        _assert_within(product.predict(k * law["sample_time"], *x), reference.predict(*x),
                       PREDICTION_ATOL, f"sample {k}")
        product.sent(0.1)
        reference.sent(0.1)
        plant.step(0.1 if k else 0.0)
    assert product.estimates()["flow_scale"] == 1.0 == reference.s
    assert product.estimates()["load_force"] == pytest.approx(reference.f, rel=1e-13)


def test_realtime_timing_closed_loop_equals_a_numpy_loop():
    """simulate with command_delay = 1 and delay_compensation = 1 (the realtime timing, in
    lockstep): the PID gets the predicted state and the reference of t_{k+1}; the reference
    loop is the PID, the predictor above, the FIFO and RK4, all in numpy."""
    config = _config(sets=UNKNOWN_PLANT + ["hydraulic_plant/command_delay=1",
                                           "ppc_controller/delay_compensation=1"])
    law = config.controller
    T, n = law["sample_time"], 600
    run = simulate(config, n * T)
    assert run.ok, run.status
    plant_params = PLANT_CORE.select(config.plant)
    pid, predictor = PidReference(CONTROLLER_CORE.select(law)), PredictorReference(law)
    x, in_flight, ys, us = initial_state(plant_params), 0.0, [], []
    for k in range(n):
        predicted = predictor.predict(*x)
        r, rd, rdd = step_reference((k + 1) * T, acceleration=True)
        u = pid.step(predicted[0], predicted[1], r, rd, rdd)[0]
        predictor.sent(u)
        ys.append(x[0])
        us.append(u)
        x, in_flight = _rk4(plant_params, k * T, x, in_flight), u
    # a stable loop over 0.3 s, other operation order (measured 2.4e-18 m, 3.2e-15 V);
    # without the compensation the run differs by 15 um and 22 mV
    np.testing.assert_allclose(run["y"], ys, rtol=0, atol=1e-15)
    np.testing.assert_allclose(run["u"], us, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# 5. bound_policy = clamp (docs/CONTROLLER.md, "A violated bound: bound_policy").
# ---------------------------------------------------------------------------------------------

CHI_CLAMP = 1.0 - 1e-6  # |chi_i| the law goes on with, documented


class ClampedDirect(Direct):
    """test_control_law.Direct (Eqs. 12-33 in vector form) with the documented clamp: a
    transformed error with |chi_i| >= 1 enters every term as +-(1 - 1e-6), b_i = 1 - chi_i^2
    with it; ``clamped`` lists the indices clamped, ``last[t]`` the last evaluation at t."""

    def chi(self, i, value):
        if self.ppc and abs(value) >= 1.0:
            self.clamped.append(i)
            return math.copysign(CHI_CLAMP, value)
        return value

    def evaluate(self, t, y, v, p1, p2, r, rd, a1f, a2f, theta, eps_used):
        self.clamped = []
        out = super().evaluate(t, y, v, p1, p2, r, rd, a1f, a2f, theta, eps_used)
        out["clamped"] = self.clamped
        self.last = getattr(self, "last", {})
        self.last[t] = out  # the evaluation of each instant, the last one kept
        return out


def _clamp_params(policy="clamp"):
    group = core_group("aappc")
    p = group.preset("default")
    p.update(bound_policy=policy, valve_command_limit=1000.0,
             command_filter_discretization="forward_euler")
    return group.validate(p)


#: chi_i wanted, (i = 1, 2, 3): beyond the bound (clamped) and inside it
CLAMP_CASES = {"chi1": (1.5, 0.3, -0.4), "chi1-negative": (-2.0, 0.3, -0.4),
               "chi2": (0.2, -1.3, 0.4), "chi3": (0.2, 0.3, 1.7), "all": (1.2, -3.0, -1.01)}


@pytest.mark.parametrize("chi", CLAMP_CASES.values(), ids=CLAMP_CASES.keys())
def test_clamp_goes_on_with_chi_held_at_the_documented_value(chi):
    """One sample of the law (its state set as in test_control_law) with z_i = chi_i Phi_i:
    the command, the filters and the adaptation are those of the equations with each
    violated chi_i at +-(1 - 1e-6); the diagnostics report the measured chi_i and one more
    clamped sample; the fault policy stops on the same state."""
    p = _clamp_params()
    direct = ClampedDirect(p)
    t = 0.3
    P = direct.bounds(t)[0]
    theta = np.array([3000.0, 90.0, 110.0, -9.0, 2e-12, 20.0])
    a1f, a2f, v = 0.01, 15.0, 0.01 + chi[1] * P[1]
    zeta3 = a2f + chi[2] * P[2]
    m, A = p["load_mass"], p["piston_area"]
    p1, p2 = 5.05e6 + 0.5 * zeta3 * m / A, 5.05e6 - 0.5 * zeta3 * m / A
    r = 0.0
    y = r + chi[0] * P[0]
    expected = direct.evaluate(t, y, v, p1, p2, r, 0.01, a1f, a2f, theta, np.zeros(2))
    assert expected["clamped"] == [i for i in range(3) if abs(chi[i]) >= 1.0]

    def loaded(params):
        law = make_law(params)
        st = law.state
        st.theta_hat = list(theta)
        st.alpha1f, st.alpha2f = a1f, a2f
        st.eps1_prev, st.eps2_prev = 0.0, 0.0
        st.started = True
        return law

    law = loaded(p)
    law.compute(t, y, v, p1, p2, r, 0.01, 0.0)
    diag = named_diagnostics(law)
    # the same equations, other operation order; the clamped b_i = 1 - (1 - 1e-6)^2 are the
    # same double in both, so the terms 1/b_i (5e5) do not amplify a rounding (measured: equal
    # to the bit); rel 1e-12 leaves room for the order. A clamp at 1 - 1e-5 instead moves u
    # by a factor, an unclamped chi_i makes b_i < 0 or faults
    assert diag["u_unsaturated"] == pytest.approx(expected["u"], rel=1e-12, abs=0)
    assert diag["alpha1"] == pytest.approx(expected["alpha1"], rel=1e-12, abs=0)
    assert diag["alpha2"] == pytest.approx(expected["alpha2"], rel=1e-12, abs=0)
    for i in range(3):  # reported as measured, z_i / Phi_i, beyond 1 where clamped
        assert diag[f"chi{i + 1}"] == pytest.approx(chi[i], rel=1e-9)
    assert diag["bound_violations"] == 1.0  # one sample, however many chi_i were clamped
    T = p["sample_time"]
    low = [p[f"theta_min_{i}"] for i in range(1, 7)]
    high = [p[f"theta_max_{i}"] for i in range(1, 7)]
    np.testing.assert_allclose(law.state.theta_hat,
                               np.clip(theta + T * expected["theta_dot"], low, high),
                               rtol=1e-12, atol=0)
    assert law.state.alpha1f == pytest.approx(a1f + T * expected["da1f"], rel=1e-12, abs=0)
    assert law.state.alpha2f == pytest.approx(a2f + T * expected["da2f"], rel=1e-12, abs=0)
    # the next sample counts once more
    law.compute(t + T, y, v, p1, p2, r, 0.01, 0.0)
    assert named_diagnostics(law)["bound_violations"] == 2.0
    with pytest.raises(ControllerFault) as info:
        loaded(_clamp_params("fault")).compute(t, y, v, p1, p2, r, 0.01, 0.0)
    assert info.value.index == 1 + next(i for i in range(3) if abs(chi[i]) >= 1.0)


def test_clamped_closed_loop_from_a_start_beyond_the_bound(monkeypatch):
    """simulate from 1.5 mm off (Phi_1(0) = 1.14 mm) with the clamp: it goes on (chi_1 and
    chi_3 clamped from sample 0) until the plant's guard ends it on its velocity limit; up
    to then it is the straightforward loop of test_closed_loop.py with the clamped equations."""
    config = _config("aappc", sets=["ppc_controller/bound_policy=clamp",
                                    "hydraulic_plant/initial_position=0.0015"])
    run = simulate(config, 0.05)
    assert "velocity limit" in run.status
    n = len(run["u"])
    assert n >= 3
    made = []

    def clamped(params):  # the straightforward loop's law, kept to read its u_unsaturated
        made.append(ClampedDirect(params))
        return made[-1]

    monkeypatch.setattr(reference_loop, "Direct", clamped)
    y, u = reference_loop.straightforward_run(PLANT_CORE.select(config.plant),
                                              CONTROLLER_CORE.select(config.controller), n)
    # the last evaluation at t_k is the one whose command the loop applies
    unsaturated = [made[0].last[k * config.controller["sample_time"]]["u"] for k in range(n)]
    # a few samples from the same state, other operation order; the clamped b_i are the same
    # doubles in both (measured: y and u equal to the bit, u_unsaturated to 2e-16 of it); the
    # valve saturates from the second sample, so the unsaturated command (to 9e4 V) is what
    # shows the law there
    np.testing.assert_allclose(run["y"], y, rtol=0, atol=1e-15)
    np.testing.assert_allclose(run["u"], u, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(run["u_unsaturated"], unsaturated, rtol=1e-12, atol=0)
    assert run["chi1"][0] > 1.0 and abs(run["chi3"][0]) > 1.0  # reported as measured
    np.testing.assert_array_equal(run["bound_violations"], np.arange(1, n + 1))
    assert run.metrics["bounds_held"] is False and max(run.metrics["max_abs_chi"]) > 1.0


