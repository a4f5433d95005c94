"""The batch engine: every lane equals the single-run simulator, for every law of the registry.

Lanes run the same compiled loop as ``simulate`` (its trajectory bit for bit): the extrema
of the metrics (max |z1|, max |u|, max |chi_i|, u range), the status, fault time and cause are
compared for exact equality, the sums (mean |z1|, std, RMS) to 1e-12 relative (they are
accumulated in another order). Lanes differ in plant parameters, reference, command delay,
law parameters and bound policy; some fault, and a faulted lane stops alone.
"""
import math

import pytest

from axis_offline.batch import run_batch
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from ppc_controller.registry import LAWS

pytestmark = pytest.mark.unit

DURATION = 3.0
WINDOW = 1.0
SUMS = ("mean_abs_z1", "std_abs_z1", "rms_z1")


def _configs(law: str) -> list:
    sets = [
        [],
        ["hydraulic_plant/load_mass=40", "hydraulic_plant/bulk_modulus=6e8"],
        ["hydraulic_plant/load_force.offset=1400", "hydraulic_plant/command_delay=1"],
        ["reference_gen/step.high=0.015", "reference_gen/step.ramp_time=0.6",
         "hydraulic_plant/flow_gain=3.7e-8"],
        ["hydraulic_plant/command_delay=2", "hydraulic_plant/supply_pressure=9e6"],
    ]
    if law in ("aappc", "aac"):
        sets.append(["ppc_controller/bound_policy=clamp", "hydraulic_plant/load_force.offset=1500",
                     "ppc_controller/k1=300"])
        sets.append(["ppc_controller/gain_scaling=chi"])  # faults at once (AAPPC)
    if law == "pid":
        sets.append(["ppc_controller/pid.kp=3000", "hydraulic_plant/command_delay=3"])
    out = [resolve("default", sets=s, scenario="step", controller=law) for s in sets]
    out.append(resolve("default", sets=["hydraulic_plant/viscous_friction.offset=8000"],
                       scenario="sine", controller=law))
    out.append(resolve("default", scenario="multisine", controller=law))
    return out


def _same_metrics(batch: dict, single: dict) -> None:
    assert batch.keys() == single.keys()
    for key, value in single.items():
        got = batch[key]
        if key in SUMS and value is not None:
            assert got == pytest.approx(value, rel=1e-12, abs=0.0), key
        else:
            assert got == value, key


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_lane_equals_the_single_run(law):
    configs = _configs(law)
    results = run_batch(configs, DURATION, WINDOW)
    assert len(results) == len(configs)
    for config, result in zip(configs, results):
        single = simulate(config, DURATION, steady_window=WINDOW)
        expected = "ok" if single.ok else ("controller_fault" if "controller fault" in
                                           single.status else "plant_fault")
        assert result["status"] == expected
        assert result["fault_time"] == single.fault_time
        assert result["samples"] == len(single["t"])
        _same_metrics(result["metrics"], single.metrics)
    assert {r["status"] for r in results} >= {"ok"}


def test_a_faulted_lane_stops_alone_and_order_does_not_matter():
    configs = _configs("aappc")
    results = run_batch(configs, DURATION, threads=2)
    statuses = [r["status"] for r in results]
    assert "ok" in statuses and "controller_fault" in statuses
    faulted = statuses.index("controller_fault")
    assert results[faulted]["fault_time"] < DURATION
    assert "prescribed bound violated" in results[faulted]["fault_cause"]
    reversed_results = run_batch(configs[::-1], DURATION, threads=1)[::-1]
    assert reversed_results == results
    alone = [run_batch([c], DURATION)[0] for c in configs[:3]]
    assert alone == results[:3]


def test_clamped_lanes_count_violations_like_the_single_run():
    # a 7000 N load-force sine at 300 rad/s drives the bounds over (the default holds a 1500 N
    # offset with Phi_3 = 10 m/s^2 inside them since theta_5 is adapted); clamped, the lane goes
    # on past the violations until the plant faults, and both paths count the same samples
    config = resolve("default", sets=["ppc_controller/bound_policy=clamp",
                                      "hydraulic_plant/load_force.amplitude=7000",
                                      "hydraulic_plant/load_force.angular_frequency=300"],
                     scenario="step", controller="aappc")
    result = run_batch([config], DURATION)[0]
    single = simulate(config, DURATION)
    assert result["status"] == "plant_fault"
    assert result["samples"] == len(single["chi1"])  # the same samples computed
    assert result["bound_violations"] == int(single["bound_violations"][-1])
    assert result["bound_violations"] > 0
    assert result["metrics"]["bounds_held"] is False
    assert result["metrics"]["max_abs_chi"] == [
        float(max(abs(x) for x in single[c])) for c in ("chi1", "chi2", "chi3")]


def test_plant_fault_cause_is_the_single_runs():
    config = resolve("default", sets=["hydraulic_plant/command_delay=2",
                                      "ppc_controller/bound_policy=clamp"],
                     scenario="step", controller="aappc")
    result = run_batch([config], DURATION)[0]
    single = simulate(config, DURATION)
    assert result["status"] == "plant_fault"
    assert single.status.startswith(result["fault_cause"])
    assert math.isclose(result["fault_time"], single.fault_time, rel_tol=0, abs_tol=0)

