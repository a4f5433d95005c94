#!/usr/bin/env python3
"""Test node: lean-loop echo of ``/axis/state``-layout arrays, refusing bad messages.

Takes ``/echo/in`` with :class:`axis_common.transport.LeanWaiter` (no executor), validates
each message with :func:`check_array` against the ``STATE`` contract (one row), republishes a
valid one unchanged on ``/echo/out`` and, for an invalid one, logs the reason and publishes it on
``/echo/errors`` (std_msgs/String) -- and keeps running. The node's parameter services are served
from the same wait set. Prints ``READY`` when set up; stop with SIGINT (exit status 0).
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String

from axis_common.contract import STATE
from axis_common.transport import (LeanWaiter, check_array, fast_publisher, lockstep_qos,
                                       make_array_message, pack, unpack)


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv)
    node = Node("echo")
    node.declare_parameter("gain", 1.0)
    qos = lockstep_qos(10)
    out = make_array_message(STATE, 1)
    publish = fast_publisher(node.create_publisher(Float64MultiArray, "/echo/out", qos))
    errors = node.create_publisher(String, "/echo/errors", 10)
    with LeanWaiter(node) as waiter:
        sub = waiter.subscribe(Float64MultiArray, "/echo/in", qos)
        print("READY", flush=True)
        try:
            while waiter.ok():
                msg = waiter.take(sub, 0.05)
                if msg is None:
                    continue
                problem = check_array(msg, STATE, rows=1)
                if problem:
                    node.get_logger().error(f"ignored message: {problem}")
                    errors.publish(String(data=problem))
                    continue
                publish(pack(out, unpack(msg)))
        except KeyboardInterrupt:
            pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
