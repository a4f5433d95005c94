"""The 2 kHz transport on rclpy's public API: serialized messages, one executor per node.

Messages travel as CDR bytes: publishers get ``bytes`` from :mod:`axis_common.codec`
(``Publisher.publish`` accepts them), subscriptions are ``raw=True`` and deliver bytes. So
nothing is (de)serialized by rclpy on the sample path, and the nodes never touch a message
object.

The loop
--------
A node's loop is written as a sequence (publish state k, wait for command k, step), so it
pulls its inputs: every subscription is an :class:`Inbox` whose callback only appends the bytes
to a queue, and :meth:`NodeLoop.take` runs the node's executor one event at a time
(``spin_once``) until the inbox it waits for has something or the timeout passes. Everything
else the executor serves in between (the parameter services behind ``ros2 param set``, the
``/clock`` subscription of ``use_sim_time``, the other inboxes) runs on the loop's thread, so
parameter callbacks never race the control step.

The executor is ``rclpy.experimental.EventsExecutor``: the general ``SingleThreadedExecutor``
rebuilds a wait set and goes through tasks and futures for every callback, which at 2 kHz
costs more than DDS itself (563 us against 283 us per lockstep round trip measured here on
two processes; the earlier hand-made wait-set loop on rclpy's private layer measured
268 us). ``scripts/bench_lockstep.sh`` compares the graph on this path with that old loop side
by side.

Ctrl-C / SIGTERM: rclpy's signal handler shuts the context down, which wakes the executor;
:meth:`NodeLoop.ok` turns false and the loop ends.
"""
from __future__ import annotations

import time
from collections import deque
from typing import Optional

__all__ = ["lockstep_qos", "latched_qos", "Inbox", "NodeLoop"]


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
        append = self._queue.append
        # rclpy inspects the callback's signature: a bound builtin (deque.append) has none
        self.subscription = node.create_subscription(msg_type, topic, lambda msg: append(msg),
                                                     qos, raw=True)
        self.taken = 0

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


class NodeLoop:
    """The node's executor, driven by the node's own loop (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        Added to a new ``EventsExecutor`` of the node's context.
    """

    def __init__(self, node) -> None:
        from rclpy.experimental import EventsExecutor

        self.node = node
        self.context = node.context
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        self._spin_once = self.executor.spin_once
        self._ok = node.context.ok
        self._closed = False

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
        returns how many messages it added. Costs one idle ``spin_once(0)`` at the end
        (about 60 us here): for catching up after a pause, not for every sample."""
        start = len(inbox)
        for _ in range(limit):
            before = len(inbox)
            if not self.ok():
                break
            self._spin_once(timeout_sec=0.0)
            if len(inbox) == before:
                break
        return len(inbox) - start

    def spin_for(self, duration_s: float) -> None:
        """Serve events (services, inboxes) for ``duration_s``: for idle phases."""
        deadline = time.monotonic() + duration_s
        while self.ok() and (remaining := deadline - time.monotonic()) > 0.0:
            self._spin_once(timeout_sec=remaining)

    def wake(self) -> None:
        """Make a concurrent :meth:`wait` return (thread-safe)."""
        self.executor.wake()

    def close(self) -> None:
        """Detach the node from the executor (call before ``node.destroy_node()``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.executor.remove_node(self.node)
        except Exception:  # noqa: BLE001 - the context may be gone already
            pass
        try:
            self.executor.shutdown(timeout_sec=0.5)
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self) -> "NodeLoop":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
