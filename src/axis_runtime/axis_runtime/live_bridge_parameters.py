"""Declaration of every live-bridge parameter (one ``ParamSpec`` each; no rclpy).

Declared with :func:`axis_common.ros_params.declare_group` like every node's; all structural
(``read_only``): the server and its channels are set up once, on 127.0.0.1 only.
"""
from __future__ import annotations

from axis_common.paramspec import ParamGroup, ParamSpec

__all__ = ["LIVE_BRIDGE", "LIVE_BRIDGE_SPECS", "DEFAULT_PORT", "HOST"]

#: The Foxglove WebSocket default port.
DEFAULT_PORT = 8765
#: Where the server listens (never another interface).
HOST = "127.0.0.1"

LIVE_BRIDGE_SPECS = (
    ParamSpec("port", DEFAULT_PORT, "1",
              f"TCP port of the Foxglove WebSocket server on {HOST}; 0 = any free port (the "
              f"one taken is logged)", min=0, max=65535, read_only=True),
    ParamSpec("topics", "", "",
              "Comma-separated topics to serve, the recorder's rules: a relative name is "
              "resolved in the bridge's namespace. Empty = the graph's topics there (state, "
              "reference, valve_command, controller_diagnostics, plant_log, plant_status, "
              "sample_clock), "
              "/parameter_events and /rosout. Any other topic (except /clock) needs its type: "
              "name=pkg/msg/Type", read_only=True),
    ParamSpec("queue_depth", 1000, "1",
              "keep_last depth of every subscription (best effort, volatile): messages a "
              "subscription buffers between two reads; older ones are dropped, never waited "
              "for", min=1, max=1000000, read_only=True),
    ParamSpec("read_period", 0.01, "s",
              "Minimum wall time between two reads of the subscription queues: messages "
              "accumulate meanwhile, so the bridge wakes ~100 times per second instead of "
              "once per message (CPU on the shared cores)", min=0.0, max=0.5, read_only=True),
    ParamSpec("nice", 19, "1",
              "Niceness added to every thread of the bridge (DDS, Python, WebSocket server) at "
              "start-up: the viewer gets the CPU the graph leaves, so a viewed lockstep run "
              "keeps more of its throughput (a starved bridge drops messages: best effort); "
              "0 = the graph's priority", min=0, max=19, read_only=True),
    ParamSpec("message_backlog", 1024, "1",
              "Messages buffered per WebSocket client; when a client reads too slowly the "
              "oldest are dropped", min=1, max=1000000, read_only=True),
)

LIVE_BRIDGE = ParamGroup("live_bridge", LIVE_BRIDGE_SPECS,
                         title="Live bridge node (Foxglove WebSocket, localhost)")
