"""Managed (lifecycle) nodes: the plant and the controller as ``rclpy.lifecycle`` nodes.

Main entries: :class:`ManagedNode` (a :class:`~axis_common.node_support.NodeBase` with the
standard lifecycle state machine and services: ``~/change_state``, ``~/get_state``,
``~/get_available_states``, ``~/get_available_transitions``, ``~/get_transition_graph`` and the
``~/transition_event`` topic, served by the node's own loop), :data:`AUTOSTART` (the parameter
that says whether a node brings itself up) and :data:`TRANSITIONS` (the labels a user sends).
What each state means for the plant and the controller: docs/NODES.md, "Managed nodes".

A node subclass says what a transition means with two methods: :meth:`ManagedNode.refusal`
(``None`` or the reason the transition cannot be made now; the node logs it and the transition
fails, the state unchanged) and :meth:`ManagedNode.entered` (called once the new state holds).
Both run between two samples, on the node's loop: they must be short.
"""
from __future__ import annotations

import time

from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn

from .node_support import Interrupted, NodeBase, PeerError
from .common_params import AUTOSTART

__all__ = ["AUTOSTART", "COMMANDING", "ManagedNode", "TRANSITIONS", "STATES", "peer_states"]

#: the transitions a user sends, by label (lifecycle_msgs/Transition), and the primary states
TRANSITIONS = ("configure", "cleanup", "activate", "deactivate", "shutdown")
STATES = ("unconfigured", "inactive", "active", "finalized")
#: primary state after a successful transition (shutdown: from any primary state)
_GOAL = {"configure": "inactive", "cleanup": "unconfigured", "activate": "active",
         "deactivate": "inactive", "shutdown": "finalized"}
_WAIT_SLICE_S = 0.05
#: states (:func:`peer_states`) of a command publisher that may be commanding: active, a plain
#: node (unmanaged: it may publish at any time) or one that did not answer
COMMANDING = ("active", "plain", "no answer")


class ManagedNode(NodeBase, LifecycleNodeMixin):
    """A graph node with the standard lifecycle (``rclpy.lifecycle``).

    ``state`` is the primary state (:data:`STATES`), kept by the transition callbacks. The
    services are served wherever the node's loop spins (:class:`~axis_common.transport.NodeLoop`:
    its waits for inputs), so a transition takes effect between two samples.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        LifecycleNodeMixin.__init__(self)  # after Node's: it uses the node's handle
        self.state = "unconfigured"
        self.refused = ""  # the reason of the last transition refused
        self._quiet = False  # autostart: the two transitions are not logged one by one

    # -- what a subclass says -------------------------------------------------------------
    def refusal(self, transition: str) -> str | None:
        """Why ``transition`` cannot be made now (logged, the transition fails), or None."""
        return None

    def entered(self, transition: str, previous: str) -> None:
        """``transition`` succeeded: the node is in ``self.state`` now (was ``previous``)."""

    # -- the callbacks of rclpy.lifecycle -------------------------------------------------
    def _transition(self, transition: str) -> TransitionCallbackReturn:
        reason = self.refusal(transition)
        if reason is not None:
            self.refused = reason
            self.get_logger().warning(f"{transition} refused: {reason}")
            return TransitionCallbackReturn.FAILURE
        previous, self.state = self.state, _GOAL[transition]
        if not self._quiet:
            self.get_logger().info(f"{transition}: {previous} -> {self.state}")
        self.entered(transition, previous)
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state) -> TransitionCallbackReturn:
        return self._transition("configure")

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return self._transition("cleanup")

    def on_activate(self, state) -> TransitionCallbackReturn:
        return self._transition("activate")

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        return self._transition("deactivate")

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        return self._transition("shutdown")

    def on_error(self, state) -> TransitionCallbackReturn:
        self.get_logger().error(f"a transition raised an error in state {self.state}")
        return TransitionCallbackReturn.FAILURE  # -> finalized (rcl's error processing)

    # -- start ----------------------------------------------------------------------------
    def autostart(self, enabled: bool) -> None:
        """``lifecycle.autostart``: configure and activate now (a plain node's start);
        otherwise say that the node waits for its transitions. An activation refused
        raises :class:`~axis_common.node_support.PeerError` with the reason."""
        if enabled:
            self._quiet = True
            try:
                self.trigger_configure()
                if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                    raise PeerError(f"cannot activate (lifecycle.autostart): {self.refused}")
            finally:
                self._quiet = False
        else:
            self.get_logger().info(
                f"managed: {self.state}, waiting for the lifecycle transitions (configure, "
                f"activate: scripts/lifecycle.sh set {self.get_fully_qualified_name()} ...)")

    def wait_for_state(self, wanted: str) -> None:
        """Serve the node's events (the lifecycle services among them) until it is in
        ``wanted``; a shutdown transition meanwhile raises :class:`Interrupted`."""
        started = time.monotonic()
        while self.state != wanted:
            if self.state == "finalized":
                raise Interrupted()
            self.check_ok()
            self.loop.wait(_WAIT_SLICE_S)
        if time.monotonic() - started > 0.2:
            self.get_logger().info(f"{wanted} after {time.monotonic() - started:.2f} s")


def peer_states(node: NodeBase, topic: str, timeout_s: float = 1.0) -> dict[str, str]:
    """The primary state of every other node that publishes on ``topic``, by fully qualified
    name, asked through its ``~/get_state`` service: ``"plain"`` for a node without one (not
    managed: it may publish at any time), ``"no answer"`` when it did not answer within
    ``timeout_s``. The graph as this node sees it: a node not yet discovered is not there.

    The clients live on the node's side host (:class:`~axis_common.side_work.SideWork`, whose
    thread spins them), so the node's loop only waits; it must have been started.
    """
    from lifecycle_msgs.srv import GetState

    me = node.get_fully_qualified_name()
    states: dict[str, str] = {}
    for info in node.get_publishers_info_by_topic(topic):
        namespace, name = info.node_namespace, info.node_name
        full = namespace.rstrip("/") + "/" + name
        if full == me or full in states:
            continue
        try:
            services = node.get_service_names_and_types_by_node(name, namespace)
        except Exception:  # noqa: BLE001 - gone meanwhile
            continue
        service = full + "/get_state"
        if not any(s == service for s, _types in services):
            states[full] = "plain"
            continue
        states[full] = _ask_state(node, GetState, service, timeout_s)
    return states


def _ask_state(node: NodeBase, srv_type, service: str, timeout_s: float) -> str:
    """One ``GetState`` answer's label (asked again every 0.25 s: a new client's first
    answers can be lost until the service has matched it), or ``"no answer"``."""
    import threading

    host = node.side.host
    client = host.create_client(srv_type, service)
    try:
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0.0:
            done = threading.Event()
            future = client.call_async(srv_type.Request())
            future.add_done_callback(lambda _f: done.set())
            if done.wait(min(0.25, remaining)) and future.result() is not None:
                return future.result().current_state.label
        return "no answer"
    finally:
        host.destroy_client(client)
