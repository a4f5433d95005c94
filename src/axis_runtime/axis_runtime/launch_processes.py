"""The launcher's processes: what each node is started as, and the primitives to run them.

Pure parts (unit-tested in test/test_launcher.py): :func:`graph_plan` (which nodes, in which
order, with which ``--ros-args``), :func:`node_argv` (the command of one node: ``ros2 run``, the
installed executable, ``chrt -f N`` or ``PPC_NODE_WRAPPER``), :func:`rt_prefix` (who gets
SCHED_FIFO), :func:`exit_status` / :func:`describe` (a process's end as the shell states it),
:func:`summary_field`. Process parts: :func:`resolve_executables` (``ros2 run``'s lookup),
:class:`Node` (one node in its own process group), :class:`Interrupts` (SIGINT / SIGTERM /
SIGHUP noted, never a KeyboardInterrupt; waits wake on a signal or a child's end) and the
``--keep-cpus-awake`` loops. Standard library only.
"""
from __future__ import annotations

import errno
import os
import re
import selectors
import signal
import subprocess
from pathlib import Path
from typing import NamedTuple

__all__ = ["EXECUTABLES", "FASTDDS_PROFILE", "READY_LIVE", "READY_RECORDER", "LaunchError",
           "NodeSpec", "graph_plan", "plant_name", "rt_prefix", "node_argv", "exit_status",
           "signal_name", "describe", "summary_field", "tail_lines", "resolve_executables",
           "Node", "Interrupts", "start_awake_loops", "stop_awake_loops"]

#: every executable a launch may start; all must be installed (checked before anything starts)
EXECUTABLES = (("hydraulic_plant", "plant_node"), ("reference_gen", "reference_node"),
               ("ppc_controller", "controller_node"), ("axis_runtime", "recorder_node"),
               ("axis_runtime", "live_bridge"), ("axis_runtime", "composed_node"))

#: Fast DDS announces a participant every 3 s after its first 0.5 s: with localhost-only
#: discovery a node started after the recorder did not see it for up to 3 s (measured), and the
#: first messages went unrecorded. Unless the user has a profile of their own, the nodes get
#: this one (DIR/fastdds.xml): an announcement every 0.25 s (discovery traffic only).
FASTDDS_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by scripts/launch.sh: SPDP announcement every 0.25 s instead of 3 s; writers'
     heartbeat every 0.1 s instead of 3 s, so a reader's acknowledgement (what a node waits for
     before it exits) and a repair after a pause come within 0.1 s -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ppc_launch_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="ppc_launch_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""

READY_LIVE = "live view on ws://"  # axis_runtime.live_bridge.READY_TEXT (not imported: foxglove)
READY_RECORDER = "recording "  # the recorder's line once it is subscribed

#: one SCHED_IDLE busy loop: it ends once the launcher ($1) is gone, even SIGKILLed
AWAKE_LOOP = ('while kill -0 "$1" 2>/dev/null; do i=0\n'
              '            while [ "$i" -lt 5000 ]; do i=$((i + 1)); done; done')


class LaunchError(Exception):
    """Ends the launch before a node started: the message (one line) and the exit status."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


class NodeSpec(NamedTuple):
    name: str  #: node (and log file) name
    pkg: str
    exe: str
    args: tuple[str, ...]
    ready: tuple[str, str] | None  #: (log text, what) the node logs once it is ready
    #: its ready line is waited for before the next node starts (else once all are started)
    first: bool = False


# ------------------------------------------------------------------------------- pure parts
def plant_name(compose: bool) -> str:
    """The process whose end is the run's end (and whose log has the summary)."""
    return "composed_node" if compose else "hydraulic_plant"


def graph_plan(launch, recorder_args: tuple[str, ...] = ()) -> list[NodeSpec]:
    """The nodes of ``launch`` (a :class:`axis_runtime.launch_config.Launch`) in start order:
    the live bridge first (waited for: a busy port fails before anything else starts), the
    recorder, then the reference generator, the controller and the plant last, or the
    composed node. The recorder's start is waited for once all are started: they start
    alongside it (each waits for it to subscribe before the run starts)."""
    ns = f"__ns:={launch.namespace}"
    ros = ("--ros-args", "-r", ns, "--params-file", str(launch.params))
    plan = []
    if launch.live is not None:
        plan.append(NodeSpec("live_bridge", "axis_runtime", "live_bridge",
                             ("--ros-args", "-r", ns, "-p", f"port:={launch.live}"),
                             (READY_LIVE, "the live bridge"), first=True))
    if launch.record:
        # quoted: ROS reads a -p value as YAML, and an id of digits only would be an integer
        plan.append(NodeSpec("recorder", "axis_runtime", "recorder_node",
                             (*ros, "-p", f"output_path:={launch.out}/run",
                              "-p", f"run_config:={launch.params}",
                              "-p", f"run_id:='{launch.run_id}'", *recorder_args),
                             (READY_RECORDER, "the recorder")))
    if launch.compose:
        plan.append(NodeSpec("composed_node", "axis_runtime", "composed_node", ros, None))
    else:
        plan += [NodeSpec("reference_gen", "reference_gen", "reference_node", ros, None),
                 NodeSpec("ppc_controller", "ppc_controller", "controller_node", ros, None),
                 NodeSpec("hydraulic_plant", "hydraulic_plant", "plant_node", ros, None)]
    return plan


def rt_prefix(pkg: str, exe: str, priority: int) -> list[str]:
    """``chrt -f N`` for the graph's nodes (plant, controller, reference generator, composed
    node) when ``--rt-priority N`` is not 0; never for the recorder or the live bridge."""
    if priority and (pkg != "axis_runtime" or exe == "composed_node"):
        return ["chrt", "-f", str(priority)]
    return []


def node_argv(name: str, pkg: str, exe: str, args, path: str, priority: int = 0,
              wrapper: str = "", use_ros2: bool = False) -> list[str]:
    """The command of one node, in this order of precedence: ``PPC_NODE_WRAPPER`` (split on
    white space) as ``WRAPPER NAME EXECUTABLE ARGS``; ``chrt -f N EXECUTABLE ARGS``; ``ros2 run
    PKG EXE ARGS`` when the ros2 CLI exists; else ``EXECUTABLE ARGS`` (``path``: what ros2 run
    executes)."""
    words = wrapper.split()
    if words:
        return [*words, name, path, *args]
    prio = rt_prefix(pkg, exe, priority)
    if prio:
        return [*prio, path, *args]
    if use_ros2:
        return ["ros2", "run", pkg, exe, *args]
    return [path, *args]


def exit_status(returncode: int) -> int:
    """A Popen return code as the shell's status: killed by signal N (-N) is 128 + N."""
    return 128 - returncode if returncode < 0 else returncode


def signal_name(number: int) -> str:
    """``kill -l N``: KILL, TERM, RTMIN+1, RTMAX-2, '' for glibc's reserved 32 and 33, else
    the number."""
    rtmin, rtmax = int(signal.SIGRTMIN), int(signal.SIGRTMAX)
    if rtmin <= number <= rtmax:
        if number == rtmin or number == rtmax:
            return "RTMIN" if number == rtmin else "RTMAX"
        if number - rtmin <= (rtmax - rtmin) // 2:
            return f"RTMIN+{number - rtmin}"
        return f"RTMAX-{rtmax - number}"
    if 32 <= number < rtmin:
        return ""
    try:
        return signal.Signals(number).name.removeprefix("SIG")
    except ValueError:
        return str(number)


def describe(rc: int, out: Path) -> str:
    """A node's exit status as text (the recorder's loss count from ``out/recorder.log``)."""
    if rc == 4:
        return "stopped on a message of another run (status 4: a foreign publisher, see its log)"
    if rc == 5:
        try:
            text = (out / "recorder.log").read_text(errors="replace")
        except OSError:
            text = ""
        lost = re.findall(r"lost_total=[0-9]* samples", text)
        return f"reported an incomplete recording (status 5): {lost[-1] if lost else ''}"
    if rc > 128:
        return f"was killed by signal {signal_name(rc - 128)} (status {rc})"
    return f"exited with status {rc}"


def summary_field(summary: str, key: str) -> str:
    """The value of ``key=VALUE`` in the plant's ``run finished: ...`` line ('' if absent;
    the last one if repeated)."""
    match = re.match(rf".* {re.escape(key)}=([^ ]*)",
                     " " + summary.removeprefix("run finished: "))
    return match.group(1) if match else ""


def tail_lines(path: Path, count: int = 15) -> list[str]:
    """The last ``count`` lines of a log file (none if it cannot be read)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 65536))
            data = f.read()
    except OSError:
        return []
    lines = data.split(b"\n")
    if lines and not lines[-1]:
        lines.pop()
    return [line.decode(errors="replace") for line in lines[-count:]]


# ------------------------------------------------------------------------------- processes
def resolve_executables() -> dict[tuple[str, str], str]:
    """What ``ros2 run PKG EXE`` executes, for every one of :data:`EXECUTABLES`:
    ``get_package_prefix(PKG)/lib/PKG/EXE``. Raises :class:`LaunchError` naming one missing."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        raise LaunchError("ERROR: cannot query the ament index") from None
    paths = {}
    for pkg, exe in EXECUTABLES:
        try:
            path = os.path.join(get_package_prefix(pkg), "lib", pkg, exe)
        except PackageNotFoundError:
            path = ""
        if not path or not os.path.isfile(path) or not os.access(path, os.X_OK):
            raise LaunchError(f"ERROR: executable {pkg} {exe} not found (package not built? "
                              f"source scripts/env.sh)")
        paths[pkg, exe] = path
    return paths


class Node:
    """One started node: the leader of its own process group, output to its log file."""

    def __init__(self, name: str, argv: list[str], log: Path) -> None:
        self.name = name
        with open(log, "wb") as f:  # the terminal's Ctrl-C reaches the launcher only
            self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=f,
                                         stderr=subprocess.STDOUT, process_group=0)
        self.rc: int | None = None  #: the shell-style exit status, once reaped
        self.stopped = False  #: the launcher signalled it

    @property
    def pid(self) -> int:
        return self.proc.pid

    def running(self) -> bool:
        return self.rc is None and self.proc.poll() is None

    def reap(self) -> bool:
        """Collect the exit status: True only the once it is collected."""
        if self.rc is not None or self.proc.poll() is None:
            return False
        self.rc = exit_status(self.proc.returncode)
        return True

    def signal(self, sig: int) -> bool:
        """To its process group (under ``ros2 run`` the node is a child of ros2, which does not
        pass a signal on), else to the process itself. True if sent."""
        for send, target in ((os.killpg, self.pid), (os.kill, self.pid)):
            try:
                send(target, sig)
                return True
            except OSError:
                continue
        return False


class Interrupts:
    """SIGINT, SIGTERM and SIGHUP (the terminal closed) noted by name, never raised; a signal
    ignored when the launcher started stays ignored (as a shell's trap, e.g. under nohup).
    :meth:`pause` sleeps until the timeout, a signal or a child's end (SIGCHLD), whichever
    comes first (``signal.set_wakeup_fd``). Construct and close in the main thread."""

    NAMES = {signal.SIGINT: "INT", signal.SIGTERM: "TERM", signal.SIGHUP: "HUP"}
    STATUS = {"INT": 130, "TERM": 143, "HUP": 129}

    def __init__(self) -> None:
        self.received = ""  #: the latest signal's name ("INT", "TERM", "HUP"), "" if none
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(self._write, False)
        self._previous = {}
        for sig in self.NAMES:
            if signal.getsignal(sig) is not signal.SIG_IGN:
                self._previous[sig] = signal.signal(sig, self._note)
        # always: an inherited SIG_IGN would have the kernel reap the nodes, statuses unknown
        self._previous[signal.SIGCHLD] = signal.signal(signal.SIGCHLD, self._note)
        self._wakeup = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._read, selectors.EVENT_READ)

    def _note(self, signum: int, _frame) -> None:
        if signum in self.NAMES:
            self.received = self.NAMES[signum]

    def status(self) -> int:
        """The exit status of the interrupted launch: 130 / 143 / 129."""
        return self.STATUS.get(self.received, 143)

    def pause(self, seconds: float) -> None:
        if seconds > 0:
            self._selector.select(seconds)
        try:
            while os.read(self._read, 4096):
                pass
        except BlockingIOError:
            pass

    def close(self, restore_handlers: bool = True) -> None:
        """Stop waking :meth:`pause`; give the signals their handlers back unless told not to
        (a launcher that is about to exit keeps noting them: no KeyboardInterrupt at its end)."""
        signal.set_wakeup_fd(self._wakeup)
        if restore_handlers:
            for sig, handler in self._previous.items():
                signal.signal(sig, handler)
        self._selector.close()
        os.close(self._read)
        os.close(self._write)


def cpu_count() -> int:
    """The CPUs this process may run on (``nproc``)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def start_awake_loops(count: int) -> list[subprocess.Popen]:
    """``--keep-cpus-awake``: ``count`` busy loops under SCHED_IDLE (``chrt -i 0``: any user
    may), so no CPU halts while the graph runs; each checks every few ms that this process is
    alive, so they end with it even when it is SIGKILLed. Raises OSError if chrt is missing."""
    loops: list[subprocess.Popen] = []
    try:
        for _ in range(count):
            loops.append(subprocess.Popen(
                ["chrt", "-i", "0", "sh", "-c", AWAKE_LOOP, "ppc-keep-awake", str(os.getpid())],
                stdin=subprocess.DEVNULL))
    except OSError:
        stop_awake_loops(loops)
        raise
    return loops


def stop_awake_loops(loops: list[subprocess.Popen]) -> None:
    """SIGKILL them and wait until they are gone (a SCHED_IDLE loop may wait for a slice)."""
    for proc in loops:
        if proc.poll() is None:
            try:
                proc.kill()
            except OSError:
                pass
    for proc in loops:
        proc.wait()
    loops.clear()


def spawn_error_status(exc: OSError) -> int:
    """What a shell returns for a command it cannot execute: 127 not found, else 126."""
    return 127 if exc.errno == errno.ENOENT else 126
