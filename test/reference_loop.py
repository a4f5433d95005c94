"""A straightforward closed loop built from the tests' independent implementations.

Plant: ``test_plant_model.ref_rhs`` (numpy, Eqs. 1-3) with plain RK4; law:
``test_control_law.Direct`` (numpy vector form of Eqs. 12-33), ``test_pid.Reference`` or
``test_backstepping.Reference``; reference: the quintic blend
written out here. None of it shares code with the product's cores. Used by
``test_closed_loop.py`` and ``scripts/bench.sh sim`` ("same results as the straightforward
implementation").
"""
import math

import numpy as np

from test_control_law import Direct, backward_euler_filter
from test_plant_model import ref_rhs


def initial_state(p):
    """``[y, v, P1, P2](0)``: with ``initial_pressures = equilibrium`` the pressures that hold
    ``f(0)`` with ``P1 + P2 = Ps + Pr`` (to 1 mPa), else the two parameters."""
    if p["initial_pressures"] == "parameters":
        P1, P2 = p["initial_pressure_1"], p["initial_pressure_2"]
    else:
        f0 = p["load_force.offset"] + p["load_force.amplitude"] * math.sin(p["load_force.phase"])
        half_sum = (p["supply_pressure"] + p["return_pressure"]) / 2
        half_difference = f0 / p["piston_area"] / 2
        P1, P2 = round(half_sum - half_difference, 3), round(half_sum + half_difference, 3)
    return np.array([p["initial_position"], p["initial_velocity"], P1, P2])


def step_reference(t, low=0.0, high=0.02, period=8.0, ramp=1.0, acceleration=False):
    phase = t % period
    rising = phase < period / 2
    x = min(1.0, max(0.0, (phase if rising else phase - period / 2) / ramp))
    s, ds = 10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / ramp
    dds = (60 * x - 180 * x**2 + 120 * x**3) / ramp**2
    if phase >= period / 2 + ramp or (rising and phase >= ramp):
        ds = dds = 0.0
    if not rising:
        s, ds, dds = 1 - s, -ds, -dds
    if acceleration:
        return low + (high - low) * s, (high - low) * ds, (high - low) * dds
    return low + (high - low) * s, (high - low) * ds


def _rk4(plant_params, t, x, u):
    sub = plant_params["integrator_substeps"]
    h = plant_params["sample_time"] / sub
    for j in range(sub):
        tj = t + j * h
        k1 = ref_rhs(plant_params, tj, x, u)
        k2 = ref_rhs(plant_params, tj + h / 2, x + h / 2 * k1, u)
        k3 = ref_rhs(plant_params, tj + h / 2, x + h / 2 * k2, u)
        k4 = ref_rhs(plant_params, tj + h, x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _law_run(plant_params, law_params, samples, command):
    """The loop with ``command(x, r, r', r'') -> u`` (a reference law of the tests)."""
    T = law_params["sample_time"]
    x = initial_state(plant_params)
    ys, us = [], []
    for k in range(samples):
        r, rd, rdd = step_reference(k * T, acceleration=True)
        u = command(x, r, rd, rdd)
        ys.append(x[0])
        us.append(u)
        x = _rk4(plant_params, k * T, x, u)
    return np.array(ys), np.array(us)


def _pid_run(plant_params, law_params, samples):
    from test_pid import Reference

    pid = Reference(law_params)
    return _law_run(plant_params, law_params, samples,
                    lambda x, r, rd, rdd: pid.step(x[0], x[1], r, rd, rdd)[0])


def _backstepping_run(plant_params, law_params, samples):
    from test_backstepping import Reference

    law = Reference(law_params)
    return _law_run(plant_params, law_params, samples,
                    lambda x, r, rd, rdd: law.step(x[0], x[1], x[2], x[3], r, rd, rdd)["u"])


def straightforward_run(plant_params, law_params, samples):
    """Returns arrays (y, u) of ``samples`` samples (AAPPC, AAC, PID or backstepping by
    ``controller_type``)."""
    if law_params["controller_type"] == "pid":
        return _pid_run(plant_params, law_params, samples)
    if law_params["controller_type"] == "backstepping":
        return _backstepping_run(plant_params, law_params, samples)
    direct = Direct(law_params)
    T = law_params["sample_time"]
    x = initial_state(plant_params)
    theta = np.array([law_params[f"theta_hat_initial_{i}"] for i in range(1, 7)])
    low = np.array([law_params[f"theta_min_{i}"] for i in range(1, 7)])
    high = np.array([law_params[f"theta_max_{i}"] for i in range(1, 7)])
    if law_params["load_estimate_start"] == "first_state":  # zero acceleration at sample 0
        zeta3, _, _, H1, _ = direct.model(*x, 1)
        theta[3] = min(max(zeta3 - theta[:3] @ H1[:3], low[3]), high[3])
    a1f = a2f = None
    implicit = law_params["command_filter_discretization"] == "backward_euler"
    eps = np.zeros(2)
    lim = law_params["valve_command_limit"]
    ys, us = [], []
    for k in range(samples):
        t = k * T
        r, rd = step_reference(t)
        if a1f is None:  # alpha_if(0) = alpha_i(0): evaluate once to get alpha_1, alpha_2
            first = direct.evaluate(t, *x, r, rd, 0.0, 0.0, theta, eps)
            a1f = first["alpha1"]
            a2f = direct.evaluate(t, *x, r, rd, a1f, 0.0, theta, eps)["alpha2"]
        elif implicit:  # backward Euler: this sample's alpha_i moves alpha_if first
            h = law_params["h_numerator"] / (t * t + law_params["h_offset"])
            alpha1 = direct.evaluate(t, *x, r, rd, a1f, a2f, theta, eps)["alpha1"]
            a1f = backward_euler_filter(law_params, a1f, alpha1, 1, h)
            alpha2 = direct.evaluate(t, *x, r, rd, a1f, a2f, theta, eps)["alpha2"]
            a2f = backward_euler_filter(law_params, a2f, alpha2, 2, h)
        d = direct.evaluate(t, *x, r, rd, a1f, a2f, theta, eps)
        u = min(lim, max(-lim, d["u"]))
        ys.append(x[0])
        us.append(u)
        theta = np.clip(theta + T * d["theta_dot"], low, high)  # projection
        if not implicit:
            a1f, a2f = a1f + T * d["da1f"], a2f + T * d["da2f"]
        if law_params["filter_error_feedback"] == "previous_sample":
            eps = np.array([d["e1"], d["e2"]])
        x = _rk4(plant_params, t, x, u)
        if not all(map(math.isfinite, x)):
            break
    return np.array(ys), np.array(us)
