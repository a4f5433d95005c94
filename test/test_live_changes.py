"""Every node applies an acknowledged live change at the sample it states, and nothing else.

A recorded lockstep run of the whole graph (real processes, real DDS); while it runs, this
process changes one parameter of each node the way ``ros2 param set`` does (the reference's
``step.high``, the plant's ``load_force.offset``, the controller's ``k1``) and tries a refused
one (``step.high`` beyond the stroke). The law is AAC. A new ``step.high`` takes effect through
the reference generator's C2 transition from the sample it states (before it, the old
reference bit for bit; docs/ARCHITECTURE.md, "Transitions and limits"). Each node logs the
first sample of its new values and
stamps its rows with ``param_revision``. The proof that the signals changed exactly there, and
that the refused value changed nothing: an in-process replica that applies the three accepted
changes at the stated samples (and only those) gives the recorded y and u bit for bit.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("rclpy")

from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402

from axis_runtime.config import resolve  # noqa: E402
from axis_runtime.mcap_reader import read_arrays  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402
from hydraulic_plant.model import HydraulicPlant  # noqa: E402
from hydraulic_plant.parameters import PLANT_CORE  # noqa: E402
from ppc_controller.registry import core_group, make_law  # noqa: E402
from reference_gen.parameters import REFERENCE  # noqa: E402
from reference_gen.signals import ReferenceGenerator  # noqa: E402
from test_live_tuning import Client  # noqa: E402
from test_nodes_lockstep import Graph, unique_rows  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.slow]

#: long enough that the changes land inside the run on a fast machine (3-10x real time); the
#: run is ended sooner, once they have taken effect, by the plant's shutdown transition
DURATION = 20.0
CHANGES = {  # node -> (parameter, typed value, the value ros2 param set would send)
    "reference_gen": ("step.high", 0.0195, "0.0195"),
    "hydraulic_plant": ("load_force.offset", 350.0, "350"),
    "ppc_controller": ("k1", 480.0, "480"),
}
_APPLIED = re.compile(r"parameter change \(revision 1\) applied from sample (\d+)")


def _applied_from(graph: Graph, node: str) -> int:
    found = _APPLIED.findall(graph.log(node))
    assert len(found) == 1, graph.log(node)
    return int(found[0])


def _replica(config, samples: int, at: dict[str, int]):
    """The closed loop with each change applied where its node says it was."""
    T = config.controller["sample_time"]
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    law = make_law(config.controller)
    name, value, _ = CHANGES["reference_gen"]
    gen = ReferenceGenerator(REFERENCE.select(config.reference)).transition_to(
        dict(REFERENCE.select(config.reference), **{name: value}), at["reference_gen"])
    name, value, _ = CHANGES["hydraulic_plant"]
    new_plant = dict(PLANT_CORE.select(config.plant), **{name: value})
    name, value, _ = CHANGES["ppc_controller"]
    core = core_group(config.controller["controller_type"]).names()
    new_law = {n: v for n, v in dict(config.controller, **{name: value}).items() if n in core}
    ys, us = [], []
    for k in range(samples):
        t = k * T
        y, v, p1, p2 = plant.state
        r, r_dot, r_ddot = gen.evaluate(t)
        if k == at["ppc_controller"]:
            law.update_params(new_law)  # before compute at k (the node: take_pending, compute)
        u = law.compute(t, y, v, p1, p2, r, r_dot, r_ddot)
        if k == at["hydraulic_plant"]:
            plant.update_params(new_plant)  # before the step k -> k+1
        ys.append(y)
        us.append(u)
        plant.step(u)
    return np.array(ys), np.array(us)


def _settled_from(config, at_reference: int) -> int:
    """The first sample after the reference's transition to the new step.high."""
    new_reference = dict(REFERENCE.select(config.reference), **{"step.high": 0.0195})
    return ReferenceGenerator(REFERENCE.select(config.reference)).transition_to(
        new_reference, at_reference).settled_from


def _end_run(ros: Client, graph: Graph, config) -> None:
    """Once every change took effect and the reference's transition is over (plus 0.1 s),
    end the run with the plant's shutdown transition (a finished run, sooner)."""
    assert ros.spin_until(lambda: all(_APPLIED.search(graph.log(n)) for n in CHANGES), 30.0), \
        graph.logs()
    settled = _settled_from(config, _applied_from(graph, "reference_gen"))
    if not ros.spin_until(lambda: ros.rows[-1][0] > settled + 200, 30.0):
        return  # the run ended first: it finished by itself
    client = ros.node.create_client(ChangeState, "/axis/hydraulic_plant/change_state")
    if client.wait_for_service(timeout_sec=5.0):
        request = ChangeState.Request(
            transition=Transition(id=Transition.TRANSITION_ACTIVE_SHUTDOWN))
        ros.call(client.call_async(request))


def test_each_node_applies_a_live_change_at_its_stated_sample(tmp_path, ros_domain_id):
    ros = Client(ros_domain_id)  # discovered before the run starts
    graph = Graph(tmp_path / "run", ros_domain_id, ["--duration", str(DURATION), "--controller",
                                                    "aac"])
    config = resolve("default", tmp_path / "run" / "params.yaml")
    try:
        clients = {node: ros.client(f"/axis/{node}") for node in CHANGES}
        assert ros.spin_until(lambda: len(ros.rows) > 2500, 30.0), graph.logs()
        for node, (name, value, text) in CHANGES.items():
            result = ros.set(clients[node], name, text)
            assert result.successful, (node, result.reason)
        refused = ros.set(clients["reference_gen"], "step.high", "0.5")
        assert not refused.successful and "'step.high'" in refused.reason, refused.reason
        assert ros.get(clients["reference_gen"], "step.high").double_value == 0.0195
        _end_run(ros, graph, config)
    finally:
        ros.close()
    codes = graph.wait(90.0)
    assert set(codes.values()) == {0}, (codes, graph.logs())
    at = {node: _applied_from(graph, node) for node in CHANGES}
    arrays = read_arrays(tmp_path / "run" / "run.mcap")
    status = arrays["/axis/plant_status"]
    n = int(status.data[-1, status.fields.index("k")])  # the samples the run stepped
    assert status.data[-1, status.fields.index("finished")] == 1.0
    assert all(0 < k < n for k in at.values()), at

    reference = arrays["/axis/reference"]
    rows = unique_rows(reference.data)
    revision = rows[:, reference.fields.index("param_revision")]
    np.testing.assert_array_equal(revision, (rows[:, 0] >= at["reference_gen"]).astype(float))
    diag = arrays["/axis/controller_diagnostics"]
    rev = diag.data[:, diag.fields.index("param_revision")]
    np.testing.assert_array_equal(rev, (diag.data[:, 0] >= at["ppc_controller"]).astype(float))
    assert status.data[-1, status.fields.index("param_revision")] == 1.0

    y, u = _replica(config, n, at)
    state, command = arrays["/axis/state"], arrays["/axis/valve_command"]
    states = unique_rows(state.data)
    assert np.array_equal(states[:n, state.fields.index("y")], y), "y differs from the replica"
    assert np.array_equal(command.data[:n, command.fields.index("u")], u), "u differs"
    # the changes did change the signals: r stays at or below the new step.high once the
    # transition from the stated sample is over, and the run without the changes is another run
    settled = _settled_from(config, at["reference_gen"])
    r = rows[:, reference.fields.index("r")]
    assert settled > at["reference_gen"] and rows[-1, 0] > settled
    assert r[rows[:, 0] >= settled].max() <= 0.0195
    unchanged = simulate(config, n * 5e-4)
    assert not np.array_equal(unchanged["y"], y)
