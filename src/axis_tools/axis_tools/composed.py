"""The graph's three nodes in one process: ROS 2's composition pattern for the realtime loop.

``ros2 run axis_tools composed_node --ros-args --params-file params.yaml [-r __ns:=/axis]``
(``scripts/launch.sh --compose`` starts it in place of the three node processes).

The reference generator, the controller and the plant are built in one rclpy context, from the
same parameter file (each node takes its own ``/**/node`` section), and each runs its own loop
(:meth:`run`, unchanged) in a thread of this process. The nodes still talk over their topics
(``state``, ``valve_command``, ``reference``, ...): every message is published and taken as in
separate processes, and a recorder or ``ros2 topic echo`` outside sees the same graph. What
changes is the path of a message: Fast DDS delivers between the nodes of one participant inside
the process (no shared-memory segment, no receive thread, no second process to wake on the
other core), which is what the realtime loop's round trip (state k out, command k in) spends
its time on when the nodes are separate. Measured by ``scripts/bench_lockstep.sh`` (variants
``realtime:composed`` against ``realtime``).

Exit status: that of the first node to end with a non-zero status (logged with its name), else
0. SIGINT / SIGTERM stop every node (130). Interaction with the launcher (parent-death signal)
is that of a single node (:func:`axis_common.node_support.arm_parent_death`).
"""
from __future__ import annotations

import faulthandler
import gc
import signal
import sys
import threading
import time

import rclpy

from axis_common.node_support import (EXIT_FAULT, EXIT_INTERRUPTED, arm_parent_death,
                                      guarded_run, log_line, teardown)
from axis_common.paramspec import ParamError
from axis_common.ros_params import EXIT_BAD_PARAMETERS, startup_error
from hydraulic_plant.plant_node import PlantNode
from ppc_controller.controller_node import ControllerNode
from reference_gen.reference_node import ReferenceNode

__all__ = ["NODES", "main"]

NAME = "composed_node"
#: built in this order (the plant last, as launch.sh starts them)
NODES = (ReferenceNode, ControllerNode, PlantNode)


def _build(nodes: list) -> int:
    """Build every node into ``nodes``; 0, or the exit status of the first that fails."""
    for cls in NODES:
        try:
            nodes.append(cls())
        except ParamError as exc:
            return startup_error(exc, NAME)
    return 0


def _run_all(nodes: list) -> int:
    """Each node's loop in its own thread; the first non-zero status (in time), else 0."""
    results: list[tuple[float, str, int]] = []

    def run(node) -> None:
        code = guarded_run(node, node.get_name())
        results.append((time.monotonic(), node.get_name(), code))

    threads = [threading.Thread(target=run, args=(node,), name=node.get_name(), daemon=True)
               for node in nodes]
    for thread in threads:
        thread.start()
    try:
        for thread in threads:
            while thread.is_alive():
                thread.join(0.2)
    except KeyboardInterrupt:  # rclpy's handler has shut the context down: the loops end
        for thread in threads:
            thread.join(5.0)
        return EXIT_INTERRUPTED
    failed = sorted(r for r in results if r[2] != 0)
    if not failed:
        return 0
    _, name, code = failed[0]
    log_line(None, "error", f"node {name} ended with status {code}; the composed graph exits "
                            f"with it", NAME)
    return code


def main(args: list[str] | None = None) -> int:
    """Console-script entry point ``composed_node``."""
    faulthandler.enable()
    arm_parent_death()
    try:
        rclpy.init(args=args)
    except Exception as exc:  # bad --ros-args
        print(f"[FATAL] [{NAME}]: cannot initialise ROS (bad --ros-args?): {exc}",
              file=sys.stderr, flush=True)
        return EXIT_BAD_PARAMETERS
    nodes: list = []
    code = EXIT_FAULT
    try:
        code = _build(nodes)
        if code == 0:
            gc.collect()
            gc.freeze()  # as run_node does: the start-up objects stay out of the collector
            code = _run_all(nodes)
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    finally:
        teardown(nodes, NAME, code)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv))
