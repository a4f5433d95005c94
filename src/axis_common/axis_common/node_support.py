"""Shared by the graph's nodes: node base class, ``main`` wrapper, peer checks, exit codes.

Main entries: :class:`NodeBase`, :func:`run_node` (every node's ``main``), :func:`guarded_run`,
:func:`teardown`, :func:`end_process`, the ``EXIT_*`` statuses. Exit statuses, the parent-death
signal, the teardown watchdog and why a node's process ends with ``_exit``: docs/ARCHITECTURE.md,
"A node's start and end". Only rclpy's public API.
"""
from __future__ import annotations

import difflib
import faulthandler
import gc
import os
import signal
import sys
import threading
import time
import traceback
from typing import Callable, Iterable, NoReturn, Sequence

import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from .contract import DEFAULT_NAMESPACE
from .exit_timer import exit_later
from .paramspec import ParamError
from .ros_params import (EXIT_BAD_PARAMETERS, drop_overrides, node_options, startup_error,
                         unused_overrides)
from .run_identity import ForeignRun
from .side_work import SideWork, hold_gil_briefly
from .transport import Inbox, NodeLoop, latched_qos


__all__ = ["run_node", "init_ros", "guarded_run", "teardown", "end_process", "PeerError",
           "Interrupted", "NodeBase", "TEARDOWN_LAST_RESORT_S",
           "ReadyGate", "EXIT_OK", "EXIT_FAULT",
           "EXIT_PEER", "EXIT_FOREIGN", "EXIT_DATA_LOST", "EXIT_INTERRUPTED", "FAULT_PLANT", "FAULT_LIMIT",
           "FAULT_PEER", "FAULT_FOREIGN", "WRITER_DEPTH",
           "FAULT_INTERRUPTED", "status_qos", "peers_matched", "log_line",
           "arm_parent_death", "PARENT_PID_ENV"]

EXIT_OK, EXIT_FAULT, EXIT_PEER, EXIT_FOREIGN, EXIT_DATA_LOST, EXIT_INTERRUPTED = \
    0, 1, 3, 4, 5, 130
#: plant_status ``fault``: 1 plant fault, 2 missing peer / command timeout, 3 interrupted
#: (SIGINT / SIGTERM: the plant's last status, sent if its context still allows), 4 a command
#: of another run (a second graph, a stray publisher)
FAULT_PLANT, FAULT_PEER, FAULT_INTERRUPTED, FAULT_FOREIGN, FAULT_LIMIT = 1.0, 2.0, 3.0, 4.0, 5.0
#: set by scripts/launch.sh to its pid: the node arms a parent-death signal (arm_parent_death)
PARENT_PID_ENV = "AXIS_PARENT_PID"
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_WATCH_S = 0.5         # poll period of the launcher watch (launcher not the direct parent)
#: History of the per-sample writers. Reliable keep_last drops the oldest sample when full, even
#: if a slow subscriber (the recorder, starved for CPU) has not acknowledged it yet: 1 s of
#: samples at 2 kHz covers such stalls, at no measurable publishing cost (docs/PERFORMANCE.md,
#: "Figures behind constants in the code").
WRITER_DEPTH = 2000
_TEARDOWN_S = 5.0     # longest wait for the middleware to tear down, then exit anyway
#: when a node's process has ended at the latest after its teardown started: the last resort
#: of :func:`teardown` (``exit_later``) fires then, GIL or not. The launcher's escalation to
#: SIGKILL leaves a node more than this (axis_runtime.launcher.STOP_STEPS).
TEARDOWN_LAST_RESORT_S = _TEARDOWN_S + 1.0
_END_S = 2.0  # end_process: longest time to flush the output before _exit anyway


# =========================================================================== shared by the nodes
class PeerError(RuntimeError):
    """A peer node is missing or stopped answering (exit status 3)."""


class Interrupted(Exception):
    """The ROS context was shut down (SIGINT / SIGTERM through rclpy's handlers)."""


def status_qos():
    """Reliable, transient local, depth 5: a late subscriber still sees the last status."""
    return latched_qos(5)


def peers_matched(node: Node, publishers: Sequence, inboxes: Sequence[Inbox]) -> bool:
    """True when every discovered reader of ``publishers`` and writer of ``inboxes`` is
    matched at the DDS level (a reader that is listed in the graph but not yet matched would
    miss the first messages of a volatile topic)."""
    for pub in publishers:
        if pub.get_subscription_count() < node.count_subscribers(pub.topic_name):
            return False
    for inbox in inboxes:
        if inbox.publisher_count() < node.count_publishers(inbox.topic):
            return False
    return True


class NodeBase(Node):
    """What the graph's nodes share: strict overrides, the loop, interruption, start-up waits.

    Parameters
    ----------
    name : str
        Default node name (``--ros-args -r __node:=`` renames it).
    namespace : str
        Default namespace, :data:`axis_common.contract.DEFAULT_NAMESPACE` (``/axis``);
        ``--ros-args -r __ns:=/axis2`` moves the node and all its relative topics.
    """

    def __init__(self, name: str, namespace: str = DEFAULT_NAMESPACE) -> None:
        super().__init__(name, namespace=namespace, start_parameter_services=False,
                         **node_options())
        self.loop = NodeLoop(self)
        #: parameter services and deferred log lines, off the sample path (start() them once
        #: the node is built: run_node and the composed graph do)
        self.side = SideWork(self)

    def log(self, level: str, text: str, kind: str = "") -> None:
        """Log ``text`` from the sample path: queued for the side thread (``level`` is
        ``info``, ``warning`` or ``error``; lines of one ``kind`` are coalesced:
        :meth:`~axis_common.side_work.SideWork.log`)."""
        self.side.log(level, text, kind)

    def inbox(self, topic: str, qos, msg_type=Float64MultiArray) -> Inbox:
        """A raw (bytes) :class:`~axis_common.transport.Inbox` served by the node's loop."""
        return self.loop.inbox(msg_type, topic, qos)

    def check_overrides(self, ignore: Iterable[str] = ()) -> None:
        """Refuse ``--params-file`` / ``-p`` names the node does not declare (typos); names in
        ``ignore`` (known to the graph but not used by this node) are dropped silently."""
        ignore = set(ignore)
        drop_overrides(self, [n for n in unused_overrides(self) if n in ignore])
        unused = unused_overrides(self)
        if unused:
            names = list(self.list_parameters([], 0).names)
            hints = []
            for name in unused:
                close = difflib.get_close_matches(name, [n for n in names if n not in unused], n=1)
                hints.append(f"{name} (did you mean {close[0]}?)" if close else name)
            raise ParamError(f"{self.get_fully_qualified_name()} does not declare parameter(s) "
                             f"{', '.join(hints)}")

    def check_ok(self) -> None:
        if not self.loop.ok():
            raise Interrupted()

    def subscriber_ready(self, node_name: str, publishers: Sequence) -> bool:
        """The node ``node_name`` of this node's namespace subscribes to every topic of
        ``publishers``, all matched."""
        ns = self.get_namespace()
        for pub in publishers:
            readers = {(i.node_namespace, i.node_name)
                       for i in self.get_subscriptions_info_by_topic(pub.topic_name)}
            if (ns, node_name) not in readers:
                return False
        return peers_matched(self, publishers, ())

    def wait_for_subscriber(self, node_name: str, publishers: Sequence, timeout_s: float) -> None:
        """Before the first message (``wait_for_subscriber``): wait, then warn and go on."""
        gate = ReadyGate(self, node_name, publishers, timeout_s)
        while not gate.ready():
            self.check_ok()
            self.loop.spin_for(0.01)

    def close(self) -> None:
        self.loop.close()
        self.side.close()
        self.destroy_node()


class ReadyGate:
    """:meth:`NodeBase.wait_for_subscriber` as a question asked again and again: a node driven
    by callbacks on a shared executor must not spin it to wait, so it asks :meth:`ready` at
    each event and timer tick and holds its first message back until the answer is yes.

    Ready once the node ``node_name`` of the node's namespace subscribes to every topic of
    ``publishers``, all matched (logged if that took over 0.2 s), or after ``timeout_s`` with
    a warning (its recording may miss the first messages); at once if ``node_name`` is empty.
    The clock starts at the first question.
    """

    def __init__(self, node: NodeBase, node_name: str, publishers: Sequence,
                 timeout_s: float) -> None:
        self.node, self.node_name, self.publishers = node, node_name, tuple(publishers)
        self.timeout_s = timeout_s
        self.start: float | None = None
        self.passed = not node_name

    def ready(self) -> bool:
        if self.passed:
            return True
        now = time.monotonic()
        if self.start is None:
            self.start = now
        node = self.node
        if node.subscriber_ready(self.node_name, self.publishers):
            if now - self.start > 0.2:
                node.get_logger().info(f"waited {now - self.start:.2f} s for '{self.node_name}'")
        elif now - self.start >= self.timeout_s:
            topics = ", ".join(p.topic_name for p in self.publishers)
            node.get_logger().warning(f"node '{self.node_name}' is not subscribed to {topics} "
                                      f"after {self.timeout_s:g} s: its recording may miss the "
                                      f"first messages")
        else:
            return False
        self.passed = True
        return True


def _proc_stat(pid: int) -> tuple[int, str] | None:
    """(ppid, start time) of ``pid`` from /proc/<pid>/stat; None if gone or a zombie."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode(errors="replace")
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), fields[19]


def arm_parent_death(sig: int = signal.SIGTERM) -> str:
    """End this process with ``sig`` when the launcher named by ``AXIS_PARENT_PID`` dies, even
    by SIGKILL (which it cannot pass on to its nodes). Returns how: ``""`` (not asked, not
    Linux, or the launcher is no ancestor: a leaked variable), ``"pdeathsig"`` (the launcher is
    the direct parent: ``prctl(PR_SET_PDEATHSIG)``) or ``"watch"`` (a process in between, e.g.
    ``ros2 run``: a thread polls the launcher every 0.5 s). docs/ARCHITECTURE.md, "A node's
    start and end". No-op off Linux.
    """
    value = os.environ.get(PARENT_PID_ENV, "")
    if not value or not sys.platform.startswith("linux"):
        return ""
    try:
        launcher = int(value)
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return ""
    except (ValueError, OSError, AttributeError):
        return ""
    parent = os.getppid()
    if parent == launcher:
        return "pdeathsig"
    launcher_stat = _proc_stat(launcher)
    if launcher_stat is None:  # the launcher died before the parent-death signal was armed
        os.kill(os.getpid(), sig)
        return "pdeathsig"
    pid = parent
    for _ in range(16):  # is the launcher an ancestor (through ros2 run / a wrapper)?
        stat = _proc_stat(pid)
        if stat is None or pid <= 1:
            break
        if stat[0] == launcher:
            break
        pid = stat[0]
    else:
        stat = None
    if stat is None or stat[0] != launcher:  # not an ancestor: a variable leaked from elsewhere
        libc.prctl(_PR_SET_PDEATHSIG, 0, 0, 0, 0)
        return ""
    start = launcher_stat[1]

    def watch() -> None:
        while True:
            time.sleep(_WATCH_S)
            stat = _proc_stat(launcher)
            if stat is None or stat[1] != start:
                os.kill(os.getpid(), sig)
                return

    threading.Thread(target=watch, name="launcher-watch", daemon=True).start()
    return "watch"


def run_node(factory: Callable[[], NodeBase], name: str, args: list[str] | None) -> NoReturn:
    """The ``main`` of every node: init, build (bad parameter -> 2), ``run()``, clean up, exit.

    ``run()`` returns the exit status. KeyboardInterrupt / context shut down -> 130;
    :class:`PeerError` -> 3 with its message; :class:`~axis_common.run_identity.ForeignRun`
    -> 4 with its message; any other exception -> logged with its
    traceback, 1. The node is always destroyed and rclpy shut down (:func:`teardown`), then
    the process ends with the status (:func:`end_process`: never through the interpreter's
    finalization). Only the first SIGINT interrupts (:func:`init_ros`): one that arrives
    while the node is already ending (e.g. during its last acknowledgement wait or its
    teardown) neither aborts the teardown half way nor turns the exit status into a death
    by signal.
    """
    faulthandler.enable()  # a crash in the middleware prints the Python stack
    hold_gil_briefly()  # the side thread lets the loop have the GIL within 0.1 ms
    arm_parent_death()  # started by launch.sh: end with it, even if it is SIGKILLed
    try:
        code = _run_node(factory, name, args)
    except KeyboardInterrupt:  # before init_ros installed the handlers
        code = EXIT_INTERRUPTED
    end_process(code)


def _interrupt_once(signum, frame) -> None:
    """SIGINT: KeyboardInterrupt the first time, nothing after (the node is ending by then)."""
    if _interrupt_once.seen:
        return
    _interrupt_once.seen = True
    raise KeyboardInterrupt


_interrupt_once.seen = False


def init_ros(args: list[str] | None, name: str) -> bool:
    """``rclpy.init(args)``; False after printing why (bad ``--ros-args``: exit status 2).

    Before that, SIGINT gets :func:`_interrupt_once` as its Python handler: rclpy's own
    handler (which shuts the context down) calls the Python handler it finds installed, so
    the first SIGINT still raises KeyboardInterrupt and shuts the context down, and a second
    one (Ctrl-C twice, or the launcher's SIGINT to a node that is ending by itself) cannot
    raise another KeyboardInterrupt inside the node's teardown or in the interpreter's exit.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _interrupt_once)
    try:
        rclpy.init(args=args)
    except Exception as exc:  # bad --ros-args
        print(f"[FATAL] [{name}]: cannot initialise ROS (bad --ros-args?): {exc}",
              file=sys.stderr, flush=True)
        return False
    return True


def _run_node(factory: Callable[[], NodeBase], name: str, args: list[str] | None) -> int:
    if not init_ros(args, name):
        return EXIT_BAD_PARAMETERS
    holder: list[NodeBase] = []
    code = EXIT_FAULT
    try:
        code = _build_and_run(factory, name, holder)
    except KeyboardInterrupt:  # outside run() (start-up, gc.freeze): an interruption too
        code = EXIT_INTERRUPTED
    finally:
        teardown(holder, name, code)
    return code


def _build_and_run(factory: Callable[[], NodeBase], name: str, holder: list) -> int:
    try:
        node = factory()
    except ParamError as exc:
        return startup_error(exc, name)
    except (KeyboardInterrupt, Interrupted):
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - report, never a silent death
        log_line(None, "fatal", f"unhandled error: {exc!r}\n{traceback.format_exc()}", name)
        return EXIT_FAULT
    holder.append(node)
    node.side.start()
    # Everything allocated so far (rclpy, numpy, the node) is long-lived: keep it out of the
    # cyclic collector, so that a full collection during the 2 kHz loop scans only what the
    # loop allocates, not the start-up objects (a pause of milliseconds otherwise).
    gc.collect()
    gc.freeze()
    return guarded_run(node, name)


def guarded_run(node: NodeBase, name: str, run: Callable[[], int | None] | None = None
                ) -> int | None:
    """``node.run()`` (or ``run()``: a callback of a hosted node, None while it goes on) with
    every way out turned into an exit status (see :func:`run_node`)."""
    try:
        return node.run() if run is None else run()
    except (KeyboardInterrupt, Interrupted):
        log_line(node, "info", "interrupted: shutting down")
        return EXIT_INTERRUPTED
    except PeerError as exc:
        log_line(node, "error", str(exc), name)
        return EXIT_PEER
    except ForeignRun as exc:
        log_line(node, "error", f"foreign publisher: {exc}", name)
        return EXIT_FOREIGN
    except Exception as exc:  # noqa: BLE001 - report, never a silent death
        if not node.context.ok():
            # SIGINT/SIGTERM shut the context down under a publish or take (RCLError "context
            # is invalid") before KeyboardInterrupt was raised: an interruption
            log_line(node, "info", f"interrupted: shutting down ({type(exc).__name__})")
            return EXIT_INTERRUPTED
        log_line(node, "fatal", f"unhandled error: {exc!r}\n{traceback.format_exc()}", name)
        return EXIT_FAULT


def teardown(nodes: Sequence[NodeBase], name: str, code: int, executors: Sequence = ()) -> None:
    """Destroy the nodes, shut down ``executors`` (shared ones, once their nodes are gone) and
    shut rclpy down, under a watchdog; SIGINT is ignored from here on.

    A SIGINT during the teardown (Ctrl-C twice; the launcher stopping a node that is ending
    by itself) would otherwise raise KeyboardInterrupt half way through it: executors and
    the side thread left running, the node's DDS participant never deleted (its peers see it
    go only when its lease expires). The middleware can spin at 100 % CPU inside
    ``rcl_node_fini`` after a finished run (docs/ARCHITECTURE.md, "A node's start and end").
    The work is done and flushed by then, so after ``_TEARDOWN_S`` the process exits with its
    status: a Python timer that says so, and, for a spin inside a C call that holds the GIL,
    :func:`~axis_common.exit_timer.exit_later` one second later
    (:data:`TEARDOWN_LAST_RESORT_S`), which prints every thread's stack first. The caller ends
    the process right after (:func:`end_process`).
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def hard_exit() -> None:
        print(f"[WARN] [{time.time():.9f}] [{name}]: middleware teardown did not finish within "
              f"{_TEARDOWN_S:g} s: exiting with status {code}", file=sys.stderr, flush=True)
        os._exit(code)

    watchdog = threading.Timer(_TEARDOWN_S, hard_exit)
    watchdog.daemon = True
    watchdog.start()
    last_resort = exit_later(TEARDOWN_LAST_RESORT_S, code, dump_after_s=_TEARDOWN_S + 0.5)
    try:
        for node in nodes:
            try:
                node.close()
            except Exception:  # noqa: BLE001
                pass
        for executor in executors:
            try:
                executor.shutdown(timeout_sec=0.5)
            except Exception:  # noqa: BLE001
                pass
    finally:
        rclpy.try_shutdown()
        watchdog.cancel()
        if last_resort is not None:
            last_resort.cancel()


def end_process(code: int) -> NoReturn:
    """End this node's process with ``code`` now: flush the output, then ``os._exit``.

    Called after :func:`teardown`, when the node's work is done and its participant deleted.
    The interpreter's finalization is skipped on purpose: it would run with daemon threads
    still inside rclpy's C++ code (a side thread's executor spin, the middleware's threads),
    and a thread the finalization stops there aborts the process (``terminate called without
    an active exception``, status 134) or leaves it waiting on a lock that thread holds, with
    no watchdog armed any more: a node that needs SIGKILL. Nothing of value runs there (the
    files are closed, the log flushed by ``rclpy.try_shutdown``). If flushing the output
    blocks (a full pipe nobody reads), the process still ends after ``_END_S``.
    """
    exit_later(_END_S, code)
    coverage = sys.modules.get("coverage")  # measured subprocesses (COVERAGE_PROCESS_START)
    if coverage is not None:
        try:
            current = coverage.Coverage.current()
            if current is not None:
                current.stop()
                current.save()
        except Exception:  # noqa: BLE001
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed reader: nothing more to say
            pass
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)  # what C code (rcutils) still buffers
    except Exception:  # noqa: BLE001
        pass
    os._exit(code)


def log_line(node, level: str, text: str, name: str = "") -> None:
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
