"""Work beside the samples (docs/NODES.md): what a live change prepares off the loop equals what
the loop used to compute, the side thread waits for the loop's slack, log lines coalesce, and
the parameter services answer from the hidden host node under the node's own names."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_common.side_work import Slack
from ppc_controller.law import law_group
from ppc_controller.parameters import node_group
from ppc_controller.registry import LAWS, core_group
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator

pytestmark = pytest.mark.unit


def _core(name: str) -> dict:
    values = node_group(name).preset("default")
    values["controller_type"] = name
    return core_group(name).select(values)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_repacking_the_changed_gains_equals_packing_them_all(name):
    law, core = LAWS[name], _core(name)
    gains, vector = law.prepare(core)
    assert law.prepare(core, checked=True)[0] == gains
    changed = 0
    for param in law.PARAMS.names():
        value = core[param]
        if isinstance(value, bool) or not isinstance(value, float):
            continue
        new = dict(core, **{param: value * 1.01})
        try:
            full = law.prepare(new)
        except ParamError:  # a rule of the law (e.g. phi1_final < phi1_initial)
            continue
        again = law.TABLE.repack(gains, vector, {param: value * 1.01}, law)
        assert again[0] == full[0], param
        assert np.array_equal(again[1], full[1]), param  # bit for bit
        changed += 1
    assert changed >= 3


def test_a_valid_set_changed_equals_merged_and_refuses_what_merged_refuses():
    group = law_group(LAWS["aappc"])
    base = group.validate(group.select(_core("aappc")))
    assert group.changed(base, {"k1": 500}) == group.merged(base, {"k1": 500})
    assert isinstance(group.changed(base, {"k1": 500})["k1"], float)
    for bad in ({"k1": -1.0}, {"phi1_final": 1.0}):  # a range, a rule
        with pytest.raises(ParamError) as merged:
            group.merged(base, bad)
        with pytest.raises(ParamError) as changed:
            group.changed(base, bad)
        assert str(changed.value) == str(merged.value)


def test_a_prepared_reference_change_equals_one_made_on_the_loop():
    old = dict(REFERENCE.preset("default"), scenario="sine")
    new = dict(old, **{"sine.amplitude": old["sine.amplitude"] * 0.8})
    gen = ReferenceGenerator(old)
    prepared = gen.prepare(new)
    direct = gen.transition_to(new, 4000)
    ahead = gen.transition_to(new, 4000, prepared)
    assert ahead.transition == direct.transition and ahead.transition is not None
    assert np.array_equal(ahead.block(3990, 2000), direct.block(3990, 2000))
    # made against another running generator: not used (the change is made again)
    other = gen.transition_to(dict(old, **{"sine.frequency": 0.4}), 0)
    assert other.transition_to(new, 6000, prepared).transition == \
        other.transition_to(new, 6000).transition


def test_a_side_thread_waits_for_the_loops_slack_and_is_never_starved():
    slack = Slack()
    woke = []

    def side() -> None:
        slack.wait()
        woke.append(time.perf_counter())

    slack.open_until(time.perf_counter() - 1.0)  # a window that has passed: closed
    thread = threading.Thread(target=side)
    thread.start()
    time.sleep(0.003)
    assert not woke  # waits (MAX_WAIT_S is 10 ms)
    opened = time.perf_counter()
    slack.open_until(opened + 0.5)
    thread.join(1.0)
    assert woke and woke[0] >= opened
    # never opened again: it goes on after MAX_WAIT_S, then runs for GRANT_S
    slack.open_until(time.perf_counter() - 1.0)
    start = time.perf_counter()
    thread = threading.Thread(target=side)
    thread.start()
    thread.join(1.0)
    assert woke[1] - start >= slack.MAX_WAIT_S * 0.9
    t = time.perf_counter()
    side()  # inside the grant: at once
    assert woke[2] - t < slack.MAX_WAIT_S / 2
    slack.release()
    assert slack.until == math.inf


def test_log_lines_of_one_kind_are_coalesced_and_the_last_one_is_kept(ros_domain_id, capfd,
                                                                     monkeypatch):
    import rclpy
    from rclpy.node import Node

    from axis_common import side_work
    from axis_common.side_work import BURST_LINES, SideWork

    # the bucket refills one line per COALESCE_S of real time: with the default 0.25 s a pause
    # of this process (a loaded machine: the first logger call took that long in one run)
    # between two of the 50 calls rightly lets one more through. An hour: no pause refills it
    monkeypatch.setattr(side_work, "COALESCE_S", 3600.0)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = Node("coalescing", context=context, start_parameter_services=False)
    side = SideWork(node)
    try:
        for i in range(50):  # the thread is not started: each is written at once, coalesced
            side.log("info", f"parameter k1: {i}", "parameter k1")
        side.log("info", "another kind")
        held = capfd.readouterr().err
        # a refill (one line per 10 ms, 30 ms later) releases the newest held line
        monkeypatch.setattr(side_work, "COALESCE_S", 0.01)
        time.sleep(0.03)
        side.log("info", "parameter k1: 50", "parameter k1")
        released = capfd.readouterr().err
        side.close()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    lines = [ln for ln in held.splitlines() if "parameter k1:" in ln]
    # the first BURST_LINES at once, the rest held
    assert [ln.rsplit(": ", 1)[1] for ln in lines] == [str(i) for i in range(BURST_LINES)], held
    assert "another kind" in held
    lines = [ln for ln in released.splitlines() if "parameter k1:" in ln]
    assert len(lines) == 1 and \
        f"parameter k1: 50 (the last of {51 - BURST_LINES} such lines" in lines[0], released
    assert "parameter k1" not in capfd.readouterr().err  # nothing left for close to write


def test_the_parameter_services_answer_from_the_side_thread(ros_domain_id):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from axis_common.node_support import NodeBase
    from axis_common.ros_params import LiveParameters
    from axis_runtime.param_cli import answer, wait_until_answering
    from ppc_controller.parameters import CONTROLLER_CORE

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        rclpy.init(domain_id=ros_domain_id)  # NodeBase uses the default context
        node = NodeBase(CONTROLLER_CORE.node_name)
        live = LiveParameters(node, CONTROLLER_CORE, prepare=lambda v: v["k1"] * 2)
        node.side.start()
        client_node = rclpy.create_node("side_work_client", context=context,
                                        start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(client_node)
        client = AsyncParameterClient(client_node, node.get_fully_qualified_name())
        assert wait_until_answering(client, executor, 10.0)
        result = answer(lambda: client.set_parameters([Parameter("k1", value=400.0)]),
                        executor, 10.0, "node").results[0]
        assert result.successful, result.reason
        seen = []
        live.on_change = lambda values, changed, prepared: seen.append((changed, prepared))
        assert live.take_pending() is not None  # the loop's side: the prepared value with it
        assert seen == [(frozenset({"k1"}), 800.0)]
        names = [n for n, _ in client_node.get_node_names_and_namespaces()]
        assert CONTROLLER_CORE.node_name in names
    finally:
        node.close()
        client_node.destroy_node()
        rclpy.shutdown(context=context)
        rclpy.try_shutdown()
