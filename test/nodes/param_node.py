#!/usr/bin/env python3
"""Test node: the controller's parameter group served from a lean 2 kHz-style loop.

Declares ``ppc_controller.parameters.CONTROLLER_CORE`` with
:func:`axis_common.ros_params.declare_group` (start-up values from ``--ros-args
--params-file``/``-p`` are validated: an invalid one exits with status 2), keeps a
:class:`~axis_common.ros_params.LiveParameters` snapshot and runs the loop the real nodes
run: the node's :class:`~axis_common.transport.NodeLoop` serving one event at a time with a
0.5 ms timeout (the parameter services among them) and :meth:`LiveParameters.take_pending`
between two "samples". Every applied snapshot
is printed as one JSON line on stdout; ``READY`` is printed once the services are up.

Usage: ``param_node.py [--ros-args -r __node:=NAME --params-file FILE ...]``; stop with SIGINT.
"""
from __future__ import annotations

import json
import sys

import rclpy
from rclpy.node import Node

from axis_common.ros_params import LiveParameters, ParamError, startup_error
from axis_common.ros_params import node_options
from axis_common.transport import NodeLoop
from ppc_controller.parameters import CONTROLLER_CORE


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv)
    node = Node(CONTROLLER_CORE.node_name, **node_options())
    try:
        live = LiveParameters(node, CONTROLLER_CORE)
    except ParamError as exc:
        name = node.get_name()
        node.destroy_node()
        rclpy.try_shutdown()
        return startup_error(exc, name)

    def on_change(values: dict, changed: frozenset) -> None:
        print(json.dumps({"revision": live.applied_revision, "changed": sorted(changed),
                          "values": {n: values[n] for n in sorted(changed)}}), flush=True)

    live.on_change = on_change
    print(json.dumps({"startup": {n: live.values[n] for n in ("k1", "controller_type",
                                                               "phi1_initial")}}), flush=True)
    with NodeLoop(node) as loop:
        print("READY", flush=True)
        try:
            while loop.ok():
                loop.wait(5e-4)
                live.take_pending()  # between two samples
        except KeyboardInterrupt:  # rclpy's SIGINT handler wakes the wait, then raises this
            pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
