"""The control law against a direct, independent evaluation of Eqs. (12)-(33).

The reference implementation below is written from the paper in vector form (numpy) and
shares no code with ``ppc_controller.aappc``. The Lyapunov identities (31) and (34) are checked
with the true dynamics of Eq. (10) for random states.
"""
import math

import numpy as np
import pytest

from ppc_controller.law import ControllerFault, named_diagnostics
from ppc_controller.registry import core_group, make_law

pytestmark = pytest.mark.unit


def _params(**changes):
    group = core_group(changes.get("controller_type", "aappc"))
    p = group.preset("default")
    p.update(changes)
    return group.validate(p)


def _law(p):
    """The AAPPC or AAC law of ``p['controller_type']``."""
    return make_law(p)


class Direct:
    """Eqs. (9), (11)-(16), (19), (23), (24), (29), (30), (33) as printed (vector form)."""

    def __init__(self, p):
        self.p = p
        self.ppc = p["controller_type"] == "aappc"
        self.gamma = np.array([p[f"adaptation_rate_{i}"] for i in range(1, 7)])
        if not self.ppc:  # AAC's own Gamma_44
            self.gamma[3] = p["aac_adaptation_rate_4"]
        if not self.ppc and p["aac_gamma_normalization"] == "final_bounds":
            self.gamma = self.gamma / np.array([p["phi2_final"] ** 2] * 4 + [p["phi3_final"] ** 2] * 2)

    def bounds(self, t):
        p = self.p
        phi = np.array([(p[f"phi{i}_initial"] - p[f"phi{i}_final"]) * np.exp(-p["ppf_decay_rate"] * t)
                        + p[f"phi{i}_final"] for i in (1, 2, 3)])
        dphi = np.array([-p["ppf_decay_rate"] * (p[f"phi{i}_initial"] - p[f"phi{i}_final"])
                         * np.exp(-p["ppf_decay_rate"] * t) for i in (1, 2, 3)])
        if not self.ppc:
            return np.ones(3), np.zeros(3), phi
        return phi, dphi, phi

    def model(self, y, v, p1, p2, u_sign):
        p = self.p
        m, A, beta = p["load_mass"], p["piston_area"], p["bulk_modulus"]
        V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
        zeta3 = A * (p1 - p2) / m
        sg = 1.0 if u_sign >= 0 else 0.0
        S1 = sg * math.sqrt(abs(p["supply_pressure"] - p1)) + (1 - sg) * math.sqrt(abs(p1 - p["return_pressure"]))
        S2 = sg * math.sqrt(abs(p2 - p["return_pressure"])) + (1 - sg) * math.sqrt(abs(p["supply_pressure"] - p2))
        G1 = p["flow_gain"] * A * beta / m * (S1 / V1 + S2 / V2)
        G2 = beta * A ** 2 * (1 / V1 + 1 / V2) * v / m
        G3 = beta * (1 / V1 + 1 / V2) * zeta3
        H1 = np.array([v / m, np.tanh(p["friction_shape_c1"] * v) / m,
                       (np.tanh(p["friction_shape_c2"] * v) - np.tanh(p["friction_shape_c3"] * v)) / m, 1, 0, 0])
        H2 = np.array([0, 0, 0, 0, G3, 1.0])
        return zeta3, G1, G2, H1, H2

    def chi(self, i, value):
        """The transformed error chi_i the equations go on with (as measured here)."""
        return value

    def evaluate(self, t, y, v, p1, p2, r, rd, a1f, a2f, theta, eps_used):
        p = self.p
        P, dP, _ = self.bounds(t)
        h = p["h_numerator"] / (t ** 2 + p["h_offset"])
        wk = np.array([p[f"control_weight_{i}"] * p[f"k{i}"] for i in (1, 2, 3)])
        s = P if p["gain_scaling"] == "z" else np.ones(3)
        zeta3, _, G2, H1, H2 = self.model(y, v, p1, p2, 1)
        x = np.zeros(3)
        b = np.ones(3)
        z = np.zeros(3)

        def transform(i, zi):
            z[i] = zi
            x[i] = self.chi(i, zi / P[i])
            b[i] = 1 - x[i] ** 2 if self.ppc else 1.0

        transform(0, y - r)                                                     # (12), (16)
        alpha1 = rd + x[0] * dP[0] - eps_used[0] - wk[0] * b[0] * x[0] * s[0]   # (19)
        e1 = a1f - alpha1
        g1 = p["filter_robust_gain_1"]
        da1f = -p["filter_gain_1"] * e1 - e1 * g1 ** 2 / (e1 * g1 * np.tanh(e1 / h) + h)  # (13)
        transform(1, v - a1f)
        d2 = p["robust_gain_2"]
        a2s = -x[1] * d2 ** 2 / (x[1] * d2 * np.tanh(x[1] / h) + P[1] * b[1] * h)  # (24)
        alpha2 = (theta @ H1 + da1f + x[1] * dP[1] - eps_used[1] - wk[1] * b[1] * x[1] * s[1]
                  - P[1] ** 2 * x[0] * b[1] / (P[0] * b[0]) + a2s)                # (23)
        e2 = a2f - alpha2
        g2 = p["filter_robust_gain_2"]
        da2f = -p["filter_gain_2"] * e2 - e2 * g2 ** 2 / (e2 * g2 * np.tanh(e2 / h) + h)
        transform(2, zeta3 - a2f)
        d3 = p["robust_gain_3"]
        us = -x[2] * d3 ** 2 / (x[2] * d3 * np.tanh(x[2] / h) + P[2] * b[2] * h)  # (30)
        num = G2 + theta @ H2 + da2f + x[2] * dP[2] - wk[2] * b[2] * x[2] * s[2] + us
        cross = P[2] ** 2 * x[1] * b[2] / (P[1] * b[1])
        _, G1, _, _, _ = self.model(y, v, p1, p2, num - cross)
        u = num / G1 - cross / G1                                                  # (29)
        theta_dot = (-self.gamma * H1 * x[1] / (P[1] * b[1]) - self.gamma * H2 * x[2] / (P[2] * b[2])
                     - p["adaptation_leakage"] * self.gamma * theta * h)            # (33)
        return dict(z=z, x=x, b=b, P=P, dP=dP, s=s, wk=wk, h=h, alpha1=alpha1, alpha2=alpha2,
                    e1=e1, e2=e2, da1f=da1f, da2f=da2f, a2s=a2s, us=us, u=u, theta_dot=theta_dot,
                    zeta3=zeta3, G1=G1, G2=G2, H1=H1, H2=H2)


def _random_case(rng, law, direct, p, consistent=False):
    """A random state well inside the bounds, loaded into ``law``; returns inputs and terms."""
    t = rng.uniform(0.0, 40.0)
    P, dP, phi = direct.bounds(t)
    y = rng.uniform(-0.02, 0.02)
    r = y - rng.uniform(-0.6, 0.6) * phi[0]
    rd = rng.uniform(-0.05, 0.05)
    theta = np.array([rng.uniform(1000, 5000), rng.uniform(0, 200), rng.uniform(0, 200),
                      rng.uniform(-20, 20), rng.uniform(0, 1e-11), rng.uniform(-100, 100)])
    eps_used = rng.uniform(-1e-3, 1e-3, 2) if p["filter_error_feedback"] == "previous_sample" else np.zeros(2)
    # choose v, P1, P2 and the filter states so that |chi_2|, |chi_3| < 0.6
    a1f = rng.uniform(-0.05, 0.05)
    v = a1f + rng.uniform(-0.6, 0.6) * phi[1]
    if consistent:  # alpha_1f = alpha_1 + eps_1 exactly, as the continuous-time proof assumes
        tmp = direct.evaluate(t, y, v, 5e6, 5e6, r, rd, 0.0, 0.0, theta, eps_used)
        a1f = tmp["alpha1"] + eps_used[0]
        v = a1f + rng.uniform(-0.6, 0.6) * phi[1]
    a2f = rng.uniform(-50, 50)
    tmp = direct.evaluate(t, y, v, 5e6, 5e6, r, rd, a1f, a2f, theta, eps_used)
    if consistent:
        a2f = tmp["alpha2"] + eps_used[1]
    m, A = p["load_mass"], p["piston_area"]
    zeta3 = a2f + rng.uniform(-0.6, 0.6) * phi[2]
    mid = 5.05e6
    p1 = mid + 0.5 * zeta3 * m / A
    p2 = mid - 0.5 * zeta3 * m / A
    st = law.state
    st.theta_hat = list(theta)
    st.alpha1f, st.alpha2f = a1f, a2f
    st.eps1_prev, st.eps2_prev = eps_used
    st.started = True
    terms = direct.evaluate(t, y, v, p1, p2, r, rd, a1f, a2f, theta, eps_used)
    return (t, y, v, p1, p2, r, rd), terms, theta


#: distinct Gamma_44 of AAPPC and AAC (each law must use its own)
CASES = [dict(controller_type=c, gain_scaling=g, filter_error_feedback=f,
              command_filter_discretization="forward_euler",
              adaptation_rate_4=2400.0, aac_adaptation_rate_4=900.0)
         for c in ("aappc", "aac") for g in ("z", "chi") for f in ("none", "previous_sample")]


@pytest.mark.parametrize("changes", CASES, ids=lambda c: "-".join(v for v in c.values() if isinstance(v, str)))
def test_law_matches_direct_evaluation(changes):
    rng = np.random.default_rng(7)
    p = _params(valve_command_limit=1000.0, **changes)
    direct = Direct(p)
    for _ in range(200):
        law = _law(p)
        inputs, d, theta = _random_case(rng, law, direct, p)
        a1f, a2f = law.state.alpha1f, law.state.alpha2f
        u = law.compute(*inputs, 0.0)
        diag = named_diagnostics(law)
        assert diag["u_unsaturated"] == pytest.approx(d["u"], rel=1e-9, abs=1e-12)
        assert u == min(1000.0, max(-1000.0, diag["u_unsaturated"]))
        for i in range(3):
            assert diag[f"z{i + 1}"] == pytest.approx(d["z"][i], rel=1e-12, abs=1e-15)
        assert diag["alpha1"] == pytest.approx(d["alpha1"], rel=1e-10, abs=1e-12)
        assert diag["alpha2"] == pytest.approx(d["alpha2"], rel=1e-9, abs=1e-9)
        T = p["sample_time"]
        low = [p[f"theta_min_{i}"] for i in range(1, 7)]
        high = [p[f"theta_max_{i}"] for i in range(1, 7)]
        np.testing.assert_allclose(law.state.theta_hat, np.clip(theta + T * d["theta_dot"], low, high),
                                   rtol=1e-10, atol=1e-25)
        assert law.state.alpha1f == pytest.approx(a1f + T * d["da1f"], rel=1e-12, abs=1e-15)
        assert law.state.alpha2f == pytest.approx(a2f + T * d["da2f"], rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("changes", [c for c in CASES if c["filter_error_feedback"] == "previous_sample"],
                         ids=lambda c: "-".join(v for v in c.values() if isinstance(v, str)))
def test_lyapunov_identities_31_and_34(changes):
    """dL3/dt along the true dynamics (10) equals the right-hand sides of (31) and (34)."""
    rng = np.random.default_rng(11)
    p = _params(valve_command_limit=1000.0, adaptation_rate_5=1e-24, **changes)
    direct = Direct(p)
    gamma = direct.gamma
    for _ in range(200):
        law = _law(p)
        (t, y, v, p1, p2, r, rd), d, theta_hat = _random_case(rng, law, direct, p, consistent=True)
        u = law.compute(t, y, v, p1, p2, r, rd, 0.0)
        theta = np.array([rng.uniform(1000, 5000), rng.uniform(0, 200), rng.uniform(0, 200),
                          rng.uniform(-20, 20), rng.uniform(0, 1e-11), rng.uniform(-100, 100)])
        theta_max = theta + rng.uniform(0, 1, 6) * np.abs(theta)
        # true dynamics, Eq. (10)
        v_dot = d["zeta3"] - theta @ d["H1"]
        zeta3_dot = d["G1"] * u - d["G2"] - theta @ d["H2"]
        z_dot = np.array([v - rd, v_dot - d["da1f"], zeta3_dot - d["da2f"]])
        x, b, P, dP = d["x"], d["b"], d["P"], d["dP"]
        x_dot = (z_dot - x * dP) / P
        barrier = x * x_dot / b if law.ENFORCES_BOUNDS else d["z"] * z_dot  # barrier or quadratic Lyapunov terms
        theta_dot = d["theta_dot"]
        lhs = barrier.sum() - (theta_max - theta_hat) @ (theta_dot / gamma)
        rhs31 = (-(d["wk"] * x ** 2 * d["s"] / P).sum()
                 + x[1] * (d["a2s"] + (theta_hat - theta) @ d["H1"]) / (P[1] * b[1])
                 + x[2] * (d["us"] + (theta_hat - theta) @ d["H2"]) / (P[2] * b[2])
                 - (theta_max - theta_hat) @ (theta_dot / gamma))
        eps_theta = theta - theta_max
        rhs34 = (-(d["wk"] * x ** 2 * d["s"] / P).sum()
                 + x[1] * (d["a2s"] - eps_theta @ d["H1"]) / (P[1] * b[1])
                 + x[2] * (d["us"] - eps_theta @ d["H2"]) / (P[2] * b[2])
                 + p["adaptation_leakage"] * (theta_max - theta_hat) @ theta_hat * d["h"])
        scale = np.abs(barrier).sum() + abs(rhs31) + 1e-300
        assert abs(lhs - rhs31) <= 1e-9 * scale
        assert abs(lhs - rhs34) <= 1e-7 * (scale + abs(rhs34))


def test_bound_violation_is_a_fault_with_time_and_index():
    p = _params()
    law = _law(p)
    with pytest.raises(ControllerFault) as info:
        law.compute(0.25, 0.0, 0.0, 5e6, 5e6, 1.0e-3, 0.0, 0.0)  # z1 = -1 mm > Phi_1(0.25)
    assert info.value.index == 1 and info.value.time == 0.25 and info.value.code == 1.0
    assert "chi_1" in str(info.value) and "t=0.250000" in str(info.value)


def test_non_finite_input_is_a_fault_not_a_nan_command():
    law = _law(_params())
    with pytest.raises(ControllerFault) as info:
        law.compute(0.0, float("nan"), 0.0, 5e6, 5e6, 0.0, 0.0, 0.0)
    assert info.value.code == 2.0
    law = _law(_params(controller_type="aac"))
    with pytest.raises(ControllerFault):
        law.compute(0.0, 0.0, float("inf"), 5e6, 5e6, 0.0, 0.0, 0.0)


def test_aac_does_not_fault_outside_the_bounds_but_reports_chi():
    law = _law(_params(controller_type="aac"))
    law.compute(0.0, 0.0, 0.0, 5e6, 5e6, 2e-3, 0.0, 0.0)
    chi1, phi1 = named_diagnostics(law)["chi1"], named_diagnostics(law)["Phi1"]
    assert chi1 == pytest.approx(-2e-3 / phi1)
    assert abs(chi1) > 1


def test_saturation_limits_the_applied_command_only():
    law = _law(_params(valve_command_limit=0.01, controller_type="aac"))
    u = law.compute(0.0, 0.0, 0.0, 5e6, 5e6, 1e-4, 0.0, 0.0)
    assert u == pytest.approx(0.01 * math.copysign(1, law.diagnostics[1]))
    assert abs(law.diagnostics[1]) > 0.01


def _filter_robust(eps, gain, h):
    return -eps * gain ** 2 / (eps * gain * np.tanh(eps / h) + h)


def backward_euler_filter(p, previous, alpha, i, h):
    """Backward-Euler step of filter (13) i, its robust term at the previous filter state."""
    T, w = p["sample_time"], p[f"filter_gain_{i}"]
    robust = _filter_robust(previous - alpha, p[f"filter_robust_gain_{i}"], h)
    return (previous + T * (w * alpha + robust)) / (1 + T * w)


@pytest.mark.parametrize("controller_type", ["aappc", "aac"])
def test_backward_euler_filters_use_this_samples_alpha(controller_type):
    """command_filter_discretization = backward_euler: alpha_if of this sample is
    (alpha_if + T (omega_i alpha_i + robust(alpha_if - alpha_i))) / (1 + T omega_i) with this
    sample's alpha_i (the robust term at the previous filter state), the law then runs on it
    (z_2 = v - alpha_1f, z_3 = zeta_3 - alpha_2f, alpha_if' = -omega_i eps_i + robust) and
    keeps it: no forward step after the sample."""
    rng = np.random.default_rng(11)
    p = _params(controller_type=controller_type, valve_command_limit=1000.0,
                command_filter_discretization="backward_euler", filter_gain_2=40000.0)
    direct = Direct(p)
    checked = 0
    for _ in range(300):
        law = _law(p)
        inputs, _, theta = _random_case(rng, law, direct, p)
        t = inputs[0]
        h = p["h_numerator"] / (t ** 2 + p["h_offset"])
        a1f, a2f = law.state.alpha1f, law.state.alpha2f
        eps0 = np.zeros(2)

        alpha1 = direct.evaluate(*inputs, a1f, a2f, theta, eps0)["alpha1"]  # no a1f in it
        new1 = backward_euler_filter(p, a1f, alpha1, 1, h)
        alpha2 = direct.evaluate(*inputs, new1, a2f, theta, eps0)["alpha2"]  # no a2f in it
        new2 = backward_euler_filter(p, a2f, alpha2, 2, h)
        d = direct.evaluate(*inputs, new1, new2, theta, eps0)
        if controller_type == "aappc" and not (np.abs(d["x"]) < 1).all():
            with pytest.raises(ControllerFault):  # the new filter states leave a bound
                law.compute(*inputs, 0.0)
            continue
        law.compute(*inputs, 0.0)
        checked += 1
        diag = named_diagnostics(law)
        assert diag["alpha1f"] == pytest.approx(new1, rel=1e-12, abs=1e-15)
        assert diag["alpha2f"] == pytest.approx(new2, rel=1e-10, abs=1e-12)
        assert law.state.alpha1f == diag["alpha1f"] and law.state.alpha2f == diag["alpha2f"]
        assert diag["u_unsaturated"] == pytest.approx(d["u"], rel=1e-9, abs=1e-12)
        for i in range(3):
            assert diag[f"z{i + 1}"] == pytest.approx(d["z"][i], rel=1e-12, abs=1e-15)
    assert checked >= 50
