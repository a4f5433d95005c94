"""Shared by the three nodes: raw CDR codec, node base class, ``main`` wrapper, peer checks.

Imported by ``hydraulic_plant.plant_node``, ``ppc_controller.controller_node`` and
``reference_gen.reference_node`` (``hydraulic_plant`` is the package they all depend on).
Exit statuses of every node: 0 finished, 1 fault, 2 invalid start-up parameter, 3 missing peer
or timeout, 130 interrupted.
"""
from __future__ import annotations

import difflib
import faulthandler
import gc
import os
import signal
import struct
import sys
import threading
import time
import traceback
from array import array
from typing import Callable, Sequence

import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from .contract import ArrayContract
from .paramspec import ParamError
from .ros_params import EXIT_BAD_PARAMETERS, startup_error, unused_overrides
from .transport import LeanWaiter, check_array, lockstep_qos, make_array_message, rows_of


__all__ = ["RawArray", "decode_slow", "run_node", "PeerError", "Interrupted", "NodeBase",
           "EXIT_OK", "EXIT_FAULT", "EXIT_PEER", "EXIT_INTERRUPTED", "STATUS_QOS", "WRITER_DEPTH",
           "status_qos", "peers_matched"]

EXIT_OK, EXIT_FAULT, EXIT_PEER, EXIT_INTERRUPTED = 0, 1, 3, 130
FAULT_PLANT, FAULT_PEER = 1.0, 2.0
STATUS_QOS = dict(depth=5)
#: History of the per-sample writers. Reliable keep_last drops the oldest sample when full, even
#: if a slow subscriber (the recorder, starved for CPU on the shared cores) has not acknowledged
#: it yet: 1 s of samples at 2 kHz covers such stalls. Publishing cost the same (43 vs 48 us per
#: state at depth 1000 vs 10).
WRITER_DEPTH = 2000
_RESEND_S = 2.0       # resend state 0 if command 0 has not come by then
_SLICE_S = 0.25       # longest single wait (checks for a vanished peer in between)
_SETTLE_S = 0.1       # after the peers matched, before sample 0
_TEARDOWN_S = 5.0     # longest wait for the middleware to tear down, then exit anyway
RECORDER_NODE = "recorder"  # the recorder's node name (axis_tools recorder_node)
_HIST_US = 50_000     # period histogram: 1 us bins up to 50 ms, plus one overflow bin


# =========================================================================== shared by the nodes
class PeerError(RuntimeError):
    """A peer node is missing or stopped answering (exit status 3)."""


class Interrupted(Exception):
    """The ROS context was shut down (SIGINT / SIGTERM through rclpy's handlers)."""


class RawArray:
    """Serialized (CDR) form of one contract array with a fixed number of rows.

    The layout part of a labelled ``Float64MultiArray`` does not depend on the values, so a
    message is ``prefix + doubles``: :meth:`encode` packs the values behind a constant prefix
    (0.2 us instead of 6 us for ``serialize``), :meth:`decode` checks every layout byte of a
    received message (labels, sizes, strides, ``data_offset``, lengths; not the CDR padding,
    whose content is unspecified) and unpacks the doubles (0.3 us instead of 12 us for a
    deserialization). A message that is not byte-for-byte this layout (another row count, a
    big-endian writer, a malformed message) gives ``None``: use :func:`decode_slow`.
    """

    def __init__(self, contract: ArrayContract, rows: int = 1) -> None:
        self.contract, self.rows = contract, int(rows)
        n = self.rows * contract.width
        body = bytearray(b"\x00\x01\x00\x00")  # CDR little endian
        fixed: list[tuple[int, int]] = [(0, 2)]  # representation id; not the options
        start = [4]

        def put(data: bytes) -> None:
            body.extend(data)

        def pad(align: int) -> None:
            rel = (len(body) - 4) % align
            if rel:
                fixed.append((start[0], len(body)))
                body.extend(b"\x00" * (align - rel))
                start[0] = len(body)

        put(struct.pack("<I", 2))
        for label, size, stride in (("samples", self.rows, n),
                                    (contract.label, contract.width, contract.width)):
            raw = label.encode() + b"\x00"
            pad(4)
            put(struct.pack("<I", len(raw)) + raw)
            pad(4)
            put(struct.pack("<II", size, stride))
        put(struct.pack("<II", 0, n))  # data_offset, sequence length
        pad(8)
        fixed.append((start[0], len(body)))
        self.prefix = bytes(body)
        self.data_start = len(body)
        self.size = self.data_start + 8 * n
        self._fixed = tuple((a, b, self.prefix[a:b]) for a, b in fixed if b > a)
        self._struct = struct.Struct(f"<{n}d")
        self.unpack_from = self._struct.unpack_from
        self.pack = self._struct.pack

    def encode(self, values: Sequence[float]) -> bytes:
        """CDR bytes of a message holding ``values`` (``rows * width`` floats, row-major)."""
        return self.prefix + self.pack(*values)

    def decode(self, buf: bytes) -> tuple | None:
        """The values of ``buf`` if it is exactly this layout, else ``None``."""
        if len(buf) != self.size:
            return None
        for a, b, ref in self._fixed:
            if buf[a:b] != ref:
                return None
        return self.unpack_from(buf, self.data_start)

    def check_against_rclpy(self) -> None:
        """Assert that rclpy serializes the same layout (used by the tests)."""
        from rclpy.serialization import serialize_message

        msg = make_array_message(self.contract, self.rows)
        msg.data = array("d", [float(i) for i in range(self.rows * self.contract.width)])
        ser = serialize_message(msg)
        assert len(ser) == self.size, (len(ser), self.size)
        assert self.decode(ser) == tuple(msg.data)


def decode_slow(buf: bytes, contract: ArrayContract) -> tuple[list | None, str | None]:
    """Deserialize and validate any message of ``contract``: ``(rows, None)`` or ``(None, why)``.

    Accepts any number of rows and unlabelled messages (as typed on a command line).
    """
    from rclpy.serialization import deserialize_message

    try:
        msg = deserialize_message(buf, Float64MultiArray)
    except Exception as exc:  # garbage bytes
        return None, f"{contract.topic}: undecodable message ({type(exc).__name__}: {exc})"
    problem = check_array(msg, contract, strict_layout=False)
    if problem:
        return None, problem
    return [tuple(r) for r in rows_of(msg, contract.width)], None


def status_qos():
    """Reliable, transient local, depth 5: a late subscriber still sees the last status."""
    from rclpy.qos import DurabilityPolicy

    qos = lockstep_qos(STATUS_QOS["depth"])
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def peers_matched(node: Node, publishers: Sequence, subscriptions: Sequence) -> bool:
    """True when every discovered reader of ``publishers`` and writer of ``subscriptions`` is
    matched at the DDS level (a reader that is listed in the graph but not yet matched would
    miss the first messages of a volatile topic)."""
    for pub in publishers:
        if pub.get_subscription_count() < node.count_subscribers(pub.topic_name):
            return False
    for sub in subscriptions:
        if sub.handle.get_publisher_count() < node.count_publishers(sub.topic):
            return False
    return True


class NodeBase(Node):
    """What the three nodes share: strict overrides, lean waiter, interruption, sim time."""

    waiter: LeanWaiter | None = None
    _lean_handles: frozenset = frozenset()

    def lean_subscribe(self, topic: str, qos, msg_type=Float64MultiArray):
        """A raw (bytes) :class:`LeanSubscriber` in the node's waiter (created on first use)."""
        if self.waiter is None:
            self.waiter = LeanWaiter(self)
        sub = self.waiter.subscribe(msg_type, topic, qos, raw=True)
        self._lean_handles = self._lean_handles | {id(sub.handle)}
        return sub

    def serve_executor_subscriptions(self) -> None:
        """Feed the subscriptions an executor would serve, i.e. rclpy's own ``/clock``
        subscription when ``use_sim_time`` is true (the node clock then follows the plant)."""
        for sub in self.subscriptions:
            if id(sub.handle) in self._lean_handles:
                continue
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            while got is not None:
                sub.callback(got[0])
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)

    def check_overrides(self) -> None:
        """Refuse ``--params-file`` / ``-p`` names the node does not declare (typos)."""
        unused = unused_overrides(self)
        if unused:
            names = list(self.list_parameters([], 0).names)
            hints = []
            for name in unused:
                close = difflib.get_close_matches(name, names, n=1)
                hints.append(f"{name} (did you mean {close[0]}?)" if close else name)
            raise ParamError(f"{self.get_fully_qualified_name()} does not declare parameter(s) "
                             f"{', '.join(hints)}")

    def check_ok(self) -> None:
        if not self.waiter.ok():
            raise Interrupted()

    def recorder_ready(self, publishers: Sequence) -> bool:
        """The node 'recorder' subscribes to every topic of ``publishers``, all matched."""
        for pub in publishers:
            readers = {i.node_name for i in self.get_subscriptions_info_by_topic(pub.topic_name)}
            if RECORDER_NODE not in readers:
                return False
        return peers_matched(self, publishers, ())

    def wait_for_recorder(self, publishers: Sequence, timeout_s: float) -> None:
        """Before the first message (``wait_for_recorder``): wait, then warn and go on."""
        start = time.monotonic()
        while not self.recorder_ready(publishers):
            self.check_ok()
            if time.monotonic() - start >= timeout_s:
                topics = ", ".join(p.topic_name for p in publishers)
                self.get_logger().warning(f"the recorder is not subscribed to {topics} after "
                                          f"{timeout_s:g} s: the recording may miss the first "
                                          f"messages")
                return
            self.waiter.spin_for(0.01)
        if time.monotonic() - start > 0.2:
            self.get_logger().info(f"waited {time.monotonic() - start:.2f} s for the recorder")

    def close(self) -> None:
        if self.waiter is not None:
            self.waiter.close()
        self.destroy_node()


def run_node(factory: Callable[[], NodeBase], name: str, args: list[str] | None) -> int:
    """The ``main`` of every node: init, build (bad parameter -> 2), ``run()``, clean up.

    ``run()`` returns the exit status. KeyboardInterrupt / context shut down -> 130;
    :class:`PeerError` -> 3 with its message; any other exception -> logged with its
    traceback, 1. The node is always destroyed and rclpy shut down. A SIGINT that arrives
    while the node is already ending (e.g. during its last ``wait_for_all_acked``) does not
    turn the exit status into a death by signal.
    """
    faulthandler.enable()  # a crash in the middleware prints the Python stack
    try:
        code = _run_node(factory, name, args)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a pending SIGINT is raised here
        return code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def _run_node(factory: Callable[[], NodeBase], name: str, args: list[str] | None) -> int:
    try:
        rclpy.init(args=args)
    except Exception as exc:  # bad --ros-args
        print(f"[FATAL] [{name}]: cannot initialise ROS (bad --ros-args?): {exc}",
              file=sys.stderr, flush=True)
        return EXIT_BAD_PARAMETERS
    holder: list[NodeBase] = []
    code = EXIT_FAULT
    try:
        code = _build_and_run(factory, name, holder)
    finally:
        _teardown(holder[0] if holder else None, name, code)
    return code


def _build_and_run(factory: Callable[[], NodeBase], name: str, holder: list) -> int:
    node = None
    try:
        try:
            node = factory()
        except ParamError as exc:
            return startup_error(exc, name)
        holder.append(node)
        # Everything allocated so far (rclpy, numpy, the node) is long-lived: keep it out of the
        # cyclic collector, so that a full collection during the 2 kHz loop scans only what the
        # loop allocates (a gen-2 pass over ~10^5 start-up objects would be a pause of ms).
        gc.collect()
        gc.freeze()
        return node.run()
    except (KeyboardInterrupt, Interrupted):
        if node is not None:
            _log(node, "info", "interrupted: shutting down")
        return EXIT_INTERRUPTED
    except PeerError as exc:
        _log(node, "error", str(exc), name)
        return EXIT_PEER
    except Exception as exc:  # noqa: BLE001 - report, never a silent death
        if node is not None and not node.context.ok():
            # SIGINT/SIGTERM shut the context down under a publish or take (RCLError "context
            # is invalid") before KeyboardInterrupt was raised: an interruption
            _log(node, "info", f"interrupted: shutting down ({type(exc).__name__})")
            return EXIT_INTERRUPTED
        _log(node, "fatal", f"unhandled error: {exc!r}\n{traceback.format_exc()}", name)
        return EXIT_FAULT


def _teardown(node: NodeBase | None, name: str, code: int) -> None:
    """Destroy the node and shut rclpy down, under a watchdog.

    Fast DDS 2.14 was seen (once in about a hundred runs) spinning for minutes at 100 % CPU in
    ``DomainParticipant::set_listener`` inside ``rcl_node_fini`` after a finished run. The work
    is done and flushed by then, so after ``_TEARDOWN_S`` the process exits with its status.
    """
    def hard_exit() -> None:
        print(f"[WARN] [{time.time():.9f}] [{name}]: middleware teardown did not finish within "
              f"{_TEARDOWN_S:g} s: exiting with status {code}", file=sys.stderr, flush=True)
        os._exit(code)

    watchdog = threading.Timer(_TEARDOWN_S, hard_exit)
    watchdog.daemon = True
    watchdog.start()
    try:
        if node is not None:
            node.close()
    except Exception:  # noqa: BLE001
        pass
    finally:
        rclpy.try_shutdown()
        watchdog.cancel()


def _log(node, level: str, text: str, name: str = "") -> None:
    """Log through the node while its context is up, else in the same format on stderr
    (rclpy would also try /rosout and complain that the context is invalid)."""
    try:
        if node is not None and node.context.ok():
            getattr(node.get_logger(), level)(text)
            return
        name = node.get_name() if node is not None else name
    except Exception:  # noqa: BLE001
        pass
    print(f"[{level.upper()}] [{time.time():.9f}] [{name or 'node'}]: {text}", file=sys.stderr,
          flush=True)


# =========================================================================== the plant node
