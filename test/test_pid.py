"""The PID baseline (ppc_controller.pid) against an independent re-computation, its
feed-forward against the valve equation (3), its anti-windup, and tracking in closed loop."""
import math

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from ppc_controller.law import ControllerFault, named_diagnostics
from ppc_controller.registry import core_group, make_law

pytestmark = pytest.mark.unit

P_MID = 5.05e6  # (P_s + P_r) / 2 of the default model


def _params(**changes):
    group = core_group("pid")
    p = group.preset("default")
    p.update({k.replace("__", "."): v for k, v in changes.items()})
    p["controller_type"] = "pid"
    return group.validate(p)


def _valve_flow(p, u, p1):
    """Chamber-1 flow of Eq. (3) written out from the paper (q_1 for either sign of u)."""
    kq, ps, pr = p["flow_gain"], p["supply_pressure"], p["return_pressure"]
    return kq * u * (math.sqrt(abs(ps - p1)) if u >= 0 else math.sqrt(abs(p1 - pr)))


class Reference:
    """The PID of docs/CONTROLLER.md, written again: state ``i`` [V], one call per sample."""

    def __init__(self, p):
        self.p, self.i = p, 0.0

    def step(self, y, v, r, rd, rdd):
        p = self.p
        A, m, kq = p["piston_area"], p["load_mass"], p["flow_gain"]
        ps, pr = p["supply_pressure"], p["return_pressure"]
        pl = m * rdd / A
        drop = max(0.05 * (ps - pr) / 2, (ps - pr - math.copysign(1.0, rd) * pl) / 2)
        uff = p["pid.feedforward"] * A * rd / (kq * math.sqrt(drop)) if rd else 0.0
        e, ed = r - y, rd - v
        unsat = uff + p["pid.kp"] * e + self.i + p["pid.kd"] * ed
        lim = p["valve_command_limit"]
        u = min(lim, max(-lim, unsat))
        T, tt = p["sample_time"], p["pid.antiwindup_time"]
        i = self.i + T * p["pid.ki"] * e + (1 - math.exp(-T / tt)) * (u - unsat)
        il = p["pid.integral_limit"]
        self.i = min(il, max(-il, i))
        return u, unsat, uff


def test_matches_an_independent_recomputation_with_saturation():
    rng = np.random.default_rng(3)
    p = _params(valve_command_limit=0.05, pid__kp=400.0, pid__ki=8000.0, pid__kd=0.4,
                pid__feedforward=0.9, pid__integral_limit=0.03)
    law, ref = make_law(p), Reference(p)
    saturated = 0
    for k in range(400):
        y, v = rng.uniform(-1e-3, 1e-3), rng.uniform(-0.02, 0.02)
        r, rd, rdd = rng.uniform(-1e-3, 1e-3), rng.choice([0.0, rng.uniform(-0.05, 0.05)]), rng.uniform(-2, 2)
        u = law.compute(k * p["sample_time"], y, v, 5e6, 5e6, r, rd, rdd)
        u_ref, unsat_ref, uff_ref = ref.step(y, v, r, rd, rdd)
        d = named_diagnostics(law)
        assert u == d["u"] == pytest.approx(u_ref, rel=1e-12, abs=1e-15)
        assert d["u_unsaturated"] == pytest.approx(unsat_ref, rel=1e-12, abs=1e-15)
        assert d["u_feedforward"] == pytest.approx(uff_ref, rel=1e-12, abs=1e-15)
        assert d["z1"] == y - r and d["z2"] == v - rd
        assert d["u_unsaturated"] == pytest.approx(d["u_feedforward"] + d["u_p"] + d["u_i"] + d["u_d"],
                                                   rel=1e-12, abs=1e-15)
        assert law.state.integral == pytest.approx(ref.i, rel=1e-10, abs=1e-15)
        saturated += abs(unsat_ref) > 0.05
    assert 20 < saturated < 380  # both regimes were exercised


@pytest.mark.parametrize("r_dot,r_ddot", [(0.03, 0.0), (0.03, 5.0), (-0.02, 5.0), (-0.02, -3.0), (0.01, -8.0)])
def test_feedforward_passes_the_reference_flow_through_the_valve(r_dot, r_ddot):
    """u_ff makes the valve of Eq. (3) pass q = A r' at the operating point P1 + P2 = Ps + Pr
    with the load pressure P_L = m r''/A that the mass needs (nominal model)."""
    p = _params(pid__feedforward=1.0)
    law = make_law(p)
    u_ff = law.feedforward(r_dot, r_ddot)
    pl = p["load_mass"] * r_ddot / p["piston_area"]
    p1 = P_MID + pl / 2
    assert math.copysign(1.0, u_ff) == math.copysign(1.0, r_dot)
    assert _valve_flow(p, u_ff, p1) == pytest.approx(p["piston_area"] * r_dot, rel=1e-12)
    # the second orifice sees the same drop: q_2 = k_q u sqrt|P2 - Pr| (u > 0), sqrt|Ps - P2| (u < 0)
    p2 = P_MID - pl / 2
    s2 = math.sqrt(abs(p2 - p["return_pressure"])) if u_ff >= 0 else math.sqrt(abs(p["supply_pressure"] - p2))
    assert p["flow_gain"] * u_ff * s2 == pytest.approx(p["piston_area"] * r_dot, rel=1e-12)
    # the share parameter scales it, 0 switches it off
    assert make_law(_params(pid__feedforward=0.5)).feedforward(r_dot, r_ddot) == pytest.approx(0.5 * u_ff)
    assert make_law(_params(pid__feedforward=0.0)).feedforward(r_dot, r_ddot) == 0.0
    assert law.feedforward(0.0, r_ddot) == 0.0


def test_feedforward_stays_finite_when_the_load_would_use_up_the_supply():
    law = make_law(_params())
    u = law.feedforward(0.05, 1e4)  # P_L = 3.3e8 Pa >> Ps - Pr
    assert math.isfinite(u) and u > 0


def _hold_far_from_the_reference(law, samples, error=0.01):
    """Step the law with y = r - error (a stalled axis): the command saturates."""
    out = []
    for k in range(samples):
        out.append(law.compute(k * 5e-4, 0.0, 0.0, 5e6, 5e6, error, 0.0, 0.0))
    return out


def test_antiwindup_bounds_the_integrator_while_saturated_and_recovers():
    p = _params(valve_command_limit=1.0, pid__kp=50.0, pid__ki=5000.0, pid__integral_limit=100.0,
                pid__antiwindup_time=0.005)
    law = make_law(p)
    u = _hold_far_from_the_reference(law, 4000)  # 2 s at +10 mm error: kp e = 0.5 V, ki e = 50 V/s
    assert u[-1] == 1.0
    # back-calculation: I settles where T ki e = (1 - exp(-T/Tt)) (u_unsat - u), far below 100 V
    T, e = 5e-4, 0.01
    settle = 1.0 - 50.0 * e + T * 5000.0 * e / (1 - math.exp(-T / 0.005))
    assert law.state.integral == pytest.approx(settle, rel=1e-6)
    assert law.state.integral < 1.1  # without anti-windup: 2 s * 50 V/s = 100 V
    # error gone: the command leaves saturation within a few samples
    back = [law.compute(2.0 + k * T, 0.0, 0.0, 5e6, 5e6, 0.0, 0.0, 0.0) for k in range(40)]
    assert abs(back[-1]) < 1.0 and abs(law.state.integral) < 1.0
    # the same without back-calculation (T_t huge) winds up to the clamp and stays saturated
    wound = make_law(_params(valve_command_limit=1.0, pid__kp=50.0, pid__ki=5000.0,
                             pid__integral_limit=100.0, pid__antiwindup_time=1000.0))
    _hold_far_from_the_reference(wound, 4000)
    assert wound.state.integral > 90.0
    assert wound.compute(2.0, 0.0, 0.0, 5e6, 5e6, 0.0, 0.0, 0.0) == 1.0


def test_integral_limit_clamps():
    law = make_law(_params(pid__ki=8000.0, pid__integral_limit=0.2, pid__antiwindup_time=1000.0))
    _hold_far_from_the_reference(law, 2000, error=1e-4)
    assert law.state.integral == 0.2


def test_update_params_keeps_the_integrator_and_is_all_or_nothing():
    law = make_law(_params())
    _hold_far_from_the_reference(law, 100, error=1e-5)
    before, gains = law.state.integral, law.gains
    assert before != 0.0
    law.update_params(_params(pid__ki=1.0))
    assert law.state.integral == before and law.gains.ki == 1.0
    with pytest.raises(ParamError):
        law.update_params({**_params(), "pid.kp": -1.0})
    assert law.gains.ki == 1.0 and law.state.integral == before
    law.reset()
    assert law.state.integral == 0.0 and law.gains.ki == 1.0
    assert gains.ki != 1.0  # the old value object is unchanged (immutable)


def test_non_finite_input_is_a_fault_not_a_nan_command():
    law = make_law(_params())
    with pytest.raises(ControllerFault) as info:
        law.compute(0.0, float("nan"), 0.0, 5e6, 5e6, 0.0, 0.0, 0.0)
    assert info.value.code == 2.0 and info.value.index == 0


@pytest.fixture(scope="module")
def step_run():
    return simulate(resolve(controller="pid", scenario="step"), 12.0)


def test_tracks_the_step_reference(step_run):
    r = step_run
    assert r.ok, r.status
    late = r["t"] >= 2.0
    assert np.abs(r["z1"][late]).max() < 20e-6  # 20 um over a 20 mm stroke
    assert np.abs(r["y"] - r["r"]).max() < 0.5e-3
    u = r["u"][late]
    assert np.abs(np.diff(u)).max() <= 0.01 * (r["u"].max() - r["u"].min())  # no chatter
    m = r.metrics
    assert m["max_abs_chi"] == [] and m["bounds_held"] is None
    assert m["z1_left_phi1"] is None and m["max_abs_z1"] < 20e-6
