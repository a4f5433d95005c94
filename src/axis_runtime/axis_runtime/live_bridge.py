"""Live bridge node: the running graph's topics over the Foxglove WebSocket protocol.

``ros2 run axis_runtime live_bridge --ros-args -r __ns:=/axis -p port:=8765`` (``launch.sh
--live [PORT]``), then open ``ws://127.0.0.1:8765`` in Foxglove. Main entry: :class:`LiveBridge`
(parameters: :mod:`axis_runtime.live_bridge_parameters`). What it serves, what it costs the graph
and its exit statuses: docs/NODES.md, "Viewing a run".
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Optional

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY, SampleTimeReader, decode_clock_ns
from axis_common.contract import JOINT_STATES, qualify
from axis_common.node_support import EXIT_FAULT, EXIT_OK, NodeBase, arm_parent_death
from axis_common.paramspec import ParamError
from axis_common.ros_params import EXIT_BAD_PARAMETERS, declare_group, startup_error
from .live_bridge_parameters import HOST, LIVE_BRIDGE
from .mcap_schema import MessageDefinitionError, ros2msg_schema
from .recorder_tf import (DESCRIPTION_TOPIC, DESCRIPTION_TYPE, TF_TOPIC, TF_TYPE,
                          AxisTransforms)
from .recording import graph_topics, message_class, parse_topics, renice

__all__ = ["LiveBridge", "SetupError", "main", "NODE_NAME", "SUBPROTOCOL", "READY_TEXT"]

NODE_NAME = LIVE_BRIDGE.node_name
#: The WebSocket subprotocol of the installed Foxglove SDK's server.
SUBPROTOCOL = "foxglove.sdk.v1"
#: Start of the log line that says the server is up (launch.sh waits for it).
READY_TEXT = "live view on ws://"
_WAIT_S = 0.05  # longest wait between two checks of the stop flag and the viewers
_BURST = 256  # most messages queued for the server before they are forwarded


class SetupError(RuntimeError):
    """The node cannot run here (the Foxglove SDK is not installed): exit status 1."""


def _foxglove():
    try:
        import foxglove
    except ImportError as exc:
        raise SetupError(f"the Foxglove SDK is not installed ({exc}); install it with "
                         f"'pip install foxglove-sdk' (requirements.txt pins it)") from None
    return foxglove


def bridge_qos(depth: int) -> QoSProfile:
    """Best effort, volatile, keep_last ``depth``: matches any publisher, never slows one."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class _Stream:
    """One served topic: its channel, its subscription while viewed, its time-stamp rule."""

    __slots__ = ("topic", "type_name", "msg_class", "kind", "channel", "sub", "times", "count")

    def __init__(self, topic: str, type_name: str, msg_class, channel) -> None:
        self.topic, self.type_name, self.msg_class, self.channel = \
            topic, type_name, msg_class, channel
        self.kind = ("array" if type_name == FLOAT64_MULTIARRAY else
                     "clock" if type_name == CLOCK_TYPE else "latest")
        self.sub = None
        self.times = SampleTimeReader()
        self.count = 0


class _Listener:
    """Foxglove server callbacks (on the server's thread): only wake the node's loop, which
    then brings the subscriptions in line with the channels' viewers."""

    def __init__(self, wake) -> None:
        self._wake = wake

    def on_subscribe(self, client, channel) -> None:
        self._wake()

    def on_unsubscribe(self, client, channel) -> None:
        self._wake()


class LiveBridge(NodeBase):
    """The bridge (docs/NODES.md, "Viewing a run"). Raises ParamError / SetupError."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.server = None
        self.streams: list[_Stream] = []
        self.axis, self.joints = None, ""  # the 3D view (_axis_view)
        try:
            self._setup()
        except BaseException:
            self.close()
            raise

    def _setup(self) -> None:
        self.values = p = declare_group(self, LIVE_BRIDGE)
        self.check_overrides()
        self.namespace = self.get_namespace()
        topics = (parse_topics(str(p["topics"]), self.namespace) if str(p["topics"]).strip()
                  else graph_topics(self.namespace))
        schemas, classes = {}, {}
        for topic, type_name in topics.items():
            try:
                schemas[topic] = ros2msg_schema(type_name)
                classes[topic] = message_class(type_name)
            except (MessageDefinitionError, ImportError) as exc:
                raise ParamError(f"parameter 'topics': {topic}: {exc}") from None
        fox = _foxglove()
        renice(int(p["nice"]), spare_prefix="")  # threads started later inherit it
        self.qos = bridge_qos(int(p["queue_depth"]))
        self.read_period = float(p["read_period"])
        self.stop_reason = ""
        self.latest_ns = 0
        self._announced_ns = -1
        self.forwarded = 0
        self.pending: list[tuple] = []
        self.context_fg = fox.Context()
        for topic, type_name in topics.items():
            schema = fox.Schema(name=type_name, encoding="ros2msg",
                                data=schemas[topic].encode("utf-8"))
            channel = fox.Channel(topic, schema=schema, message_encoding="cdr",
                                  context=self.context_fg)
            self.streams.append(_Stream(topic, type_name, classes[topic], channel))
        self._axis_view(fox, topics)
        self.server = self._start_server(fox, int(p["port"]), int(p["message_backlog"]))
        self.port = self.server.port
        self.get_logger().info(
            f"{READY_TEXT}{HOST}:{self.port} (Foxglove WebSocket, subprotocol {SUBPROTOCOL}): "
            f"{len(self.streams)} topics of {self.namespace or '/'}, subscribed while viewed")

    def _axis_view(self, fox, topics: dict) -> None:
        """With the joint states served: ``/tf`` (the rod's transform from each joint state,
        while viewed) and ``/robot_description`` (the default preset's URDF, sent to each
        new viewer), as the recorder writes them (:mod:`axis_runtime.recorder_tf`)."""
        self.joints = qualify(JOINT_STATES, self.namespace)
        self.axis = AxisTransforms({}) if self.joints in topics else None
        if self.axis is None:
            return
        self.tf_channel, self.description_channel = (
            fox.Channel(topic, schema=fox.Schema(name=type_name, encoding="ros2msg",
                                                 data=ros2msg_schema(type_name).encode()),
                        message_encoding="cdr", context=self.context_fg)
            for topic, type_name in ((TF_TOPIC, TF_TYPE), (DESCRIPTION_TOPIC, DESCRIPTION_TYPE)))
        self.description_sent = False

    def _start_server(self, fox, port: int, backlog: int):
        try:
            return fox.start_server(
                name=f"axis live bridge {self.namespace or '/'}", host=HOST, port=port,
                capabilities=[fox.Capability.Time], server_listener=_Listener(self.loop.wake),
                context=self.context_fg, message_backlog_size=backlog)
        except Exception as exc:  # noqa: BLE001 - FoxgloveError: bind failed and the like
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ParamError(f"cannot listen on ws://{HOST}:{port} (parameter 'port'): "
                             f"{why.removeprefix('FoxgloveError: ')}") from None

    # -- forwarding --------------------------------------------------------------------
    def _stamp(self, stream: _Stream, data: bytes) -> int:
        if stream.kind == "array":
            ns = stream.times(data)
        elif stream.kind == "clock":
            ns = decode_clock_ns(data)
        else:
            return self.latest_ns
        if ns is None:
            return self.latest_ns
        if ns > self.latest_ns:
            self.latest_ns = ns
        return ns

    def _on_message(self, stream: _Stream, data: bytes) -> None:
        """Subscription callback: queue the bytes, stamped with sample time, for :meth:`flush`."""
        log_time = self._stamp(stream, data)
        self.pending.append((stream.channel, data, log_time))
        stream.count += 1
        self.forwarded += 1
        if stream.topic == self.joints and self.axis is not None and \
                self.tf_channel.has_sinks():
            tf = self.axis.transform(data)
            if tf is not None:
                self.pending.append((self.tf_channel, tf, log_time))

    def flush(self) -> None:
        """Forward the queued messages unchanged, in one burst: the server's writer then wakes
        once per burst, not once per message."""
        pending, self.pending = self.pending, []
        for channel, data, log_time in pending:
            channel.log(data, log_time=log_time)

    def reconcile(self) -> None:
        """Subscribe to the topics whose channel has a viewer, drop the others."""
        axis = self.axis is not None
        if axis and self.description_channel.has_sinks() != self.description_sent:
            self.description_sent = not self.description_sent  # sent again to a new viewer
            text = self.axis.description_message() if self.description_sent else None
            if text is not None:
                self.description_channel.log(text, log_time=self.latest_ns)
        for stream in self.streams:
            wanted = stream.channel.has_sinks() or (
                axis and stream.topic == self.joints and self.tf_channel.has_sinks())
            if wanted and stream.sub is None:
                stream.sub = self.create_subscription(
                    stream.msg_class, stream.topic,
                    lambda data, s=stream: self._on_message(s, data), self.qos, raw=True)
                self.get_logger().info(f"viewed: subscribed to {stream.topic}")
            elif not wanted and stream.sub is not None:
                self.destroy_subscription(stream.sub)
                stream.sub = None
                self.get_logger().info(f"no viewer: unsubscribed from {stream.topic}")

    def drain(self) -> None:
        """Serve every event already queued at the executor, forwarding in bursts."""
        while self.loop.ok() and not self.stop_reason:
            before = self.forwarded
            self.loop.wait(0.0)
            if self.forwarded == before:
                break
            if len(self.pending) >= _BURST:
                self.flush()
        self.flush()

    def _announce_time(self) -> None:
        if self.latest_ns != self._announced_ns:
            self._announced_ns = self.latest_ns
            self.server.broadcast_time(self.latest_ns)

    def request_stop(self, reason: str) -> None:
        """Signal handlers call this: set the flag, wake the loop."""
        self.stop_reason = reason
        self.loop.wake()

    def run(self) -> int:
        loop = self.loop
        while loop.ok() and not self.stop_reason:
            self.reconcile()
            before = self.forwarded
            loop.wait(_WAIT_S)
            if self.forwarded != before:
                self.drain()
                self._announce_time()
                if self.read_period > 0.0 and not self.stop_reason:
                    time.sleep(self.read_period)
        return EXIT_OK

    def summary(self) -> str:
        counts = ", ".join(f"{s.topic} {s.count}" for s in self.streams if s.count)
        return f"forwarded {self.forwarded} messages" + (f" ({counts})" if counts else "")

    def close(self) -> None:
        """Stop the server (clients see the connection close), then the node."""
        if self.server is not None:
            try:
                self.server.stop()
            except Exception:  # noqa: BLE001
                pass
            self.server = None
        extra = (self.tf_channel, self.description_channel) if self.axis is not None else ()
        for channel in (*(stream.channel for stream in self.streams), *extra):
            try:
                channel.close()
            except Exception:  # noqa: BLE001
                pass
        super().close()


def _fatal(message: str) -> None:
    print(f"[FATAL] [{NODE_NAME}]: {message}", file=sys.stderr, flush=True)


def _build() -> tuple[Optional[LiveBridge], int]:
    try:
        return LiveBridge(), EXIT_OK
    except ParamError as exc:
        return None, startup_error(exc, NODE_NAME)
    except SetupError as exc:
        _fatal(str(exc))
    except Exception as exc:  # noqa: BLE001 - rcl / DDS errors: a message, not a traceback
        _fatal(f"cannot start: {type(exc).__name__}: {exc}")
    return None, EXIT_FAULT


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2 (argparse prints two)
        _fatal(f"{message} (parameters go after --ros-args; see --help)")
        raise SystemExit(EXIT_BAD_PARAMETERS)


def _command_line(args: Optional[list[str]]) -> Optional[int]:
    """``--help``: usage and every parameter, 0; another argument before ``--ros-args``: one
    line, 2; else None (run)."""
    from rclpy.utilities import remove_ros_args

    params = "\n".join(f"  {s.name} (default {s.default!r}): {s.full_description()}"
                       for s in LIVE_BRIDGE.specs)
    parser = _Parser(prog=NODE_NAME, formatter_class=argparse.RawDescriptionHelpFormatter,
                     usage=f"{NODE_NAME} [--ros-args [-r __ns:=/NS] [-p NAME:=VALUE ...]]",
                     description=__doc__.split("\n\n")[0],
                     epilog=f"parameters (-p NAME:=VALUE):\n{params}")
    try:
        parser.parse_args(remove_ros_args(args=sys.argv if args is None else args)[1:])
    except SystemExit as exc:
        return int(exc.code or 0)
    return None


def main(args: Optional[list[str]] = None) -> int:
    """Console-script entry point: serve until SIGINT / SIGTERM."""
    code = _command_line(args)
    if code is not None:
        return code
    arm_parent_death()  # started by launch.sh: a SIGTERM when it dies, even by SIGKILL
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - bad --ros-args
        _fatal(f"cannot initialise ROS (bad --ros-args?): {exc}")
        return EXIT_BAD_PARAMETERS
    node = None
    try:
        node, code = _build()
        if node is None:
            return code

        def on_signal(signum, _frame) -> None:
            node.request_stop(signal.Signals(signum).name)

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        node.side.start()
        node.run()
        node.get_logger().info(f"stopped ({node.stop_reason or 'shutdown'}): "
                               f"{node.summary()}")
        return EXIT_OK
    except KeyboardInterrupt:  # Ctrl-C before the handlers were installed
        return EXIT_OK
    finally:
        if node is not None:
            try:
                node.close()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
