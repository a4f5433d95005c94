"""Projection of the adaptation (33) and the load estimate's start (not in the paper).

The values the law must produce are computed here from the update (33) written again
(forward Euler) and from the force balance at rest; the closed-loop case is a corner of the
robustness envelope where the unprojected viscous-friction estimate drifts negative.
"""
import math

import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from ppc_controller.law import named_diagnostics
from ppc_controller.registry import core_group, make_law

pytestmark = pytest.mark.unit

M, A = 30.0, 904.778e-6


def _params(preset="default", **changes):
    group = core_group("aappc")
    p = group.preset(preset)
    p.update(changes)
    return group.validate(p)


def _theta1_after_one_sample(**changes):
    """theta_hat_1 after sample 0 at r = y = 0, v = 10 mm/s: (33) lowers it by
    T Gamma_11 (v/m) z_2 / Phi_2(0)^2 / (1 - chi_2^2) from theta_hat_initial_1 = 0."""
    p = _params(theta_hat_initial_1=0.0, **changes)
    law = make_law(p)
    law.compute(0.0, 0.0, 0.01, 5e6, 5e6, 0.0, 0.0, 0.0)
    phi2 = p["phi2_initial"]
    chi2 = 0.01 / phi2
    expected = -p["sample_time"] * p["adaptation_rate_1"] * (0.01 / M) * chi2 / (phi2 * (1 - chi2 ** 2))
    return law.state.theta_hat[0], expected


def test_projection_keeps_the_viscous_friction_estimate_at_or_above_its_minimum():
    free, expected = _theta1_after_one_sample(theta_min_1=-1e30)
    assert expected < 0.0
    assert free == pytest.approx(expected, rel=1e-9)
    projected, _ = _theta1_after_one_sample()  # default: theta_min_1 = 0
    assert projected == 0.0


@pytest.mark.parametrize("v", [0.0, 0.004])
def test_first_state_start_balances_the_measured_pressures(v):
    """theta_hat_4(0) = A (P1 - P2)/m - (theta_1 v + theta_2 tanh(c1 v)
    + theta_3 (tanh(c2 v) - tanh(c3 v)))/m: zero acceleration in the first state."""
    p = _params()
    law = make_law(p)
    P1, P2 = 4.0e6, 5.5e6
    law.compute(0.0, 0.0, v, P1, P2, 0.0, 0.0, 0.0)
    friction = (p["theta_hat_initial_1"] * v + p["theta_hat_initial_2"] * math.tanh(1000.0 * v)
                + p["theta_hat_initial_3"] * (math.tanh(1000.0 * v) - math.tanh(100.0 * v)))
    assert named_diagnostics(law)["theta4"] == pytest.approx((A * (P1 - P2) - friction) / M, rel=1e-12)
    law = make_law(_params(load_estimate_start="parameter", theta_hat_initial_4=-3.0))
    law.compute(0.0, 0.0, v, P1, P2, 0.0, 0.0, 0.0)
    assert named_diagnostics(law)["theta4"] == -3.0


def test_first_state_start_is_projected_too():
    law = make_law(_params(theta_hat_initial_4=-40.0, theta_min_4=-100.0, theta_max_4=-30.0))
    law.compute(0.0, 0.0, 0.0, 5e6, 5.5e6, 0.0, 0.0, 0.0)  # A (P1 - P2)/m = -15.1 m/s^2
    assert named_diagnostics(law)["theta4"] == -30.0


def test_paper_preset_neither_projects_nor_starts_from_the_state():
    p = _params("paper")
    assert p["load_estimate_start"] == "parameter"
    assert all(p[f"theta_min_{i}"] == -1e30 and p[f"theta_max_{i}"] == 1e30 for i in range(1, 7))


@pytest.mark.parametrize("changes, message", [
    (dict(theta_min_2=5.0, theta_max_2=1.0), "'theta_min_2' = 5.0 must be smaller than 'theta_max_2'"),
    (dict(theta_hat_initial_1=-1.0), "'theta_hat_initial_1' = -1.0 lies outside the projection"),
    (dict(load_estimate_start="measured"), "must be one of parameter, first_state"),
])
def test_inconsistent_projection_is_refused_with_the_reason(changes, message):
    with pytest.raises(ParamError, match=message):
        _params(**changes)


#: a corner of config/studies/envelope.yaml (multisine; 1500 N, 24 kg, 560 MPa, Ps 9 MPa, no
#: leakage, friction x0.5 / x2 / x2) with the aggressive gains of an early robust search (docs/records/README.md)
DRIFT_CORNER = [
    "reference_gen/scenario=multisine", "hydraulic_plant/load_force.offset=1500.0",
    "hydraulic_plant/load_force.amplitude=0.0", "hydraulic_plant/load_mass=24.0",
    "hydraulic_plant/bulk_modulus=5.6e8", "hydraulic_plant/flow_gain=8.7307e-08",
    "hydraulic_plant/supply_pressure=9e6", "hydraulic_plant/internal_leakage.offset=0.0",
    "hydraulic_plant/internal_leakage.amplitude=0.0",
    "hydraulic_plant/viscous_friction.offset=2000.0", "hydraulic_plant/viscous_friction.amplitude=10.0",
    "hydraulic_plant/coulomb_friction.offset=200.0", "hydraulic_plant/coulomb_friction.amplitude=10.0",
    "hydraulic_plant/stribeck_friction.offset=200.0", "hydraulic_plant/stribeck_friction.amplitude=4.0",
] + [f"ppc_controller/{k}={v}" for k, v in dict(
    k1=532.0, k2=296.0, k3=1000.0, phi1_initial=0.00102, phi2_initial=0.246, phi3_initial=542.0,
    phi1_final=0.00051, phi2_final=0.123, phi3_final=180.66666666666666,
    adaptation_rate_1=3.35e7, adaptation_rate_2=2440.0, adaptation_rate_3=82800.0,
    adaptation_rate_4=1940.0, adaptation_rate_6=147000.0, robust_gain_2=0.0414,
    robust_gain_3=16.8, filter_gain_1=2000.0, filter_gain_2=2000.0,
    command_filter_discretization="forward_euler").items()]  # the command filters of that time


def test_projection_stops_the_drift_that_undamps_the_axis():
    free = simulate(resolve("default", sets=DRIFT_CORNER + ["ppc_controller/theta_min_1=-1e30"]), 32.0)
    assert free.status.startswith("controller fault") and "chi_3" in free.status
    assert min(free.columns["theta1"]) < -5e4  # N s/m: a negative viscous friction
    projected = simulate(resolve("default", sets=DRIFT_CORNER), 32.0)
    assert projected.status == "ok", projected.status
    assert min(projected.columns["theta1"]) >= 0.0
    assert projected.metrics["bounds_held"]
