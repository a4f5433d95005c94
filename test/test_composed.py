"""The composed graph (``axis_runtime composed_node``): the three nodes on one executor, one thread.

The controller and the reference generator run callback-driven inside the plant's spin
(:mod:`axis_common.hosting`); these runs check that this changes no number (lockstep equals
``simulate.sh`` bit for bit, with the computational delay, its compensation, the sensor model
and the estimated velocity on, so the whole front end) and that a realtime run ends cleanly.
The recorder is a process of its own, as under ``launch.sh --compose``. A third test checks the
mechanism itself in this process (shared executor, a hosted node's callback and its end).
"""
from __future__ import annotations

import re
import subprocess
import time

import pytest

from ros_helpers import resolve_executable
from axis_runtime.launch_processes import rt_prefix

pytest.importorskip("rclpy")

from test_command_delay import SENSORS  # noqa: E402
from test_nodes_lockstep import Graph, check_identical  # noqa: E402

pytestmark = pytest.mark.graph


def _composed_graph(out, domain_id: int, launch_args: list[str], rt_priority: int = 0) -> Graph:
    """The recorder (Graph's) plus one composed_node process with the run's parameters, under
    SCHED_FIFO at ``rt_priority`` when it is not 0 (as ``launch.sh --rt-priority`` runs it)."""
    graph = Graph(out, domain_id, launch_args, nodes=("recorder",))
    argv = [*rt_prefix("axis_runtime", "composed_node", rt_priority),
            resolve_executable("axis_runtime", "composed_node"), "--ros-args", "--params-file",
            str(graph.params)]
    with open(graph.out / "composed_node.log", "w") as log:
        graph.procs["composed_node"] = subprocess.Popen(
            argv, env=graph.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return graph


def _sets(*names: str) -> list[str]:
    return [a for s in names for a in ("--set", s)]


def test_composed_lockstep_with_delay_and_front_end_equals_simulate_bit_for_bit(tmp_path,
                                                                               ros_domain_id):
    out = tmp_path / "run"
    graph = _composed_graph(out, ros_domain_id, ["--duration", "0.5"] + _sets(
        "hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1", *SENSORS))
    codes = graph.wait(90.0)
    assert set(codes.values()) == {0}, graph.logs()
    assert check_identical(out, graph.config, 0.5) > 0
    log = graph.log("composed_node")
    assert "answered 1001 states (ignored 0 repeated, 0 never arrived" in log, log


@pytest.mark.serial  # a realtime run
def test_composed_realtime_run_finishes_without_fault(tmp_path, ros_domain_id):
    """1 s realtime, the fault-tolerant set-up of test_realtime.py (AAC holding r = 0, 0.2 V):
    every node ends with 0, the plant's report is complete."""
    graph = _composed_graph(tmp_path / "run", ros_domain_id, [
        "--mode", "realtime", "--duration", "1", "--controller", "aac", "--scenario",
        "constant"] + _sets("ppc_controller/valve_command_limit=0.2"))
    codes = graph.wait(60.0)
    assert codes == {"recorder": 0, "composed_node": 0}, graph.logs()
    log = graph.log("composed_node")
    match = re.search(r"run finished: samples=2000 .* late=(\d+) missing=(\d+)", log)
    assert match, log
    assert "plant finished at sample 2000: answered" in log, log
    assert "published" in log and "error" not in log.lower(), log
    print(f"composed realtime 1 s: late {match.group(1)}, missing {match.group(2)}")


def test_nodes_on_one_shared_executor_answer_inside_the_drivers_spin(ros_domain_id):
    """transport + hosting in process: a 'controller' node answers each 'state' in its
    callback, inside the 'plant' loop's own take (one thread); a handler's exception ends
    that node with its exit status instead of leaving the spin; closing it leaves the other
    node on the executor."""
    import threading

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray
    from axis_common.contract import STATE
    from axis_common.hosting import Hosting
    from axis_common.node_support import EXIT_PEER, PeerError
    from axis_common.transport import NodeLoop, lockstep_qos, new_executor

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    qos, codec = lockstep_qos(10), RawArray(STATE)
    plant, ctrl = Node("plant", context=context), Node("ctrl", context=context)
    executor = new_executor(context)
    loops = [NodeLoop(plant, executor), NodeLoop(ctrl)]
    loops[1].share(executor)  # from its own executor onto the shared one
    state_pub = plant.create_publisher(Float64MultiArray, "/c/state", qos)
    cmd_pub = ctrl.create_publisher(Float64MultiArray, "/c/cmd", qos)
    cmd_in, state_in = loops[0].inbox(Float64MultiArray, "/c/cmd", qos), \
        loops[1].inbox(Float64MultiArray, "/c/state", qos)
    threads = set()

    def answer():
        threads.add(threading.get_ident())
        while (buf := state_in.take()) is not None:
            values = codec.decode(buf)
            if values[0] < 0:
                raise PeerError("told to stop")
            cmd_pub.publish(codec.encode(values))
        return None

    hosting = Hosting(ctrl, [(state_in, answer)], lambda: None, 0.05, lambda: None)
    try:
        deadline = time.monotonic() + 20.0
        while state_pub.get_subscription_count() < 1 or cmd_in.publisher_count() < 1:
            assert time.monotonic() < deadline, "no match inside the process"
            loops[0].wait(0.05)
        for k in range(200):
            state_pub.publish(codec.encode([float(k), 0.0, 1.0, 2.0, 3.0, 4.0, 1.0]))
            buf = loops[0].take(cmd_in, 2.0)
            assert buf is not None and codec.decode(buf)[0] == k
        assert threads == {threading.get_ident()}  # answered in this thread's spin
        state_pub.publish(codec.encode([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))
        assert loops[0].take(cmd_in, 0.3) is None  # no exception came out of the spin
        assert hosting.exit_code == EXIT_PEER and not hosting.running
        loops[1].close()
        ctrl.destroy_node()
        loops[0].spin_for(0.1)  # the executor still serves the plant
        assert loops[0].ok()
    finally:
        loops[0].close()
        executor.shutdown(timeout_sec=0.5)
        plant.destroy_node()
        rclpy.try_shutdown(context=context)
