"""The 2 kHz transport on rclpy's public API: serialized messages, one EventsExecutor per node.

Main entries: :class:`NodeLoop` (a node's loop pulls its inputs with :meth:`NodeLoop.take`,
serving the node's other events meanwhile; :meth:`NodeLoop.share` puts several nodes on one
executor) and :class:`Inbox` (a raw subscription that queues bytes). Why this executor, and how
the composed graph runs on it: docs/NODES.md, "Transport".
"""
from __future__ import annotations

import time
from collections import deque
from typing import Callable, Optional

__all__ = ["lockstep_qos", "latched_qos", "Inbox", "NodeLoop", "new_executor", "wait_acked"]

#: the longest single ``wait_for_all_acked`` call of :func:`wait_acked`: rclpy holds the GIL
#: for the whole call, so a signal's handler (SIGINT) and every other thread wait that long
ACK_SLICE_S = 0.05


def lockstep_qos(depth: int = 10):
    """Reliable, keep-last ``depth``, volatile: the QoS of every 2 kHz lockstep topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 5):
    """Reliable, transient local: a subscriber that matches late still gets the last ``depth``."""
    from rclpy.qos import DurabilityPolicy

    qos = lockstep_qos(depth)
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class Inbox:
    """A raw subscription whose callback queues the serialized messages for the loop.

    Parameters
    ----------
    node : rclpy.node.Node
    msg_type : message class
        The topic's type (only its type support is used: messages arrive as bytes).
    topic : str
        Relative names resolve in the node's namespace.
    qos : QoSProfile
    """

    def __init__(self, node, msg_type, topic: str, qos) -> None:
        self.msg_type = msg_type
        self._queue: deque = deque()
        self._notify: Optional[Callable[[], None]] = None
        append = self._queue.append

        # rclpy inspects the callback's signature: a bound builtin (deque.append) has none
        def deliver(msg) -> None:
            append(msg)
            notify = self._notify
            if notify is not None:
                notify()

        self.subscription = node.create_subscription(msg_type, topic, deliver, qos, raw=True)
        self.taken = 0

    def notify(self, fn: Optional[Callable[[], None]]) -> None:
        """Call ``fn()`` in the subscription's callback after each message is queued (a node
        driven by callbacks on a shared executor takes it from there); ``None`` stops it."""
        self._notify = fn

    def __len__(self) -> int:
        return len(self._queue)

    @property
    def topic(self) -> str:
        """Fully qualified topic name."""
        return self.subscription.topic_name

    def take(self) -> Optional[bytes]:
        """The oldest queued message, or ``None`` (never blocks, never spins)."""
        if self._queue:
            self.taken += 1
            return self._queue.popleft()
        return None

    def publisher_count(self) -> int:
        return self.subscription.get_publisher_count()


def wait_acked(publishers, timeout_s: float, ok: Callable[[], bool] = lambda: True) -> bool:
    """``wait_for_all_acked`` on every publisher, up to ``timeout_s`` in all, in slices of
    :data:`ACK_SLICE_S`; True if all were acknowledged. Stops (False) as soon as ``ok()`` is
    false (the context shut down by SIGINT / SIGTERM). One budget for all: the messages are
    all sent before the wait, so DDS delivers to every live reader during any of it, while a
    reader that never acknowledges (a stopped or killed process, still matched until its
    lease expires) holds the end ``timeout_s`` once, not once per publisher it reads. One
    call of the whole timeout would hold the GIL that long: a SIGINT's KeyboardInterrupt
    could come only after it."""
    from rclpy.duration import Duration

    piece, instant, clock = Duration(seconds=ACK_SLICE_S), Duration(seconds=0.0), time.monotonic
    deadline, acked = clock() + timeout_s, True
    for pub in publishers:  # once the budget is spent, the others are only checked
        while not pub.wait_for_all_acked(piece if acked else instant):
            if not ok():
                return False
            if not acked or clock() >= deadline:
                acked = False
                break
    return acked


def new_executor(context):
    """A new ``EventsExecutor`` of ``context``: a node's own, or one that hosts several nodes
    (:meth:`NodeLoop.share`; its owner shuts it down after the nodes are closed)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


class NodeLoop:
    """The node's executor, driven by the node's own loop (docs/NODES.md, "Transport").

    Parameters
    ----------
    node : rclpy.node.Node
        Added to a new ``EventsExecutor`` of the node's context, or to ``executor``.
    executor : EventsExecutor, optional
        A shared executor (:func:`new_executor`): the node is one of several on it, every
        spin serves them all, and :meth:`close` removes only this node.
    """

    def __init__(self, node, executor=None) -> None:
        self.node = node
        self.context = node.context
        self.shared = executor is not None
        self._attach(new_executor(node.context) if executor is None else executor)
        self._ok = node.context.ok
        self._closed = False

    def _attach(self, executor) -> None:
        self.executor = executor
        executor.add_node(self.node)
        self._spin_once = executor.spin_once

    def share(self, executor) -> None:
        """Move the node from its own executor onto the shared ``executor`` (composition;
        before the first spin). Its own executor is shut down."""
        if executor is self.executor:
            return
        own, owned = self.executor, not self.shared
        own.remove_node(self.node)
        if owned:
            own.shutdown(timeout_sec=0.5)
        self.shared = True
        self._attach(executor)

    def ok(self) -> bool:
        """False once the context is shut down (Ctrl-C, SIGTERM, ``rclpy.shutdown``) or closed."""
        return not self._closed and self._ok()

    def inbox(self, msg_type, topic: str, qos) -> Inbox:
        """A new :class:`Inbox` on the node (served by this loop's executor)."""
        return Inbox(self.node, msg_type, topic, qos)

    def wait(self, timeout_s: Optional[float]) -> None:
        """Serve at most one event of the node, waiting up to ``timeout_s`` (None: forever)."""
        if self.ok():
            self._spin_once(timeout_sec=timeout_s)

    def take(self, inbox: Inbox, timeout_s: Optional[float]) -> Optional[bytes]:
        """The next message of ``inbox``, serving the node's other events meanwhile.

        Returns ``None`` after ``timeout_s`` (None: wait forever) or on shutdown.
        """
        msg = inbox.take()
        if msg is not None:
            return msg
        spin_once = self._spin_once
        if timeout_s is None:
            while self.ok():
                spin_once(timeout_sec=0.25)
                msg = inbox.take()
                if msg is not None:
                    return msg
            return None
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not self.ok():
                return None
            spin_once(timeout_sec=remaining)
            msg = inbox.take()
            if msg is not None:
                return msg

    def drain(self, inbox: Inbox, limit: int = 100_000) -> int:
        """Serve the events already queued at the executor until one adds nothing to ``inbox``;
        returns how many messages it added. Costs one idle ``spin_once(0)`` at the end: for
        catching up after a pause, not for every sample."""
        start = len(inbox)
        for _ in range(limit):
            before = len(inbox)
            if not self.ok():
                break
            self._spin_once(timeout_sec=0.0)
            if len(inbox) == before:
                break
        return len(inbox) - start

    def serve_ready(self, inbox: Inbox, events: int = 2) -> None:
        """Shared executor only: serve up to ``events`` events that are ready, without waiting,
        until ``inbox`` has a message. For a loop behind its schedule, which steps at once
        instead of waiting: hosted with it, the controller runs only inside its spin, and
        state k -> command k takes two events (the state's callback, the command's); without
        them every step of a catch-up would miss its command. With an own executor the peers
        run elsewhere and this is a no-op (an idle ``spin_once(0)`` is not free)."""
        if not self.shared:
            return
        spin_once = self._spin_once
        for _ in range(events):
            if len(inbox) or not self.ok():
                return
            spin_once(timeout_sec=0.0)

    def spin_for(self, duration_s: float) -> None:
        """Serve events (services, inboxes) for ``duration_s``: for idle phases."""
        deadline = time.monotonic() + duration_s
        while self.ok() and (remaining := deadline - time.monotonic()) > 0.0:
            self._spin_once(timeout_sec=remaining)

    def flush(self, publishers, timeout_s: float) -> bool:
        """``wait_for_all_acked`` on every publisher (up to ``timeout_s`` in all); True if all
        were acknowledged. Interruptible: it stops once the context is shut down
        (:func:`wait_acked`). On a shared executor the other nodes are served meanwhile: the
        plant's last messages (final state, status) are answered by the hosted controller
        while the plant waits for the recorder's acknowledgements, as in separate processes."""
        from rclpy.duration import Duration

        if not self.shared:
            return wait_acked(publishers, timeout_s, self.ok)
        instant, clock = Duration(seconds=0.0), time.monotonic
        deadline, ok = clock() + timeout_s, True
        for pub in publishers:
            while not pub.wait_for_all_acked(instant):
                if not ok or clock() >= deadline or not self.ok():
                    ok = False
                    break
                self._spin_once(timeout_sec=0.002)
        return ok

    def wake(self) -> None:
        """Make a concurrent :meth:`wait` return (thread-safe)."""
        self.executor.wake()

    def close(self) -> None:
        """Detach the node from the executor (call before ``node.destroy_node()``); a shared
        executor keeps serving its other nodes (its owner shuts it down)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.executor.remove_node(self.node)
        except Exception:  # noqa: BLE001 - the context may be gone already
            pass
        if self.shared:
            return
        try:
            self.executor.shutdown(timeout_sec=0.5)
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self) -> "NodeLoop":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
