"""Lean 2 kHz transport: labelled Float64MultiArray packing and an executor-free wait loop.

Messages
--------
:func:`make_array_message` builds one reusable ``std_msgs/Float64MultiArray`` with the labelled
layout of :mod:`axis_common.contract`; :func:`pack` fills it, :func:`unpack` reads one, and
:func:`check_array` validates an incoming one (wrong width, labels or size give an error string,
never an exception: a bad message must not crash the graph).

``Float64MultiArray.data`` is an ``array.array('d')``. With rosidl's default
(``ROS_PYTHON_CHECK_FIELDS`` unset) its setter copies whatever it gets into a new
``array('d', value)``, so assigning a list of floats and assigning an array cost the same
(about 0.3 us for 6 doubles, measured in rclpy 7.1.6); building an ``array`` first only adds a
second copy. :func:`pack` therefore assigns the sequence directly. :func:`unpack` returns the
``array`` itself (no copy).

The lean loop
-------------
``rclpy``'s executors rebuild a wait set, enter every handle in an ``ExitStack`` and go through
tasks and futures for every callback; at 2 kHz that, not DDS, is most of the cost (numbers
below). :class:`LeanWaiter` uses rclpy's own pybind11 layer
(``rclpy.impl.implementation_singleton.rclpy_implementation``) directly:

* ``_rclpy.WaitSet(n_subs, n_guards, 0, 0, n_services, 0, context.handle)`` is built once and
  reused: each wait is ``clear_entities()``, ``add_subscription(sub.handle)`` /
  ``add_service(srv.handle)`` / ``add_guard_condition(gc.handle)`` (they return the index),
  then ``wait(timeout_ns)`` (releases the GIL; a timeout is not an error) and
  ``get_ready_entities('service')`` / ``is_ready('subscription', index)``.
* A message is taken with ``sub.handle.take_message(msg_type, raw)``, which returns
  ``(msg, info)`` or ``None``. Subscriptions are created normally with
  ``node.create_subscription`` (so they are named, counted and destroyed with the node) and are
  simply never spun; their callback only queues a message should an executor ever spin the node.
* The handles are entered once (one ``ExitStack`` kept open while the waiter lives) instead of
  once per wait; :meth:`LeanWaiter.close` releases them.
* :meth:`LeanWaiter.take` first tries ``take_message`` and waits only if nothing is queued,
  and then on that one subscription alone (a message queued on another subscription would
  otherwise make the level-triggered wait return at once, i.e. busy-wait).
* A ``SignalHandlerGuardCondition`` wakes the wait on Ctrl-C, and a second guard condition lets
  another thread wake it (:meth:`LeanWaiter.wake`).
* :func:`fast_publisher` returns ``publisher.handle.publish``, skipping rclpy's per-call type
  check and handle guard (about 9 instead of 12-20 us per 6-double message here).

Parameter services while the lean loop runs
-------------------------------------------
The node's services (``~/set_parameters``, ``~/get_parameters``, ``~/describe_parameters``, ...,
``~/get_type_description``: 7 in Jazzy) are put into the **same wait set** as the
subscriptions. When one is ready, the wait takes the request with
``srv.handle.service_take_request(srv.srv_type.Request)``, calls ``srv.callback(request,
Response())`` and answers with ``srv.send_response(response, header)``, inline, between two
samples. A ``ros2 param set`` is thus answered as soon as the loop next waits (every sample of a
lockstep loop, and at once while it idles); the parameter callbacks run on the loop's thread, so
nothing needs a lock. If the loop finds its data already queued and never has to wait,
:meth:`LeanWaiter.take` polls the services once per ``service_period_s`` (5 ms).

Measured with ``scripts/bench_transport.py`` (rclpy 7.1.6, Fast DDS, 2 shared cores, best of
3 interleaved runs of 4000 lockstep round trips of 6 doubles; wall time per round trip, then CPU
time of both processes per round trip):

===================================  =======================  ====================
variant                              busy machine (load 3.5)  quiet (load 0.6-1.5)
===================================  =======================  ====================
executor ``spin_once`` loop          613-633 us               372 us, CPU 619 us
lean, services in the same wait set  169-189 us               288 us, CPU 285 us
lean, no services                    173 us                   267 us, CPU 273 us
lean + ``spin_once(0)`` every 4      346 us                   407 us, CPU 436 us
lean + executor thread for services  182 us                   306 us, CPU 315 us
===================================  =======================  ====================

The lean loop needs about half the CPU of the executor loop per round trip; how much of that
shows as latency depends on how busy the cores are (x3.3-3.6 busy, x1.3 quiet). Serving the 7
services from the wait set costs a few microseconds per wait (2.5 us in-process; within noise in
the ping-pong). ``spin_once(timeout_sec=0)`` is expensive because a wait that times out costs
~0.1 ms here even with timeout 0. A background ``executor.spin()`` thread costs as little (it
sleeps in ``rcl_wait`` without the GIL), but needs the subscriptions hidden from the executor
(``register=False``), runs parameter callbacks concurrently with the loop and makes the process
multi-threaded; the shared wait set is as cheap and simpler. A ``set_parameters`` call from
another process was answered in about 2 ms (median, including the caller's own executor).

This module imports rclpy; the message helpers need only ``std_msgs``.
"""
from __future__ import annotations

import contextlib
import time
from array import array
from collections import deque
from typing import Any, Iterable, Sequence

from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .contract import ArrayContract

__all__ = ["make_array_message", "set_rows", "pack", "unpack", "check_array", "rows_of",
           "lockstep_qos", "LeanSubscriber", "LeanWaiter", "fast_publisher"]

SAMPLES_LABEL = "samples"


# ----------------------------------------------------------------------------- messages
def make_array_message(contract: ArrayContract, rows: int = 1) -> Float64MultiArray:
    """A reusable message with the labelled layout of ``contract`` and ``rows`` zero rows.

    ``layout.dim[0]``: label ``samples``, size ``rows``, stride ``rows * width``;
    ``layout.dim[1]``: label ``contract.label``, size ``width``, stride ``width``.
    """
    if int(rows) < 1:
        raise ValueError(f"{contract.topic}: rows must be >= 1, got {rows!r}")
    width = contract.width
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=SAMPLES_LABEL, size=int(rows), stride=int(rows) * width),
        MultiArrayDimension(label=contract.label, size=width, stride=width),
    ]
    msg.layout.data_offset = 0
    msg.data = array("d", bytes(8 * int(rows) * width))
    return msg


def set_rows(msg: Float64MultiArray, rows: int) -> None:
    """Change the row count of a message made by :func:`make_array_message` (e.g. a last batch)."""
    if int(rows) < 1:
        raise ValueError(f"rows must be >= 1, got {rows!r}")
    dim0, dim1 = msg.layout.dim[0], msg.layout.dim[1]
    dim0.size = int(rows)
    dim0.stride = int(rows) * dim1.size


def pack(msg: Float64MultiArray, values: Sequence[float]) -> Float64MultiArray:
    """Fill ``msg.data`` with ``values`` (row-major, ``rows * width`` numbers); return ``msg``.

    ``values`` may be a list, tuple or ``array('d')``. Raises ``ValueError`` if its length does
    not match the layout, so a wrongly sized message is caught where it is made.
    """
    expected = msg.layout.dim[0].stride
    if len(values) != expected:
        dim1 = msg.layout.dim[1]
        raise ValueError(
            f"pack: {len(values)} values for a layout of {msg.layout.dim[0].size} x {dim1.size} "
            f"({dim1.label})")
    try:
        msg.data = values
    except AssertionError:  # ROS_PYTHON_CHECK_FIELDS=1 refuses ints in a list
        msg.data = array("d", values)
    return msg


def unpack(msg: Float64MultiArray) -> Sequence[float]:
    """The message's numbers (the ``array('d')`` itself, row-major; index with contract fields)."""
    return msg.data


def rows_of(msg: Float64MultiArray, width: int) -> list[Sequence[float]]:
    """Split a (validated) message into its rows."""
    data = msg.data
    return [data[i:i + width] for i in range(0, len(data), width)]


def check_array(msg: Any, contract: ArrayContract, rows: int | None = None,
                strict_layout: bool = True) -> str | None:
    """Return ``None`` if ``msg`` is a valid ``contract`` array, else a one-line reason.

    Parameters
    ----------
    msg : Float64MultiArray
        Received message.
    contract : ArrayContract
        Expected stream.
    rows : int, optional
        Required number of rows (any number >= 1 if omitted).
    strict_layout : bool
        If false, a message without any ``layout.dim`` (as typed on a command line) is accepted
        when its length is a whole number of rows.
    """
    try:
        data = msg.data
        dims = msg.layout.dim
        width = contract.width
        n = len(data)
        if not dims and not strict_layout:
            if n == 0 or n % width:
                return (f"{contract.topic}: unlabelled message with {n} values is not a whole "
                        f"number of {width}-field rows ({contract.label})")
            got_rows = n // width
        else:
            if len(dims) != 2:
                return (f"{contract.topic}: layout has {len(dims)} dimensions, expected 2 "
                        f"('{SAMPLES_LABEL}', '{contract.label}')")
            d0, d1 = dims[0], dims[1]
            if d1.label != contract.label:
                return (f"{contract.topic}: field labels '{d1.label}' do not match the contract "
                        f"'{contract.label}'")
            if d0.label != SAMPLES_LABEL:
                return f"{contract.topic}: dim[0] label '{d0.label}', expected '{SAMPLES_LABEL}'"
            if d1.size != width:
                return f"{contract.topic}: width {d1.size}, expected {width} ({contract.label})"
            if msg.layout.data_offset != 0:
                return f"{contract.topic}: data_offset {msg.layout.data_offset}, expected 0"
            got_rows = d0.size
            if got_rows < 1 or n != got_rows * width:
                return (f"{contract.topic}: {n} values for {got_rows} rows of {width} "
                        f"({contract.label})")
        if rows is not None and got_rows != rows:
            return f"{contract.topic}: {got_rows} rows, expected {rows}"
    except (AttributeError, TypeError, IndexError) as exc:
        return f"{contract.topic}: not a Float64MultiArray ({type(exc).__name__}: {exc})"
    return None


def lockstep_qos(depth: int = 10):
    """Reliable, keep-last ``depth``, volatile: the QoS of every 2 kHz lockstep topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def fast_publisher(publisher) -> Any:
    """``publisher.handle.publish``: publish without rclpy's per-call type check and handle guard.

    Only for a message of the publisher's own type; keep the rclpy publisher alive.
    """
    return publisher.handle.publish


# ----------------------------------------------------------------------------- lean loop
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
