"""The hand-made lean wait-set loop on rclpy's private layer, kept for benchmarks only.

This is the transport the nodes used up to revision 53d0361: ``rclpy.impl.implementation_
singleton.rclpy_implementation`` (``WaitSet``, ``Subscription.take_message``,
``Service.service_take_request``). The nodes now use rclpy's public API
(``axis_common.transport``: raw subscriptions and ``publish(bytes)`` on the EventsExecutor);
``scripts/bench_transport.py`` measures both side by side. Not part of any package: private
rclpy APIs are not allowed under src/.
"""
from __future__ import annotations

import contextlib
import time
from collections import deque
from typing import Any, Iterable

__all__ = ["LeanSubscriber", "LeanWaiter", "fast_publisher"]


def fast_publisher(publisher) -> Any:
    """``publisher.handle.publish_raw``: publish serialized bytes without rclpy's checks."""
    return publisher.handle.publish_raw


class LeanSubscriber:
    """A subscription that is read with ``take_message`` instead of being spun.

    Parameters
    ----------
    node : rclpy.node.Node
    msg_type : message class
    topic : str
    qos : QoSProfile
    raw : bool
        Take serialized bytes instead of a message.
    register : bool
        True (default): created with ``node.create_subscription``, so it is listed, counted and
        destroyed with the node; should an executor spin the node anyway, its callback only
        queues the message for :meth:`take`. False: created with the low-level
        ``_rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())``, invisible
        to executors (for a node whose other entities an executor serves); :meth:`destroy` it.
    """

    def __init__(self, node, msg_type, topic: str, qos, raw: bool = False,
                 register: bool = True) -> None:
        self.msg_type = msg_type
        self.raw = raw
        self._queued: deque = deque()
        self.subscription = None
        if register:
            self.subscription = node.create_subscription(msg_type, topic, self._enqueue, qos,
                                                         raw=raw)
            self.handle = self.subscription.handle
        else:
            from rclpy.impl.implementation_singleton import rclpy_implementation
            from rclpy.type_support import check_is_valid_msg_type

            check_is_valid_msg_type(msg_type)
            with node.handle:
                self.handle = rclpy_implementation.Subscription(
                    node.handle, msg_type, topic, qos.get_c_qos_profile())
        self._node = node
        self._take = self.handle.take_message
        self.taken = 0

    def _enqueue(self, msg) -> None:
        self._queued.append(msg)

    def destroy(self) -> None:
        """Destroy the subscription (a registered one through the node)."""
        if self.subscription is not None:
            self._node.destroy_subscription(self.subscription)
        else:
            self.handle.destroy_when_not_in_use()

    @property
    def topic(self) -> str:
        return self.handle.get_topic_name()

    def take(self) -> Any | None:
        """The oldest received message, or ``None`` if there is none (never blocks)."""
        if self._queued:  # only if an executor spun the node anyway
            self.taken += 1
            return self._queued.popleft()
        got = self._take(self.msg_type, self.raw)
        if got is None:
            return None
        self.taken += 1
        return got[0]

    def take_latest(self) -> Any | None:
        """Drain the queue and return the newest message (or ``None``)."""
        last = None
        while (msg := self.take()) is not None:
            last = msg
        return last

    def publisher_count(self) -> int:
        return self.handle.get_publisher_count()


class LeanWaiter:
    """A reused wait set over lean subscriptions, the node's services and two guard conditions.

    Parameters
    ----------
    node : rclpy.node.Node
    serve_services : bool
        Serve the node's services (parameter services among them) from the same wait set.
    service_period_s : float
        :meth:`take` polls the services at least this often even when it never has to wait
        (a lockstep loop waits every sample anyway, and then serves them at no extra cost).

    Use it as a context manager, or call :meth:`close` before ``node.destroy_node()``.
    """

    def __init__(self, node, serve_services: bool = True, service_period_s: float = 5e-3) -> None:
        from rclpy.guard_condition import GuardCondition
        from rclpy.impl.implementation_singleton import rclpy_implementation
        from rclpy.signals import SignalHandlerGuardCondition

        self._rclpy = rclpy_implementation
        self.node = node
        self.context = node.context
        self.serve_services = serve_services
        self.service_period_s = service_period_s
        self.services_served = 0
        self.service_errors = 0
        self._subs: list[LeanSubscriber] = []
        self._services: list = []
        self._sigint_gc = SignalHandlerGuardCondition(self.context)
        self._wake_gc = GuardCondition(None, None, self.context)
        self._stack = contextlib.ExitStack()
        self._wait_set = None
        self._n_services_seen = -1
        self._last_service_poll = time.monotonic()
        self._closed = False
        self._context_ok = self.context.handle.ok
        self._waits = 0
        self._rebuild()

    # -- set-up ---------------------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, qos, raw: bool = False) -> LeanSubscriber:
        """Create a :class:`LeanSubscriber` on the node and add it to this wait set."""
        sub = LeanSubscriber(self.node, msg_type, topic, qos, raw=raw)
        self.add(sub)
        return sub

    def add(self, sub: LeanSubscriber) -> None:
        """Add an existing :class:`LeanSubscriber` (of the same node's context)."""
        self._subs.append(sub)
        self._rebuild()

    def refresh(self) -> None:
        """Pick up services created on the node after this waiter (done automatically too)."""
        self._rebuild()

    def _rebuild(self) -> None:
        if self._closed:
            raise RuntimeError("LeanWaiter is closed")
        self._stack.close()
        self._stack = contextlib.ExitStack()
        services = list(self.node.services) if self.serve_services else []
        self._n_services_seen = len(services)
        stack = self._stack
        stack.enter_context(self.context.handle)
        for sub in self._subs:
            stack.enter_context(sub.handle)
        for srv in services:
            stack.enter_context(srv.handle)
        stack.enter_context(self._sigint_gc.handle)
        stack.enter_context(self._wake_gc.handle)
        self._services = services
        self._sub_handles = tuple(s.handle for s in self._subs)
        self._srv_handles = tuple(s.handle for s in services)
        self._gc_handles = (self._sigint_gc.handle, self._wake_gc.handle)
        self._wait_set = self._rclpy.WaitSet(len(self._sub_handles), len(self._gc_handles), 0, 0,
                                             len(self._srv_handles), 0, self.context.handle)

    # -- waiting --------------------------------------------------------------------------
    def ok(self) -> bool:
        """False once the context is shut down (Ctrl-C, ``rclpy.shutdown``) or after close."""
        return not self._closed and self._context_ok()

    def wait(self, timeout_s: float | None) -> bool:
        """Wait until a subscription has data, a service request came, a wake or the timeout.

        Service requests are answered before returning. Returns True if at least one
        subscription has a message ready. Level-triggered: a message left untaken makes the
        next wait return at once. ``timeout_s`` None waits forever, 0 polls. A wait that times
        out costs about 0.1 ms on a loaded 2-core VM even with ``timeout_s = 0`` (the
        scheduler, not rcl): poll only when needed.
        """
        if self._wait(self._sub_handles, timeout_s):
            return True
        return any(s._queued for s in self._subs)

    def _wait(self, sub_handles: tuple, timeout_s: float | None) -> bool:
        ws = self._wait_set
        ws.clear_entities()
        add_sub = ws.add_subscription
        for h in sub_handles:
            add_sub(h)
        if self._srv_handles:
            add_srv = ws.add_service
            for h in self._srv_handles:
                add_srv(h)
        for h in self._gc_handles:
            ws.add_guard_condition(h)
        ws.wait(-1 if timeout_s is None else max(0, int(timeout_s * 1e9)))
        if self._srv_handles:
            self._last_service_poll = time.monotonic()
            if ws.get_ready_entities("service"):
                self._serve_ready(ws)
        self._waits += 1
        if self.serve_services and not self._waits & 1023 and \
                self._n_services_seen != _count(self.node.services):
            self._rebuild()  # a service was added to the node: include it from now on
            return True  # indices changed; let the caller just try its takes
        for i in range(len(sub_handles)):
            if ws.is_ready("subscription", i):
                return True
        return False

    def take(self, sub: LeanSubscriber, timeout_s: float | None) -> Any | None:
        """Take the next message of ``sub``, waiting up to ``timeout_s`` (None: forever).

        Waits on ``sub`` alone (plus services and guard conditions), so messages queued on the
        waiter's other subscriptions neither wake nor disturb it; take those with their own
        :meth:`take` / :meth:`LeanSubscriber.take`. Returns ``None`` on timeout or shutdown
        (Ctrl-C wakes the wait; rclpy's handler then raises ``KeyboardInterrupt`` as usual).
        """
        msg = sub.take()
        if msg is not None:
            if self._srv_handles and \
                    time.monotonic() - self._last_service_poll > self.service_period_s:
                self._wait((), 0.0)  # the loop never waits: poll the services now and then
            return msg
        if sub not in self._subs:
            self.add(sub)
        handles = (sub.handle,)
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while self.ok():
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0.0:
                return None
            self._wait(handles, remaining)
            msg = sub.take()
            if msg is not None:
                return msg
        return None

    def spin_for(self, duration_s: float) -> None:
        """Only serve services for ``duration_s`` (data stays queued): for idle phases."""
        deadline = time.monotonic() + duration_s
        while self.ok() and (remaining := deadline - time.monotonic()) > 0.0:
            self._wait((), remaining)

    def wake(self) -> None:
        """Make a concurrent :meth:`wait` return (thread-safe)."""
        self._wake_gc.trigger()

    def _serve_ready(self, ws) -> None:
        for i, srv in enumerate(self._services):
            if not ws.is_ready("service", i):
                continue
            try:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
                if header is None:
                    continue
                response = srv.callback(request, srv.srv_type.Response())
                if not isinstance(response, srv.srv_type.Response):  # e.g. an async callback
                    getattr(response, "close", lambda: None)()
                    raise TypeError(f"callback returned {type(response).__name__}; only "
                                    "synchronous service callbacks are served here")
                srv.send_response(response, header)
                self.services_served += 1
            except Exception as exc:  # a bad request must not stop the loop
                self.service_errors += 1
                self.node.get_logger().error(f"service {srv.srv_name} failed: {exc!r}")

    # -- tear-down ------------------------------------------------------------------------
    def close(self) -> None:
        """Release the handles (call before ``node.destroy_node()``)."""
        if self._closed:
            return
        self._closed = True
        self._stack.close()
        self._wait_set = None
        for gc in (self._sigint_gc, self._wake_gc):
            with contextlib.suppress(Exception):
                gc.destroy()

    def __enter__(self) -> "LeanWaiter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _count(items: Iterable) -> int:
    return sum(1 for _ in items)
