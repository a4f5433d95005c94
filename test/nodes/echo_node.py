#!/usr/bin/env python3
"""Test node: echo of ``state``-layout arrays on the nodes' transport, refusing bad messages.

Takes ``/echo/in`` as raw bytes from an :class:`axis_common.transport.Inbox` served by the
node's :class:`~axis_common.transport.NodeLoop` (rclpy's EventsExecutor), checks each message
with :func:`axis_common.codec.decode_rows` against the ``STATE`` contract (one row),
republishes a valid one (re-encoded by :class:`~axis_common.codec.RawArray`) on ``/echo/out``
and, for an invalid one, logs the reason and publishes it on ``/echo/errors``
(std_msgs/String) -- and keeps running. The node's parameter services are served by the same
executor. Prints ``READY`` when set up; stop with SIGINT (exit status 0).
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String

from axis_common.codec import RawArray, decode_rows
from axis_common.contract import STATE
from axis_common.transport import NodeLoop, lockstep_qos


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv)
    node = Node("echo")
    node.declare_parameter("gain", 1.0)
    qos = lockstep_qos(10)
    codec = RawArray(STATE, 1)
    publish = node.create_publisher(Float64MultiArray, "/echo/out", qos).publish
    errors = node.create_publisher(String, "/echo/errors", 10)
    with NodeLoop(node) as loop:
        inbox = loop.inbox(Float64MultiArray, "/echo/in", qos)
        print("READY", flush=True)
        try:
            while loop.ok():
                buf = loop.take(inbox, 0.05)
                if buf is None:
                    continue
                rows, problem = decode_rows(buf, STATE)
                if not problem and len(rows) != 1:
                    problem = f"{STATE.name}: {len(rows)} rows, expected 1"
                if problem:
                    node.get_logger().error(f"ignored message: {problem}")
                    errors.publish(String(data=problem))
                    continue
                publish(codec.encode(rows[0]))
        except KeyboardInterrupt:
            pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
