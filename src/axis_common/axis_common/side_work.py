"""A node's work beside its samples: its parameter services and its log lines, on their own thread.

Main entry: :class:`SideWork` (one per node: a hidden host node that carries the node's six
parameter services on an executor of its own, served by a thread, and a queue of log lines that
thread writes). Why the sample path must not serve them, and what the thread costs the loop:
docs/NODES.md, "Work beside the samples".
"""
from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque

__all__ = ["SideWork", "SLACK", "Slack", "SWITCH_INTERVAL_S", "hold_gil_briefly"]

#: The interpreter's switch interval in a node's process: a thread that wants the GIL waits at
#: most this long before the holder is asked to let go (CPython's default, 5 ms, is ten
#: samples). A set request handled on the side thread then delays a sample by about this much,
#: not by the whole request (docs/NODES.md, "Work beside the samples").
SWITCH_INTERVAL_S = 1e-4
_POLL_S = 0.02  # the side thread's longest wait: queued log lines are written at least this often
#: lines of one kind (:meth:`SideWork.log` with ``kind``): the first :data:`BURST_LINES` at
#: once, then at most one every :data:`COALESCE_S` (a token bucket), the newest of those held,
#: with a count of the ones it stands for: a burst of ``ros2 param set`` is a few lines, not a
#: line per set (each costs the process about 0.4 ms of GIL), and a few changes by hand are
#: each logged as they are applied
COALESCE_S = 0.25
BURST_LINES = 4


class Slack:
    """When the loop's thread leaves the interpreter to the side threads: its slack.

    A realtime loop calls :meth:`open_until` once a sample's work is done (the plant: command
    k is in; the controller: its command is out), up to a little before its next deadline.
    A side thread calls :meth:`wait` between pieces of its work (before each request, in the
    parameter callbacks, before each log line): inside a window it goes on at once, outside
    one it sleeps, without asking for the GIL, until the loop opens the next (or
    :data:`MAX_WAIT_S` passes: then it runs for :data:`GRANT_S`, so that a loop that never has
    slack still gets its services answered). Before any loop opens a window, and after
    :meth:`release`, side threads run freely (lockstep, start-up, the end).
    """

    #: a piece of side work starts only if the window has this much left: the work between
    #: two checkpoints (rclpy's own part of a set is a few pieces of 0.1-0.2 ms) should end
    #: before the loop's deadline
    MIN_LEFT_S = 1.5e-4
    MAX_WAIT_S = 0.01
    GRANT_S = 1e-3

    def __init__(self) -> None:
        self.until = math.inf  # the window's end (time.perf_counter); inf: no loop manages it
        self._granted = -math.inf
        self._opened = threading.Event()

    def open_until(self, end: float) -> None:
        """The side threads may run until ``end`` (``time.perf_counter``, the loops' clock:
        the loop's next deadline)."""
        self.until = end - self.MIN_LEFT_S
        self._opened.set()

    def release(self) -> None:
        """No loop manages the slack any more: the side threads run freely."""
        self.open_until(math.inf)

    def wait(self) -> None:
        """A side thread's checkpoint (never while a lock is held: the loop would wait for it;
        a profile hook at every call would park inside rclpy's ``Context.ok``, whose lock the
        loop takes every sample)."""
        clock = time.perf_counter
        now = clock()
        if now < self.until or now < self._granted or threading.current_thread() is _MAIN:
            return
        give_up, opened = now + self.MAX_WAIT_S, self._opened
        while (left := give_up - clock()) > 0.0:
            opened.clear()
            if clock() < self.until:  # opened meanwhile
                return
            opened.wait(left)
            if clock() < self.until:
                return
        self._granted = clock() + self.GRANT_S


_MAIN = threading.main_thread()

#: the process's slack (one loop per process: the plant's in the composed graph)
SLACK = Slack()


def hold_gil_briefly() -> None:
    """Set :data:`SWITCH_INTERVAL_S` for this process (every node's ``main`` calls it)."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)


class _Delegate:
    """What ``rclpy.parameter_service.ParameterService`` sees as its node: the served node for
    every parameter call and its name, the host node for creating the services."""

    def __init__(self, served, host) -> None:
        self.served, self.host = served, host

    def get_name(self) -> str:
        return self.served.get_name()

    def create_service(self, srv_type, name: str, callback, **kwargs):
        def in_slack(request, response):  # a request starts in the loop's slack
            SLACK.wait()
            return callback(request, response)
        return self.host.create_service(srv_type, name, in_slack, **kwargs)

    def __getattr__(self, name: str):
        return getattr(self.served, name)


class SideWork:
    """The parameter services and deferred log lines of ``node`` on a thread of their own.

    ``node`` is created with ``start_parameter_services=False``; the services keep their names
    (``<node>/set_parameters`` ... in the node's namespace, what ``ros2 param`` calls), carried
    by a hidden node (``_<node>_parameters``, not in ``ros2 node list``) whose executor the
    thread spins. The node's parameter callbacks (validation, snapshots, parameter events) thus
    run on that thread; :class:`~axis_common.ros_params.LiveParameters` hands the loop a
    snapshot under a lock. :meth:`log` queues a line for the thread to write: rclpy's logger
    looks up its caller's source file on every call (about 1 ms here), too much for a sample.

    Call :meth:`start` once the node's callbacks are registered, :meth:`close` before the node
    is destroyed (it writes what is still queued).
    """

    def __init__(self, node) -> None:
        import rclpy
        from rclpy.parameter_service import ParameterService

        from .transport import new_executor

        self.node = node
        self.host = rclpy.create_node(f"_{node.get_name()}_parameters",
                                      namespace=node.get_namespace(), context=node.context,
                                      use_global_arguments=False, enable_rosout=False,
                                      start_parameter_services=False)
        self._delegate = _Delegate(node, self.host)  # ParameterService keeps a weak reference
        self.service = ParameterService(self._delegate)
        self.executor = new_executor(node.context)
        self.executor.add_node(self.host)
        self._lines: deque = deque()
        self._held: dict[str, list] = {}  # kind -> [level, text, lines it stands for, since]
        self._tokens: dict[str, list] = {}  # kind -> [tokens, when counted]
        self._stop = threading.Event()
        self._writing = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, daemon=True,
                                            name=f"{self.node.get_name()} side work")
            self._thread.start()

    def _serve(self) -> None:
        ok, spin_once = self.node.context.ok, self.executor.spin_once
        while not self._stop.is_set():
            try:
                if not ok():
                    break
                SLACK.wait()
                spin_once(timeout_sec=_POLL_S)
            except Exception:  # noqa: BLE001 - the context went down under the spin
                if ok():
                    raise
                break
            self.write_lines()
        self.write_lines(final=True)

    def log(self, level: str, text: str, kind: str = "") -> None:
        """Queue ``text`` at ``level`` (``info``, ``warning``, ``error``): written by the side
        thread as soon as it runs (in the loop's slack), or at once if it is not running. Lines of the same
        ``kind`` (if given): :data:`BURST_LINES` at once, then one every :data:`COALESCE_S`,
        the newest, saying how many it stands for."""
        self._lines.append((level, text, kind))
        if self._thread is None or not self._thread.is_alive():
            self.write_lines()
        else:
            self.executor.wake()  # written now, not at the next poll

    def _take_token(self, kind: str, now: float) -> bool:
        """One line of ``kind`` may be written now (the bucket refills one per COALESCE_S)."""
        bucket = self._tokens.setdefault(kind, [float(BURST_LINES), now])
        bucket[0] = min(float(BURST_LINES), bucket[0] + (now - bucket[1]) / COALESCE_S)
        bucket[1] = now
        if bucket[0] >= 1.0:
            bucket[0] -= 1.0
            return True
        return False

    def _coalesce(self, level: str, text: str, kind: str, now: float) -> bool:
        """True if the line is to be written now; else it is held (the newest of its kind)."""
        held = self._held.get(kind)
        if held is None and self._take_token(kind, now):
            return True
        count, since = (held[2] + 1, held[3]) if held is not None else (1, now)
        self._held[kind] = [level, text, count, since]
        return False

    def _release(self, now: float, final: bool) -> list[tuple[str, str]]:
        out = []
        for kind, (level, text, count, since) in list(self._held.items()):
            if final or self._take_token(kind, now):
                del self._held[kind]
                more = f" (the last of {count} such lines in {now - since:.2g} s)"
                out.append((level, text + (more if count > 1 else "")))
        return out

    def write_lines(self, final: bool = False) -> None:
        """Write the queued lines (coalesced by kind); ``final``: also every held one."""
        with self._writing:
            lines, now, ready = self._lines, time.perf_counter(), []
            while lines:
                try:
                    level, text, kind = lines.popleft()
                except IndexError:
                    break
                if not kind or self._coalesce(level, text, kind, now):
                    ready.append((level, text))
            ready += self._release(now, final)
            for level, text in ready:
                self._write(level, text)

    def _write(self, level: str, text: str) -> None:
        SLACK.wait()
        try:
            getattr(self.node.get_logger(), level)(text)
        except Exception:  # noqa: BLE001 - the context is gone: stderr, same format
            print(f"[{level.upper()}] [{self.node.get_name()}]: {text}", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        """Stop the thread (within about :data:`_POLL_S`), write what is queued, destroy the
        host node."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self.write_lines(final=True)
        try:
            self.executor.remove_node(self.host)
            self.executor.shutdown(timeout_sec=0.5)
        except Exception:  # noqa: BLE001 - the context may be gone already
            pass
        try:
            self.host.destroy_node()
        except Exception:  # noqa: BLE001
            pass
