"""The graph's three nodes in one process, on one executor: ROS 2's composition pattern.

``ros2 run axis_runtime composed_node --ros-args --params-file params.yaml`` (what
``scripts/launch.sh --compose`` starts). Main entry: :func:`main` (reference generator,
controller and plant in one context on one EventsExecutor and one thread; the plant's loop
drives it). Why one thread, the end of a run and the exit status: docs/ARCHITECTURE.md, "The
composed graph".
"""
from __future__ import annotations

import faulthandler
import gc
import sys
import time
from typing import NoReturn

from axis_common.node_support import (EXIT_FAULT, EXIT_INTERRUPTED, arm_parent_death,
                                      end_process, guarded_run, init_ros, log_line, teardown)
from axis_common.paramspec import ParamError
from axis_common.common_params import AUTOSTART
from axis_common.ros_params import EXIT_BAD_PARAMETERS, startup_error
from axis_common.side_work import hold_gil_briefly
from axis_common.transport import new_executor
from hydraulic_plant.plant_node import PlantNode
from ppc_controller.controller_node import ControllerNode
from reference_gen.reference_node import ReferenceNode

__all__ = ["NODES", "main"]

NAME = "composed_node"
#: built in this order (the plant last, as launch.sh starts them)
NODES = (ReferenceNode, ControllerNode, PlantNode)
_PLANT_GRACE_S = 1.0  # after the plant's loop: then it is closed if the others still wait


def _build(nodes: list) -> int:
    """Build every node into ``nodes``; 0, or the exit status of the first that fails."""
    for cls in NODES:
        try:
            nodes.append(cls())
            if nodes[-1].has_parameter(AUTOSTART.name) and \
                    not nodes[-1].get_parameter(AUTOSTART.name).value:
                raise ParamError(f"{nodes[-1].get_fully_qualified_name()}: "
                                 f"{AUTOSTART.name} = false needs the nodes in their own "
                                 f"processes (launch.sh --managed), not the composed graph")
        except ParamError as exc:
            return startup_error(exc, NAME)
    return 0


def _first_failure(results: list[tuple[float, str, int]]) -> int:
    """130 if any node was interrupted, else the first non-zero status in time (logged with
    the node's name), else 0."""
    if any(code == EXIT_INTERRUPTED for _, _, code in results):
        return EXIT_INTERRUPTED
    failed = sorted(r for r in results if r[2] != 0)
    if not failed:
        return 0
    _, name, code = failed[0]
    log_line(None, "error", f"node {name} ended with status {code}; the composed graph exits "
                            f"with it", NAME)
    return code


def _run_hosted(nodes: list, executors: list) -> int:
    """One executor, one thread: the plant's loop here, the other two hosted on its executor."""
    plant = nodes[-1]
    executor = new_executor(plant.context)
    executors.append(executor)
    for node in nodes:
        node.loop.share(executor)
    hosted = [node.host() for node in nodes[:-1]]
    code = guarded_run(plant, plant.get_name())
    results = [(time.monotonic(), plant.get_name(), code)]
    _serve_until_ended(executor, plant, hosted, nodes)
    results += [(h.ended_at, h.name, h.conclude()) for h in hosted]
    return _first_failure(results)


def _serve_until_ended(executor, plant, hosted: list, nodes: list) -> None:
    """After the plant's loop: serve the executor until every hosted node has ended (their
    timers hold their timeouts); the plant is closed after ``_PLANT_GRACE_S`` if they still
    wait, so that they see it gone, as in separate processes."""
    grace = time.monotonic() + _PLANT_GRACE_S
    while any(h.running for h in hosted):
        if plant in nodes and time.monotonic() > grace:
            nodes.remove(plant)
            plant.close()
        try:
            if plant.context.ok():
                executor.spin_once(timeout_sec=0.05)
                continue
        except Exception:  # noqa: BLE001 - the executor ends when the context is shut down
            if plant.context.ok():
                raise
        for h in hosted:  # interrupted: their callbacks may never come again
            h.end(EXIT_INTERRUPTED)
        return


def main(args: list[str] | None = None) -> NoReturn:
    """Console-script entry point ``composed_node``: as ``node_support.run_node``, the process
    ends with the status right after the teardown (``end_process``)."""
    faulthandler.enable()
    hold_gil_briefly()  # the side threads let the loop have the GIL within 0.1 ms
    arm_parent_death()
    if not init_ros(args, NAME):
        end_process(EXIT_BAD_PARAMETERS)
    nodes: list = []
    executors: list = []
    code = EXIT_FAULT
    try:
        code = _build(nodes)
        if code == 0:
            for node in nodes:
                node.side.start()
            gc.collect()
            gc.freeze()  # as run_node does: the start-up objects stay out of the collector
            code = _run_hosted(nodes, executors)
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    finally:
        teardown(nodes, NAME, code, executors)
    end_process(code)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
