"""The batch engine's SIMD lanes: a lane equals the scalar kernels bit for bit.

Three levels, each against an independent path: the elementary functions against the 80-bit
``long double`` ones (accuracy) and their scalar call (same bits); the lane-wise plant step
against :func:`axis_common.physics.plant_step` run one lane at a time, through faults; the whole
batch in lanes against the batch with every run one at a time (``engine="scalar"``, the
single run's loop) over a mix of laws, plants, references, sample times, faults, the clamp
policy, the safety guard's stop and hold, and runs that cannot go in a block.
"""
import math

import numpy as np
import pytest

from axis_common import jit
from axis_offline.batch import run_batch
from axis_runtime.config import resolve

pytestmark = pytest.mark.unit


def _kernels():
    jit.compile_all()  # the project's module globals hold dispatchers from here on
    import numba
    from axis_common import physics, physics_lanes, vmath
    return numba, physics, physics_lanes, vmath


def _ulps(got: np.ndarray, exact: np.ndarray) -> float:
    spacing = np.spacing(np.abs(exact.astype(np.float64))).astype(np.longdouble)
    return float(np.max(np.abs((got.astype(np.longdouble) - exact) / spacing)))


def test_the_elementary_functions_are_within_two_ulp_and_a_scalar_call_gives_the_lane_bits():
    numba, _physics, _lanes, vmath = _kernels()
    vexp, vtanh, vsincos = vmath.vexp, vmath.vtanh, vmath.vsincos

    @numba.njit(error_model="numpy")
    def across(x, e, t, s, c):
        for i in range(x.size):
            e[i], t[i] = vexp(x[i]), vtanh(x[i])
            s[i], c[i] = vsincos(x[i])

    @numba.njit(error_model="numpy")
    def one(x):
        s, c = vsincos(x)
        return vexp(x), vtanh(x), s, c

    rng = np.random.default_rng(7)
    draws = {"exp": rng.uniform(-700.0, 700.0, 50_000), "tanh": rng.normal(0.0, 3.0, 50_000),
             "sin": rng.uniform(-1e6, 1e6, 50_000), "small": rng.uniform(-4.0, 4.0, 50_000)}
    for name, x in draws.items():
        e, t, s, c = (np.empty_like(x) for _ in range(4))
        across(x, e, t, s, c)
        exact = x.astype(np.longdouble)
        if name == "exp":
            assert _ulps(e, np.exp(exact)) <= 2.0
        if name == "tanh":
            assert _ulps(t, np.tanh(exact)) <= 2.0
        if name in ("sin", "small"):
            assert _ulps(s, np.sin(exact)) <= 2.0 and _ulps(c, np.cos(exact)) <= 2.0
        for i in range(0, x.size, 97):
            assert one(x[i]) == (e[i], t[i], s[i], c[i]), x[i]
    assert all(math.isnan(v) for v in one(math.nan))
    assert one(math.inf)[1] == 1.0 and one(-math.inf)[1] == -1.0
    assert math.isnan(one(math.inf)[2]) and one(0.0) == (1.0, 0.0, 0.0, 1.0)
    assert vexp(-800.0) > 0.0 and math.isfinite(vexp(800.0))  # clamped, never 0 or inf


def _plant_vectors(lanes: int) -> list[np.ndarray]:
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE
    rng = np.random.default_rng(11)
    out = []
    for lane in range(lanes):
        sets = [f"hydraulic_plant/load_mass={rng.uniform(20.0, 50.0)!r}",
                f"hydraulic_plant/bulk_modulus={rng.uniform(5e8, 9e8)!r}"]
        if lane % 5 == 1:
            sets.append("hydraulic_plant/integrator_substeps=1")
        if lane % 4 == 2:  # a profile without amplitude: the offset alone, no sine
            sets.append("hydraulic_plant/load_force.amplitude=0")
        if lane % 6 == 3:
            sets += ["hydraulic_plant/coulomb_friction.amplitude=40",
                     "hydraulic_plant/coulomb_friction.angular_frequency=17"]
        config = resolve("default", sets=sets, scenario="step", controller="aappc")
        out.append(np.asarray(HydraulicPlant(PLANT_CORE.select(config.plant)).vector, float))
    return out


def _command(k: int, lane: int) -> float:
    if lane == 7 and k == 100:
        return math.nan  # a bad input: the lane stops at once
    if lane in (9, 40):
        return 10.0 * math.sin(k * 1e-3)  # far past the valve's range: an end stop
    return 0.5 * math.sin(k * 2e-3 + lane)


def test_the_plant_step_across_lanes_equals_plant_step_lane_by_lane():
    _numba, physics, pl, _vmath = _kernels()
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE
    L = pl.LANES
    used = L - 3  # the last lanes hold no run: parked, never touched
    vectors = _plant_vectors(used)
    config = resolve("default", scenario="step", controller="aappc")
    x0 = tuple(HydraulicPlant(PLANT_CORE.select(config.plant)).axis_state[:4])
    P, X, CODE = pl.new_block()
    for lane in range(used):
        pl.load_lane(P, X, lane, vectors[lane], *x0)
        CODE[lane] = 0.0
    TF, U, TK = np.zeros(L), np.zeros(L), np.zeros(L)
    T, n = float(vectors[0][physics.PLANT_VECTOR.index("sample_time")]), 3000
    for k in range(n):
        U[:used] = [_command(k, lane) for lane in range(used)]
        TK[:] = k * T
        pl.plant_lanes(P, X, U, TK, CODE, TF)
    codes = set()
    for lane in range(used):
        y, v, p1, p2 = x0
        code, tf = 0, 0.0
        for k in range(n):
            code, t_end, y, v, p1, p2 = physics.plant_step(vectors[lane], y, v, p1, p2,
                                                           _command(k, lane), k * T)
            if code:
                tf = t_end
                break
        state = np.zeros(4)
        pl.store_lane(X, lane, state)
        assert tuple(state) == (y, v, p1, p2), lane
        assert CODE[lane] == code and (code == 0 or TF[lane] == tf), lane
        codes.add(code)
    assert {physics.OK, physics.BAD_INPUT} <= codes and codes & {physics.END_STOP_1,
                                                              physics.END_STOP_2}
    assert list(CODE[used:]) == [pl.PARKED] * 3


#: the realtime timing: a command acts a sample late, the law compensates it
_RT = ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1"]


def _mix() -> list:
    """Runs of AAPPC and AAC that go in blocks (most: also with a command delay and its
    compensation) and some that cannot (sensor noise; a late sensor, two samples predicted),
    with faults of each kind; more than one block of lanes."""
    cases = [[], ["hydraulic_plant/load_mass=40", "hydraulic_plant/bulk_modulus=6e8"],
             ["reference_gen/step.high=0.015", "reference_gen/step.ramp_time=0.6"],
             ["ppc_controller/bound_policy=clamp", "hydraulic_plant/load_force.amplitude=7000",
              "hydraulic_plant/load_force.angular_frequency=300"],
             ["ppc_controller/gain_scaling=chi"],
             ["stroke.max_velocity=0.02"],
             ["stroke.max_velocity=0.02", "stroke.limit_action=hold"],
             ["hydraulic_plant/sample_time=0.001", "ppc_controller/sample_time=0.001",
              "reference_gen/sample_time=0.001"],
             ["hydraulic_plant/command_delay=1"],
             ["sensor.position_noise_std=1e-7"],
             ["hydraulic_plant/command_delay=2"],
             _RT + ["ppc_controller/delay_compensation_adaptation=0.0"],
             _RT,  # the flow scale learned: the unforced prediction too
             _RT + ["ppc_controller/delay_compensation_start=nominal",
                    "hydraulic_plant/load_mass=40", "reference_gen/step.high=0.015"],
             _RT + ["stroke.max_velocity=0.02", "stroke.limit_action=hold"],  # applied = 0
             ["ppc_controller/delay_compensation=1", "ppc_controller/measurement_delay=1",
              "hydraulic_plant/command_delay=1", "sensor.delay=1"]]
    out = []
    for i in range(96):
        law = "aappc" if i % 3 else "aac"
        sets = list(cases[i % len(cases)]) + [
            f"hydraulic_plant/load_force.offset={1500.0 * (i % 7) / 6.0!r}"]
        scenario = "sine" if i % 11 == 5 else "step"
        out.append(resolve("default", sets=[s if "/" in s else "hydraulic_plant/" + s
                                            for s in sets], scenario=scenario, controller=law))
    return out


def test_the_batch_in_lanes_equals_every_run_one_at_a_time():
    configs = _mix()
    lanes = run_batch(configs, 2.0, 0.5, threads=2, engine="lanes")
    scalar = run_batch(configs, 2.0, 0.5, threads=2, engine="scalar")
    assert lanes == scalar
    statuses = {r["status"] for r in lanes}
    assert statuses == {"ok", "plant_fault", "controller_fault"}
    causes = " ".join(str(r["fault_cause"]) for r in lanes)
    assert "velocity limit" in causes and "prescribed bound violated" in causes
    assert any(r["limit_samples"] > 0 and r["status"] == "ok" for r in lanes)  # hold
    assert any(r["bound_violations"] > 0 for r in lanes)  # clamp


def test_which_runs_go_in_blocks():
    from axis_offline.batch import prepare
    from axis_offline.closed_loop import new_ring
    from axis_offline.lanes import lane_runs
    from ppc_controller.velocity import pack_source
    from ppc_controller.valve_compensation import pack as pack_valve
    configs = _mix()[:16]
    lanes = [prepare(c) for c in configs]
    ok = lane_runs(np.stack([lane.plant.vector for lane in lanes]),
                   np.stack([lane.plant.sensor_vector for lane in lanes]),
                   new_ring([lane.delay for lane in lanes]),
                   np.stack([lane.law.predictor_vector() for lane in lanes]),
                   np.stack([pack_source(c.controller) for c in configs]),
                   np.stack([pack_valve(c.controller) for c in configs]))
    # the noise and the late sensor run one at a time
    assert list(ok) == [True] * 9 + [False] + [True] * 5 + [False]


def test_an_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine must be one of lanes, scalar, not 'simd'"):
        run_batch([], 1.0, engine="simd")
