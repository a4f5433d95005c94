"""The backstepping baseline (ppc_controller.backstepping): its command against an independent
re-computation, its error dynamics and Lyapunov function on the exact nominal model, the tuned
preset's tracking (docs/CONTROLLER.md, "Backstepping baseline"), parameter validation and its
place in the registry and the generated configuration."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import load_params_file, resolve
from axis_offline.simulate_cli import build_parser
from axis_offline.simulation import simulate
from axis_common import physics as plant_kernel
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.backstepping import (BACKSTEPPING_PARAMS, PREFIX, Backstepping,
                                         BacksteppingGains)
from ppc_controller.law import ControllerFault, check_law_class, named_diagnostics
from ppc_controller.registry import CONTROLLER_TYPE, LAWS, core_group, law_class, make_law

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
T = 5e-4
#: M_e [m] of the tuned default preset, 40 s (docs/CONTROLLER.md, "Backstepping baseline")
ME_STEP, ME_SINE = 0.5744e-6, 1.0801e-6
#: plant = the law's nominal model: no time variation, no flow disturbance
NOMINAL_PLANT = tuple(f"hydraulic_plant/{name}.amplitude=0" for name in (
    "viscous_friction", "coulomb_friction", "stribeck_friction", "internal_leakage",
    "load_force", "flow_disturbance_1", "flow_disturbance_2"))


def _params(**changes):
    group = core_group("backstepping")
    p = group.preset("default")
    p.update({k.replace("__", "."): v for k, v in changes.items()})
    p["controller_type"] = "backstepping"
    return group.validate(p)


class Reference:
    """The law of docs/CONTROLLER.md written again from the parameter values, one call per
    sample (state: r'' of the previous call)."""

    def __init__(self, p):
        self.p, self.prev = p, None

    def friction(self, v):
        p = self.p
        a1, a2, a3 = (p["backstepping." + n] for n in ("viscous_friction", "coulomb_friction",
                                                        "stribeck_friction"))
        c1, c2, c3 = p["friction_shape_c1"], p["friction_shape_c2"], p["friction_shape_c3"]
        force = a1 * v + a2 * math.tanh(c1 * v) + a3 * (math.tanh(c2 * v) - math.tanh(c3 * v))
        slope = (a1 + a2 * c1 / math.cosh(c1 * v) ** 2
                 + a3 * (c2 / math.cosh(c2 * v) ** 2 - c3 / math.cosh(c3 * v) ** 2))
        return force, slope

    def step(self, y, v, p1, p2, r, rd, rdd):
        p = self.p
        k1, k2, k3 = (p[f"backstepping.k{i}"] for i in (1, 2, 3))
        m, A, beta = p["load_mass"], p["piston_area"], p["bulk_modulus"]
        f, ct = p["backstepping.load_force"], p["backstepping.internal_leakage"]
        rddd = 0.0 if self.prev is None else (rdd - self.prev) / p["sample_time"]
        self.prev = rdd
        force, slope = self.friction(v)
        zeta3 = A * (p1 - p2) / m
        z1 = y - r
        alpha1 = rd - k1 * z1
        alpha1_dot = rdd - k1 * (v - rd)
        z2 = v - alpha1
        acc = zeta3 - force / m + f / m
        alpha2 = force / m - f / m + alpha1_dot - k2 * z2 - z1
        z3 = zeta3 - alpha2
        alpha2_dot = (slope / m * acc + rddd - k1 * (acc - rdd) - k2 * (acc - alpha1_dot)
                      - (v - rd))
        V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
        G2 = beta * A * A * (1 / V1 + 1 / V2) * v / m
        G3 = beta * (1 / V1 + 1 / V2) * zeta3
        num = G2 + G3 * ct + alpha2_dot - k3 * z3 - z2
        ps, pr = p["supply_pressure"], p["return_pressure"]
        if num >= 0:
            S1, S2 = math.sqrt(abs(ps - p1)), math.sqrt(abs(p2 - pr))
        else:
            S1, S2 = math.sqrt(abs(p1 - pr)), math.sqrt(abs(ps - p2))
        G1 = p["flow_gain"] * A * beta / m * (S1 / V1 + S2 / V2)
        unsat = num / G1
        lim = p["valve_command_limit"]
        return dict(u=min(lim, max(-lim, unsat)), u_unsaturated=unsat, z1=z1, z2=z2, z3=z3,
                    alpha1=alpha1, alpha2=alpha2, alpha1_dot=alpha1_dot, alpha2_dot=alpha2_dot,
                    acceleration=acc, r_dddot=rddd)


def test_matches_an_independent_recomputation():
    rng = np.random.default_rng(7)
    p = _params(valve_command_limit=100.0)  # about the median |u_unsat| of these states
    law, ref = make_law(p), Reference(p)
    saturated = negative = 0
    for k in range(600):
        y, r = rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02)
        v = rng.choice([rng.uniform(-0.05, 0.05), rng.uniform(-2e-3, 2e-3)])  # steep friction too
        p1, p2 = rng.uniform(0.3e6, 9.8e6, 2)
        rd, rdd = rng.uniform(-0.05, 0.05), rng.uniform(-2.0, 2.0)
        u = law.compute(k * T, y, v, p1, p2, r, rd, rdd)
        want = ref.step(y, v, p1, p2, r, rd, rdd)
        got = named_diagnostics(law)
        assert u == got["u"]
        for name, value in want.items():
            assert got[name] == pytest.approx(value, rel=1e-12, abs=1e-300), name
        saturated += abs(want["u_unsaturated"]) > 100.0
        negative += want["u_unsaturated"] < 0
    assert 30 < saturated < 570 and 30 < negative < 570  # both regimes and valve branches


def test_reset_and_update_params_keep_or_clear_the_r_ddot_memory():
    law = make_law(_params())
    law.compute(0.0, 0.0, 0.0, 5e6, 5e6, 0.0, 0.0, 1.0)
    assert named_diagnostics(law)["r_dddot"] == 0.0  # first sample: no previous r''
    law.compute(T, 0.0, 0.0, 5e6, 5e6, 0.0, 0.0, 1.5)
    assert named_diagnostics(law)["r_dddot"] == pytest.approx(0.5 / T, rel=1e-12)
    law.update_params(_params(backstepping__k1=100.0))
    assert law.state.r_ddot_prev == 1.5 and law.gains.k1 == 100.0
    law.reset()
    assert law.state.r_ddot_prev == 0.0 and law.state.started == 0.0 and law.diagnostics == ()


def _cubic(t):
    """r, r', r'', r''' of a cubic reference [m, m/s, m/s^2, m/s^3]; |r| < 15 mm on [0, 2] s,
    so that the chamber volumes stay positive."""
    c = (1e-3, 0.01, -4e-3, 1e-3)
    return (c[0] + c[1] * t + c[2] * t * t + c[3] * t ** 3, c[1] + 2 * c[2] * t + 3 * c[3] * t * t,
            2 * c[2] + 6 * c[3] * t, 6 * c[3])


def _errors(p, t, x):
    """(z1, z2, z3) of the law at time t and state x (a fresh law: r''' does not enter)."""
    law = make_law(p)
    law.compute(t, *x, *_cubic(t)[:3])
    d = named_diagnostics(law)
    return np.array([d["z1"], d["z2"], d["z3"]])


def test_error_dynamics_on_the_nominal_model():
    """Along the plant's own right-hand side with every offset at the law's nominal value and
    u = u_unsat: z1' = z2 - k1 z1, z2' = z3 - k2 z2 - z1, z3' = -k3 z3 - z2 (central
    differences), so V = sum z_i^2 / 2 has V' = -sum k_i z_i^2."""
    p = _params(valve_command_limit=1e3)  # no saturation: u = u_unsat
    plant = PLANT_CORE.select(resolve(sets=NOMINAL_PLANT).plant)
    pv = plant_kernel.pack(plant)
    k = np.array([p[f"backstepping.k{i}"] for i in (1, 2, 3)])
    rng = np.random.default_rng(11)
    h = 1e-7
    for _ in range(25):
        t = rng.uniform(0.1, 2.0)
        r, rd, _ = _cubic(t)[:3]
        x = (r + rng.uniform(-5e-5, 5e-5), rng.choice([-1, 1]) * rng.uniform(0.005, 0.05),
             *(5.05e6 + rng.uniform(-1e5, 1e5, 2)))
        law = make_law(p)
        law.compute(t - T, *x, *_cubic(t - T)[:3])  # so that r''' = (r''(t) - r''(t - T)) / T
        u = law.compute(t, *x, *_cubic(t)[:3])
        d = named_diagnostics(law)
        assert d["r_dddot"] == pytest.approx(_cubic(t)[3], rel=1e-6)
        z = np.array([d["z1"], d["z2"], d["z3"]])
        assert abs(d["u_unsaturated"]) < 1e3 and u == d["u_unsaturated"]
        dx = np.array(plant_kernel.derivatives(pv, t, *x, u))
        dz = (_errors(p, t + h, np.add(x, h * dx)) - _errors(p, t - h, np.subtract(x, h * dx))) / (2 * h)
        want = np.array([z[1] - k[0] * z[0], z[2] - k[1] * z[1] - z[0], -k[2] * z[2] - z[1]])
        scale = np.array([abs(z[1]) + k[0] * abs(z[0]), abs(z[2]) + k[1] * abs(z[1]),
                          k[2] * abs(z[2]) + abs(z[1])])
        assert np.all(np.abs(dz - want) <= 1e-7 * scale + 1e-9), (dz, want)
        assert z @ dz == pytest.approx(-(k * z * z).sum(), rel=1e-6)


def _parabola(t):
    """r, r', r'' of a reference with a zero third derivative [m, m/s, m/s^2]."""
    return 2e-3 + 0.01 * t + 0.2 * t * t, 0.01 + 0.4 * t, 0.4


def _continuous_run(p, x, duration, h=1e-5):
    """The closed loop with the law evaluated continuously (at every RK4 stage, step ``h``)
    on the plant's right-hand side with every offset at the law's nominal value, u = u_unsat.
    Returns t, V = sum z_i^2 / 2 and the errors z (n x 3) on the grid."""
    pv = plant_kernel.pack(PLANT_CORE.select(resolve(sets=NOMINAL_PLANT).plant))
    law = make_law(p)

    def evaluate(t, x):
        law.reset()  # first sample: r_dddot = 0, exact for the parabola
        law.compute(t, *x, *_parabola(t))
        return named_diagnostics(law)

    def rhs(t, x):
        u = evaluate(t, x)["u_unsaturated"]
        assert abs(u) < p["valve_command_limit"]  # away from saturation
        return np.array(plant_kernel.derivatives(pv, t, *x, u))

    n = int(round(duration / h))
    x = np.array(x, dtype=float)
    z = [[evaluate(0.0, x)[f"z{i}"] for i in (1, 2, 3)]]
    for i in range(n):
        t = i * h
        k1 = rhs(t, x)
        k2 = rhs(t + h / 2, x + h / 2 * k1)
        k3 = rhs(t + h / 2, x + h / 2 * k2)
        k4 = rhs(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        d = evaluate(t + h, x)
        z.append([d["z1"], d["z2"], d["z3"]])
    z = np.array(z)
    return np.arange(n + 1) * h, 0.5 * (z * z).sum(axis=1), z


#: 50 um off the parabola at rest, the pressures balancing f = 300 N
_START = (2e-3 + 5e-5, 0.0, 4884213.476, 5215786.524)


def test_lyapunov_function_of_the_continuous_law_equal_gains():
    """Equal gains k: dV/dt = -2 k V exactly (the cross terms cancel): V = V0 exp(-2 k t)."""
    k = 300.0
    p = _params(backstepping__k1=k, backstepping__k2=k, backstepping__k3=k)
    t, V, _ = _continuous_run(p, _START, 0.03)
    assert np.all(np.diff(V) < 0)
    np.testing.assert_allclose(V, V[0] * np.exp(-2 * k * t), rtol=1e-6)
    assert V[-1] < 1e-7 * V[0]


def test_lyapunov_function_of_the_continuous_law_tuned_gains():
    """The tuned gains: V decreases at every step with dV/dt = -sum k_i z_i^2 (central
    differences on the grid) and falls by 10 orders of magnitude in 12 ms."""
    p = _params()
    k = np.array([p[f"backstepping.k{i}"] for i in (1, 2, 3)])
    t, V, z = _continuous_run(p, _START, 0.012)
    assert np.all(np.diff(V) < 0)
    dV = (V[2:] - V[:-2]) / (t[2] - t[0])
    np.testing.assert_allclose(dV, -(z[1:-1] ** 2 * k).sum(axis=1), rtol=2e-3)
    assert V[-1] < 1e-10 * V[0]


def test_sampled_law_converges_on_the_nominal_model():
    """The law as it runs (2 kHz, command held over the sample) on the nominal plant, from a
    50 um initial error to a constant reference: the zero-order hold makes V oscillate from
    sample to sample (docs/CONTROLLER.md), but its envelope falls by 5 ms windows and the
    errors vanish within 50 ms, without saturating the valve."""
    config = resolve(scenario="constant", controller="backstepping",
                     sets=NOMINAL_PLANT + ("hydraulic_plant/initial_position=5e-5",))
    run = simulate(config, 0.05)
    assert run.ok, run.status
    assert np.abs(run["u_unsaturated"]).max() < config.controller["valve_command_limit"]
    V = 0.5 * (run["z1"] ** 2 + run["z2"] ** 2 + run["z3"] ** 2)
    windows = V[:100].reshape(10, 10).max(axis=1)
    assert np.all(windows[1:] < 0.1 * windows[:-1])
    assert V[-1] < 1e-20 * V[0] and np.abs(run["z1"][-10:]).max() < 1e-13


def test_nominal_model_tracks_the_step_to_rounding():
    run = simulate(resolve(scenario="step", controller="backstepping", sets=NOMINAL_PLANT), 10.0)
    assert run.ok, run.status
    assert run.metrics["max_abs_z1"] < 2e-6
    assert np.abs(run["z1"][run["t"] > 9.0]).max() < 1e-9


@pytest.mark.parametrize("scenario,me", [("step", ME_STEP), ("sine", ME_SINE)])
def test_tuned_preset_tracks_both_cases_as_documented(scenario, me):
    run = simulate(resolve("default", scenario=scenario, controller="backstepping"), 40.0)
    assert run.ok, run.status
    m = run.metrics
    assert m["max_abs_z1"] == pytest.approx(me, rel=0.01)
    assert m["max_abs_chi"] == [] and m["bounds_held"] is None
    assert m["du_to_range_steady"] < 0.01  # no chatter
    # the compiled loop runs the same kernel as law.compute: replay the first samples
    law = make_law(run.config.controller)
    rows = zip(*(run[c][:200].tolist() for c in ("t", "y", "v", "P1", "P2", "r", "r_dot", "r_ddot")))
    assert [law.compute(*row) for row in rows] == run["u"][:200].tolist()


@pytest.mark.parametrize("name,bad", [("k1", 0.0), ("k2", -1.0), ("k3", math.inf),
                                      ("viscous_friction", -1.0), ("coulomb_friction", -5.0),
                                      ("stribeck_friction", 2e9), ("load_force", math.nan),
                                      ("internal_leakage", -1e-12), ("k1", "fast")])
def test_invalid_parameter_values_are_refused_by_name(name, bad):
    full = PREFIX + name
    with pytest.raises(ParamError, match=full.replace(".", r"\.")):
        make_law({**_params(), full: bad})
    law = make_law(_params())
    gains = law.gains
    with pytest.raises(ParamError, match=full.replace(".", r"\.")):
        law.update_params({**_params(), full: bad})
    assert law.gains is gains  # all-or-nothing
    with pytest.raises(ParamError, match=full.replace(".", r"\.")):
        resolve(controller="backstepping", sets=[f"{full}={bad}"])


def test_declaration():
    check_law_class(Backstepping, BacksteppingGains, PREFIX)
    law = make_law(_params())
    for spec in BACKSTEPPING_PARAMS.specs:
        assert spec.name.startswith(PREFIX) and spec.unit and spec.description
        assert spec.min is not None and spec.max is not None
        assert spec.value_for("paper") == spec.default
        assert getattr(law.gains, spec.name[len(PREFIX):]) == spec.default
    assert Backstepping.DIAGNOSTICS[:2] == (("u", "V"), ("u_unsaturated", "V"))
    for field in (("z1", "m"), ("z2", "m/s"), ("z3", "m/s^2"), ("alpha1", "m/s"),
                  ("alpha2", "m/s^2")):
        assert field in Backstepping.DIAGNOSTICS
    assert Backstepping.BOUND_RATIOS == () and Backstepping.ENFORCES_BOUNDS is False


def test_non_finite_value_is_a_fault_naming_the_fields():
    law = make_law(_params())
    with pytest.raises(ControllerFault) as info:
        law.compute(0.0, 0.0, float("nan"), 5e6, 5e6, 0.0, 0.0, 0.0)
    assert info.value.code == 2.0 and info.value.index == 0
    assert all(n in info.value.cause for n in Backstepping.NONFINITE_FIELDS)


def test_registry_lists_it():
    assert LAWS["backstepping"] is Backstepping and law_class("backstepping") is Backstepping
    assert "backstepping" in CONTROLLER_TYPE.choices and "backstepping =" in CONTROLLER_TYPE.description
    action = next(a for a in build_parser()._actions if a.dest == "controller")
    assert "backstepping" in action.choices
    assert set(BACKSTEPPING_PARAMS.names()) <= set(core_group("backstepping").names())


@pytest.mark.graph
def test_generated_configuration_holds_the_parameters():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "dev" / "gen_config.py"), "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    docs = (ROOT / "docs" / "PARAMETERS.md").read_text()
    for preset in ("default", "paper"):
        section = load_params_file(ROOT / "config" / f"{preset}.yaml")["ppc_controller"]
        for spec in BACKSTEPPING_PARAMS.specs:
            assert section[spec.name] == spec.default, spec.name
            assert f"`{spec.name}`" in docs
