"""The safety layer: the guard between the command and the valve, in every path.

* :func:`axis_common.stroke.guard` case by case against the rule written out here;
* in process (the compiled loop of simulate and the batch engine): every law with a gain at the
  top of its accepted range, on the sine case, never takes the piston past a soft limit, never
  to an end stop: with ``limit_action = stop`` the run ends on a limit, with ``hold`` it goes
  on;
* real processes: a running AAC graph given ``k1`` at the top of its range stops on a limit
  (plant_status fault 5) with the piston inside the stroke; AAPPC refuses ``bound_policy``
  and a bound its present error is outside of, with the reason (test_live_tuning).
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from axis_common import stroke
from axis_common.paramspec import ParamError
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant, PlantFault
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.registry import core_group, make_law

#: a gain of each law (the one its tracking error feeds first)
EDGE_GAINS = {"aappc": "k1", "aac": "k1", "pid": "pid.kp", "backstepping": "backstepping.k1"}


def _guard_vector(**changes) -> np.ndarray:
    values = {**PLANT_CORE.preset("default"), **changes}
    return stroke.pack(PLANT_CORE.validate(values))


@pytest.mark.unit
def test_the_guard_passes_a_clear_axis_and_centres_the_valve_at_each_limit():
    g = _guard_vector()
    T, a, y_max = 5e-4, 50.0, 0.04
    assert stroke.guard(g.copy(), 0.0, 0.1, 3.0) == (3.0, stroke.NO_LIMIT)
    # the braking reach y + v T + v^2 / (2 a), written out: just short of / at the limit
    v = 0.3
    y_at = y_max - (v * T + v * v / (2 * a))
    assert stroke.guard(g.copy(), y_at - 1e-6, v, 3.0) == (3.0, stroke.NO_LIMIT)
    assert stroke.guard(g.copy(), y_at + 1e-6, v, 3.0) == (0.0, stroke.POSITION_MAX)
    assert stroke.guard(g.copy(), -y_at - 1e-6, -v, -3.0) == (0.0, stroke.POSITION_MIN)
    # moving away from a limit is never stopped by it; pushing past it from rest is
    assert stroke.guard(g.copy(), y_max + 1e-3, -0.1, -2.0) == (-2.0, stroke.NO_LIMIT)
    assert stroke.guard(g.copy(), y_max, 0.0, 1.0) == (0.0, stroke.POSITION_MAX)
    assert stroke.guard(g.copy(), y_max, 0.0, -1.0) == (-1.0, stroke.NO_LIMIT)
    assert stroke.guard(g.copy(), 0.0, -0.5001, 1.0) == (0.0, stroke.VELOCITY)
    u, limit = stroke.guard(g.copy(), 0.0, 0.0, math.nan)  # the plant refuses it itself
    assert math.isnan(u) and limit == stroke.NO_LIMIT


@pytest.mark.unit
def test_a_latched_limit_holds_until_the_piston_has_been_slow_for_the_rearm_time():
    g = _guard_vector(**{"stroke.rearm_velocity": 0.02, "stroke.rearm_time": 0.01})
    assert stroke.guard(g, 0.0, 0.6, 1.0) == (0.0, stroke.VELOCITY)
    # ringing through zero velocity: not quiet for long enough, still latched
    assert stroke.guard(g, 0.0, 0.0, 1.0) == (0.0, stroke.VELOCITY)
    assert stroke.guard(g, 0.0, 0.1, 1.0) == (0.0, stroke.VELOCITY)
    quiet = round(0.01 / 5e-4)  # samples of rearm_time
    results = [stroke.guard(g, 0.0, 0.01, 1.0) for _ in range(quiet)]
    assert all(r == (0.0, stroke.VELOCITY) for r in results[:-1])
    assert results[-1] == (1.0, stroke.NO_LIMIT)


@pytest.mark.unit
@pytest.mark.parametrize("changes, words", [
    ({"stroke.position_min": 0.01, "stroke.position_max": 0.0},
     ["'stroke.position_min'", "below 'stroke.position_max'"]),
    ({"stroke.position_max": 0.05}, ["'stroke.position_max'", "end stop"]),
    ({"stroke.position_min": -0.044}, ["'stroke.position_min'", "end stop"]),
    ({"stroke.max_velocity": 0.0}, ["'stroke.max_velocity'"]),
])
def test_inconsistent_limits_are_refused_with_the_reason(changes, words):
    with pytest.raises(ParamError) as info:
        PLANT_CORE.validate({**PLANT_CORE.preset("default"), **changes})
    assert all(w in str(info.value) for w in words), str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.unit
def test_the_plant_stops_on_a_limit_with_its_name_and_holds_with_a_count():
    # reach 0.03998 + 0.05 T + 0.05^2 / (2 * 50) = 0.040030 m: past the limit
    plant = HydraulicPlant({**PLANT_CORE.preset("default"), "initial_position": 0.03998,
                            "initial_velocity": 0.05})
    with pytest.raises(PlantFault) as info:
        plant.step(1.0)
    assert info.value.limit == stroke.POSITION_MAX and plant.k == 0
    assert "soft limit stroke.position_max = 0.04 m" in info.value.cause
    held = HydraulicPlant({**PLANT_CORE.preset("default"), "initial_position": 0.03998,
                           "initial_velocity": 0.05, "stroke.limit_action": "hold"})
    for _ in range(20):
        held.step(5.0)
    assert held.limit_samples == 20 and held.state[0] < 0.04 + 1e-4


def _run_at_the_edge(law: str, action: str):
    name = EDGE_GAINS[law]
    top = core_group(law)[name].max
    # AAPPC stops itself on its bound at once (a controller fault): clamp keeps it driving
    policy = ["ppc_controller/bound_policy=clamp"] if law == "aappc" else []
    config = resolve(controller=law, scenario="sine",
                     sets=policy + [f"ppc_controller/{name}={top!r}",
                                    f"hydraulic_plant/stroke.limit_action={action}"])
    return simulate(config, 0.5), config.plant


@pytest.mark.unit
@pytest.mark.parametrize("action", ["stop", "hold"])
@pytest.mark.parametrize("law", sorted(EDGE_GAINS))
def test_a_gain_at_the_top_of_its_range_cannot_take_the_piston_past_a_soft_limit(law, action):
    result, plant = _run_at_the_edge(law, action)
    y = np.asarray(result["y"])
    assert "end-stop" not in result.status and "non-finite" not in result.status, result.status
    assert plant["stroke.position_min"] < y.min() and y.max() < plant["stroke.position_max"]
    if action == "stop":  # such a gain drives the axis at once: the guard ends the run
        assert result.status.startswith(("velocity limit", "soft limit")), result.status
    else:
        assert result.ok, result.status


@pytest.mark.graph
def test_a_running_graph_given_the_top_gain_stops_on_a_limit_inside_the_stroke(
        tmp_path, ros_domain_id):
    from test_live_tuning import Client
    from test_nodes_lockstep import Graph
    from axis_runtime import mcap_reader
    from axis_common.contract import PLANT_LOG, PLANT_STATUS

    graph = Graph(tmp_path / "run", ros_domain_id,
                  ["--controller", "aac", "--scenario", "sine", "--duration", "30"])
    ros = Client(ros_domain_id)
    try:
        graph.wait_log("hydraulic_plant", "present: starting", 30.0)
        ctl = ros.client("/axis/ppc_controller")
        assert ros.spin_until(lambda: len(ros.rows) > 1000, 20.0), graph.logs()
        top = core_group("aac")["k1"].max
        result = ros.set(ctl, "k1", f"{top:.1e}")
        assert result.successful, result.reason
        codes = graph.wait(60.0)
    finally:
        ros.close()
        graph.stop()
    assert codes["hydraulic_plant"] == 1, graph.log("hydraulic_plant")
    log = graph.log("hydraulic_plant")
    assert "limit" in log and "end-stop" not in log, log
    arrays = mcap_reader.read_arrays(tmp_path / "run" / "run.mcap")
    status = arrays[PLANT_STATUS.topic()]
    assert status.data[-1][status.fields.index("fault")] == 5.0
    log_table = arrays[PLANT_LOG.topic()]
    y = log_table.data[:, log_table.fields.index("y_true")]  # the axis itself, not a sensor
    y = y[np.isfinite(y)]
    assert y.size > 1000 and -0.04 < y.min() and y.max() < 0.04


@pytest.mark.unit
def test_a_final_bound_under_the_error_the_loop_holds_is_refused_with_the_numbers():
    from reference_gen.parameters import REFERENCE
    from reference_gen.signals import ReferenceGenerator

    config = resolve(controller="aappc", scenario="step")
    core = {n: config.controller[n] for n in core_group("aappc").names()}
    law = make_law(core)
    assert law.change_refusal({**core, "phi1_final": 1e-9}, frozenset({"phi1_final"})) is None
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    reference = ReferenceGenerator(REFERENCE.select(config.reference))
    errors = []
    for k in range(1000):  # 0.5 s of the step case, the law in Python as the node runs it
        y, v, p1, p2 = plant.state
        r, r_dot, r_ddot = reference.at_sample(k)
        errors.append(abs(y - r))
        plant.step(law.compute(k * 5e-4, y, v, p1, p2, r, r_dot, r_ddot))
    held = max(errors)
    assert law.held_errors()[0] == held > 0.0
    under, over = 0.99 * held / 0.8, 1.01 * held / 0.8
    refusal = law.change_refusal({**core, "phi1_final": under}, frozenset({"phi1_final"}))
    assert refusal.startswith(f"refused: phi1_final = {under:.6g} m is below what this loop "
                              "holds"), refusal
    assert f"over {held / 0.8:.6g} m" in refusal
    assert law.change_refusal({**core, "phi1_final": over}, frozenset({"phi1_final"})) is None
    # a gain change, or AAC (no prescribed bound), is never refused on this ground
    assert law.change_refusal({**core, "phi1_final": under}, frozenset({"k1"})) is None
    aac = make_law({**core, "controller_type": "aac"})
    aac.compute(0.0, 1e-3, 0.0, *plant.state[2:], 0.0, 0.0, 0.0)
    assert aac.change_refusal({**core, "phi1_final": 1e-9}, frozenset({"phi1_final"})) is None


#: live reference changes, each once the previous transition is over: (sample, changes).
#: The first lands mid-way through the step's falling ramp (t = 4.5 s of 4-5 s), the steepest
#: point of the cycle; then a switch of shape, a bigger and faster sine, a multisine, and a
#: constant at the other end of the stroke.
LIVE_CHANGES = (
    (9000, {"step.high": 0.015}),
    (12000, {"scenario": "sine"}),
    (15000, {"sine.amplitude": 0.015, "sine.frequency": 1.0}),
    (18000, {"scenario": "multisine"}),
    (21000, {"scenario": "constant", "constant.value": -0.03}),
)


def _assert_c2(r, r_dot, r_ddot, T: float = 5e-4) -> None:
    """C2 at sample resolution: r moves by its mean slope, r' by its mean curvature, no jump."""
    assert np.all(np.abs(np.diff(r) - 0.5 * T * (r_dot[1:] + r_dot[:-1])) < 1e-9)
    assert np.all(np.abs(np.diff(r_dot) - 0.5 * T * (r_ddot[1:] + r_ddot[:-1])) < 1e-6)


def _node_loop_with_live_changes(law: str, samples: int = 26000):
    """The core objects stepped as the three nodes step them, the reference changed live."""
    from reference_gen.parameters import REFERENCE
    from reference_gen.signals import ReferenceGenerator

    config = resolve(controller=law, scenario="step")
    core = {n: config.controller[n] for n in core_group(law).names()}
    controller = make_law(core)
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    values = REFERENCE.select(config.reference)
    gen = ReferenceGenerator(values)
    changes = dict(LIVE_CHANGES)
    refs, ys, chi = np.empty((samples, 3)), np.empty(samples), 0.0
    for k in range(samples):
        if k in changes:
            assert k >= gen.settled_from, (k, gen.settled_from)
            values = {**values, **changes[k]}
            gen = gen.transition_to(values, k)
        y, v, p1, p2 = plant.state
        refs[k] = gen.at_sample(k)
        ys[k] = y
        u = controller.compute(k * 5e-4, y, v, p1, p2, *refs[k])
        if law in ("aappc", "aac"):
            d = dict(zip((name for name, _ in controller.DIAGNOSTICS), controller.diagnostics))
            chi = max(chi, abs(d["chi1"]), abs(d["chi2"]), abs(d["chi3"]))
        plant.step(u)
    return refs, ys, chi, plant


@pytest.mark.unit
@pytest.mark.parametrize("law", sorted(EDGE_GAINS))
def test_every_law_follows_live_reference_changes_without_a_fault_or_a_limit(law):
    refs, ys, chi, plant = _node_loop_with_live_changes(law)
    r, r_dot, r_ddot = refs.T
    _assert_c2(r, r_dot, r_ddot)
    limits = resolve().reference  # the transitions keep the declared limits
    assert np.abs(r_dot).max() <= limits["limits.max_velocity"]
    assert np.abs(r_ddot).max() <= limits["limits.max_acceleration"]
    assert plant.limit_samples == 0 and plant.fault is None  # no fault raised, no limit
    assert -0.04 < ys.min() and ys.max() < 0.04
    assert r[-1] == -0.03  # the last change took effect
    if law == "aappc":
        assert chi < 1.0  # every prescribed bound held (AAPPC faults otherwise)


def _graph_with_live_reference_changes(tmp_path, domain_id, launch_args, composed=False,
                                       rt_priority=0):
    """A recorded graph run; each of :data:`LIVE_CHANGES` set with ``ros2 param set``'s path
    once the controller has passed the previous change's transition. Returns the graph, its
    exit codes and the recording."""
    from rclpy.parameter import Parameter
    from test_live_tuning import Client
    from test_nodes_lockstep import Graph
    from axis_runtime import mcap_reader

    if composed:  # the three nodes in one process (launch.sh --compose), the recorder apart
        from test_composed import _composed_graph

        graph = _composed_graph(tmp_path / "run", domain_id, launch_args, rt_priority)
        plant_log = ref_log = "composed_node"
    else:
        graph = Graph(tmp_path / "run", domain_id, launch_args)
        plant_log, ref_log = "hydraulic_plant", "reference_gen"
    ros = Client(domain_id)
    try:
        graph.wait_log(plant_log, "present: starting", 30.0)
        ref = ros.client("/axis/reference_gen")
        revision = 0
        for _, changes in LIVE_CHANGES:
            # one request per change (as ros2 param load sends a file); the node counts a
            # revision per parameter and applies them together
            revision += len(changes)
            results = ros.call(ref.set_parameters([Parameter(n, value=v)
                                                   for n, v in changes.items()])).results
            assert all(x.successful for x in results), (changes, [x.reason for x in results])
            graph.wait_log(ref_log, f"parameter change (revision {revision}) "
                                  "applied from sample", 30.0)
            settled = int(re.search(r"alone from sample (\d+)", graph.log(ref_log)
                                    .rsplit(f"(revision {revision})", 1)[1]).group(1))
            assert ros.spin_until(lambda: ros.rows and ros.rows[-1][0] > settled + 200, 20.0), \
                (f"the run did not pass sample {settled + 200} (revision {revision}); last row "
                 f"{ros.rows[-1] if ros.rows else None}", graph.logs())
        codes = graph.wait(120.0)
    finally:
        ros.close()
        graph.stop()
    return graph, codes, mcap_reader.read_arrays(tmp_path / "run" / "run.mcap")


def _check_recording(graph, codes, arrays):
    from axis_common.contract import PLANT_STATUS, REFERENCE as REFERENCE_TOPIC
    from test_nodes_lockstep import unique_rows

    assert set(codes.values()) == {0}, (codes, graph.logs())
    status = arrays["/axis/" + PLANT_STATUS.name]
    last = status.data[-1]
    assert last[status.fields.index("fault")] == 0.0
    assert last[status.fields.index("limit_samples")] == 0.0
    reference = arrays["/axis/" + REFERENCE_TOPIC.name]
    rows = unique_rows(reference.data)
    r, r_dot, r_ddot = (rows[:, reference.fields.index(n)] for n in ("r", "r_dot", "r_ddot"))
    assert np.all(np.diff(rows[:, 0]) == 1.0)
    _assert_c2(r, r_dot, r_ddot)
    assert r[-1] == -0.03  # every change arrived


@pytest.mark.graph
def test_live_reference_changes_over_ros_in_lockstep_hold_every_bound(tmp_path, ros_domain_id):
    graph, codes, arrays = _graph_with_live_reference_changes(
        tmp_path, ros_domain_id, ["--controller", "aappc", "--scenario", "step",
                                  "--duration", "12",
                                  "--set", "reference_gen/transition_time=0.2"])
    # 12 s of samples, not 7: lockstep runs at the machine's pace (2100 samples/s), and under
    # the parallel phase's load the five changes, each waited for, took a clean-clone run's
    # whole 14000 samples (the last one settled at sample 14484)
    _check_recording(graph, codes, arrays)  # exit 0: AAPPC faults on a violated bound


@pytest.mark.graph
@pytest.mark.serial
def test_live_reference_changes_over_ros_in_realtime_end_without_a_fault_or_a_limit(
        tmp_path, ros_domain_id):
    # AAC on the step case: the run where a live step.high ended on the end stop 20 ms later.
    # Realtime as a user who needs it runs it (launch.sh --compose --rt-priority 20): under the
    # normal scheduler how late commands come depends on the machine's load, not on the
    # reference (with three processes one loaded rehearsal lost 10 % of the states; composed,
    # one CI run and every run beside two busy loops lost a third of them, and AAC ended on the
    # guard's velocity limit, the safety layer doing its job). A change is prepared on the
    # reference generator's side thread (axis_common.side_work): on the loop, building the new
    # generator and its transition once stalled the composed node's loop for 21 ms.
    graph, codes, arrays = _graph_with_live_reference_changes(
        tmp_path, ros_domain_id, ["--controller", "aac", "--scenario", "step",
                                  "--mode", "realtime", "--duration", "8",
                                  # transitions of 0.2 s or what the limits need: the five
                                  # changes take about 4 s of the run's 8
                                  "--set", "reference_gen/transition_time=0.2"], composed=True,
        rt_priority=20)
    _check_recording(graph, codes, arrays)


@pytest.mark.unit
def test_the_plant_and_the_reference_hold_the_same_stroke_limits():
    assert resolve(sets=["stroke.position_max=0.03"]).reference["stroke.position_max"] == 0.03
    with pytest.raises(ParamError) as info:
        resolve(sets=["hydraulic_plant/stroke.position_max=0.03"])
    assert "'stroke.position_max' differs between hydraulic_plant" in str(info.value)
