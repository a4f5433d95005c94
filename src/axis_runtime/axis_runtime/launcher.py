"""Start the node graph of one run, wait for it to finish, stop it cleanly on a signal.

The program behind ``scripts/launch.sh`` and ``ros2 run axis_runtime launch`` (options:
``--help``). Main entry: :func:`main`; the processes: :mod:`axis_runtime.launch_processes`, the
arguments: :mod:`axis_runtime.launch_config`. What it starts, in which order, its outputs,
signals and exit statuses: docs/NODES.md, "The launcher".
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from .launch_processes import (FASTDDS_PROFILE, READY_RECORDER, LaunchError, Node, NodeSpec,
                               Interrupts, cpu_count, describe, graph_plan, node_argv, plant_name,
                               resolve_executables, spawn_error_status, start_awake_loops,
                               stop_awake_loops, summary_field, tail_lines)

if TYPE_CHECKING:
    from .launch_config import Launch

__all__ = ["Launcher", "main", "set_environment"]

PROG = "launch.sh"
READY_TIMEOUT_S = 30.0  # the live bridge's URL, the recorder's subscription
FINISH_TIMEOUT_S = 15.0  # the others' own end after the plant's
#: stop_group: signal, seconds to wait after it. SIGKILL comes 10 s after SIGINT: a node ends
#: by itself within axis_common.node_support.TEARDOWN_LAST_RESORT_S (6 s) of starting its
#: teardown, even with a middleware stuck in it, and the recorder starts its teardown within
#: drain_time (0.5 s) + finishing the file; a SIGKILL before that (8 s until now) killed a
#: recorder that was about to exit by itself (launch.sh status 137). SIGTERM changes nothing
#: for the graph's nodes (rclpy's and the recorder's handlers treat it as SIGINT), it is for
#: a wrapper or a process that has no handler.
STOP_STEPS = (("INT", 5.0), ("TERM", 5.0), ("KILL", 2.0))
#: stop_all: the recorder's SIGINT comes when the others are gone or this long after theirs.
#: A node publishes nothing after its SIGINT (rclpy shuts its context down at once), but its
#: teardown can take up to TEARDOWN_LAST_RESORT_S; a recorder kept waiting for that past its
#: peer_lost_time (3 s) closed the file by itself, as if the plant had been lost.
RECORDER_GRACE_S = 1.5
#: stop_all: how long a recorder still starting may take to open its recording before its
#: SIGINT (in its imports a SIGINT ended it with a traceback and no recording at all)
RECORDER_OPEN_S = 10.0
#: the launcher's own helper processes run as ``python -m MODULE`` through the entry guard
#: (a Ctrl-C in their imports: status 130, no traceback)
_GUARDED = (sys.executable, "-m", "axis_common.entry")


def _write(line: str, err: bool = False) -> None:
    """One line, flushed (stdout and stderr may share a file); a closed reader is dropped."""
    stream = sys.stderr if err else sys.stdout
    try:
        print(line, file=stream, flush=True)
    except (OSError, ValueError):  # the run goes on; what is still buffered goes nowhere
        try:
            fd = os.open(os.devnull, os.O_WRONLY)
            os.dup2(fd, stream.fileno())
            os.close(fd)
        except (OSError, ValueError):
            pass


def log(text: str, err: bool = False) -> None:
    _write(f"{PROG}: {text}", err)


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


class Exit(Exception):
    """The launch ends with this status (everything it started is stopped already)."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


class Launcher:
    """One run: the nodes of :func:`graph_plan` started, watched, stopped and reaped."""

    def __init__(self, launch: Launch, paths: dict, interrupts: Interrupts, *,
                 use_ros2: bool = False, wrapper: str = "",
                 recorder_args: tuple[str, ...] = ()) -> None:
        self.launch, self.paths, self.interrupts = launch, paths, interrupts
        self.use_ros2, self.wrapper, self.recorder_args = use_ros2, wrapper, recorder_args
        self.out = launch.out
        self.plant = plant_name(launch.compose)
        self.nodes: dict[str, Node] = {}  # in start order
        self.awake: list = []
        self.agent: subprocess.Popen | None = None
        self.agent_said = False  # wait_agent's line printed

    # ------------------------------------------------------------------ the run
    def run(self) -> int:
        try:
            self.check_interrupt()
            if self.launch.keep_awake:
                self._keep_awake()
            return self._run()
        except Exit as done:
            return done.status
        finally:  # whatever happened: no node and no busy loop outlives the launcher
            if any(node.running() for node in self.nodes.values()):
                self.stop_all()
            stop_awake_loops(self.awake)
            self.stop_agent()

    def _run(self) -> int:
        launch = self.launch
        log(f"run {launch.run_id}: {launch.labels}, {launch.duration!r} s ({launch.samples} "
            f"samples), ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID') or '0'}, discovery "
            f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')} -> {self.out}")
        start, later = time.monotonic(), []
        self.start_agent()
        for spec in graph_plan(launch, self.recorder_args):
            # realtime: the agent there before the plant can start its run (a join would
            # stall it); lockstep: only delayed by one, so not waited for before the plant
            if spec.name == self.plant and launch.mode == "realtime":
                self.wait_agent()
            self.start_node(spec)
            if spec.name == self.plant:
                self.wait_agent()
            if spec.ready and spec.first:
                self.wait_ready(spec.name, *spec.ready)
            elif spec.ready:
                later.append(spec)
            if spec.name == "live_bridge":
                url = re.search(r"live view on ws://[0-9.:]*", _read(self._log(spec.name)))
                log(f"{url.group(0) if url else ''}: open it in Foxglove (Open connection > "
                    f"Foxglove WebSocket)")
        for spec in later:
            self.wait_ready(spec.name, *spec.ready)
        if launch.managed:
            self.bring_up()
        self.wait_plant()
        self.wait_others_end()
        for name, node in self.nodes.items():
            # a node the launcher stopped may exit non-zero, except the recorder: its status
            # says whether the file is finished and complete (5: samples lost, 4: foreign)
            if (node.rc or 0) != 0 and (not node.stopped or name == "recorder"):
                self.fail(name, node.rc)
        log(self.summary(time.monotonic() - start))
        self.finish_message()
        return 0

    def _keep_awake(self) -> None:
        count = cpu_count()
        try:
            self.awake = start_awake_loops(count)
        except OSError as exc:
            log(f"WARNING: cannot keep the CPUs awake (chrt: {exc.strerror or exc}); the run "
                f"goes on without", err=True)
            return
        log(f"keeping {count} CPU(s) awake: SCHED_IDLE busy loops "
            + " ".join(str(proc.pid) for proc in self.awake))

    def start_agent(self) -> None:
        """The graph agent (:mod:`axis_runtime.graph_agent`) first, so that lifecycle.sh and
        param.sh join no new participant into the running graph (waited for by
        :meth:`wait_agent` before the plant starts: the other nodes start meanwhile); none
        with ``AXIS_GRAPH_AGENT=off``."""
        from .graph_agent import OFF_ENV

        if os.environ.get(OFF_ENV, "").lower() == "off":
            log(f"no graph agent ({OFF_ENV}=off): lifecycle.sh and param.sh join the graph "
                f"with a participant of their own")
            return
        try:
            with open(self._log("graph_agent"), "wb") as out:
                self.agent = subprocess.Popen([*_GUARDED, "axis_runtime.graph_agent"],
                                              stdout=out, stderr=subprocess.STDOUT,
                                              stdin=subprocess.DEVNULL)
        except OSError as exc:
            log(f"WARNING: no graph agent ({exc.strerror or exc}): lifecycle.sh and param.sh "
                f"join the graph with a participant of their own", err=True)

    def wait_agent(self) -> None:
        """Until the agent serves (30 s at most). Without it (it did not start, or another
        one serves the domain) the tools join as before: said."""
        from .graph_agent import READY

        if self.agent is None or self.agent_said:
            return
        self.agent_said = True
        path = self._log("graph_agent")
        deadline = time.monotonic() + READY_TIMEOUT_S
        while READY not in (text := _read(path)) and self.agent.poll() is None \
                and time.monotonic() < deadline:
            self.check_interrupt()
            self.interrupts.pause(0.05)
        if READY in text:
            log(f"graph agent (pid {self.agent.pid}) serves lifecycle.sh and param.sh -> {path}")
        else:
            last = (text.strip().splitlines() or ["no output"])[-1]
            log(f"WARNING: no graph agent of this run ({last}): lifecycle.sh and param.sh "
                f"join the graph with a participant of their own", err=True)

    def stop_agent(self) -> None:
        agent, self.agent = self.agent, None
        if agent is None or agent.poll() is not None:
            return
        agent.terminate()
        try:
            agent.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            agent.kill()
            agent.wait()

    def _log(self, name: str) -> Path:
        return self.out / f"{name}.log"

    def start_node(self, spec: NodeSpec) -> None:
        self.check_interrupt()  # nothing more starts once a signal came
        path = self._log(spec.name)
        argv = node_argv(spec.name, spec.pkg, spec.exe, spec.args,
                         self.paths[spec.pkg, spec.exe], self.launch.rt_priority,
                         self.wrapper, self.use_ros2)
        try:
            node = Node(spec.name, argv, path)
        except OSError as exc:
            log(f"ERROR: cannot start {spec.name} ({argv[0]}: {exc.strerror or exc}); stopping "
                f"the others", err=True)
            self.stop_all()
            self.finish_message()
            raise Exit(spawn_error_status(exc)) from None
        self.nodes[spec.name] = node
        log(f"started {spec.name} (pid {node.pid}) -> {path}")

    def wait_ready(self, name: str, text: str, what: str) -> None:
        """Until the node logs ``text``; its end fails the run, and so does a 30 s wait."""
        node, path = self.nodes[name], self._log(name)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while text not in _read(path):
            self.check_interrupt()
            node.reap()
            if node.rc is not None:
                self.fail(name, node.rc)
            if time.monotonic() >= deadline:
                log(f"ERROR: {what} did not get ready within {READY_TIMEOUT_S:.0f} s", err=True)
                self.stop_all()
                raise Exit(1)
            self.interrupts.pause(0.1)

    def bring_up(self) -> None:
        """``--managed``: configure the plant and the controller, then activate them, in that
        order (``lifecycle_cli bringup``, its lines in DIR/lifecycle.log); its failure fails
        the run."""
        from .launch_config import CONTROLLER, PLANT

        ns = self.launch.namespace.rstrip("/")
        names = [f"{ns}/{PLANT}", f"{ns}/{CONTROLLER}"]
        path = self.out / "lifecycle.log"
        with open(path, "wb") as out:
            proc = subprocess.Popen([*_GUARDED, "axis_runtime.lifecycle_cli",
                                     "bringup", *names, "--timeout", f"{READY_TIMEOUT_S:g}"],
                                    stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL)
        try:
            while proc.poll() is None:
                self.check_interrupt()
                for node in self.nodes.values():
                    node.reap()
                    if node.rc is not None and node.rc != 0:
                        self.fail(node.name, node.rc)
                self.interrupts.pause(0.1)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        lines = _read(path).strip().splitlines()
        for line in lines:
            log(f"lifecycle: {line}")
        if proc.returncode != 0:
            log(f"ERROR: the managed bring-up failed (status {proc.returncode}): "
                f"{lines[-1] if lines else 'no output'}; stopping the others", err=True)
            self.stop_all()
            raise Exit(1)

    def wait_plant(self) -> None:
        plant = self.nodes[self.plant]
        while True:
            self.check_interrupt()
            self.watch_others()
            plant.reap()
            if plant.rc is not None:
                if plant.rc != 0:
                    self.fail(self.plant, plant.rc)
                return
            self.interrupts.pause(0.2)

    def wait_others_end(self) -> None:
        """The plant finished: the others stop on its final status (15 s, else stopped); the
        live bridge ends with the run."""
        deadline = time.monotonic() + FINISH_TIMEOUT_S
        while True:
            self.check_interrupt()
            self.watch_others()
            if not any(node.running() for name, node in self.nodes.items()
                       if name != "live_bridge"):
                break
            if time.monotonic() >= deadline:
                log(f"nodes still running {FINISH_TIMEOUT_S:.0f} s after the plant finished: "
                    f"stopping them")
                self.stop_all()
                break
            self.interrupts.pause(0.2)
        if "live_bridge" in self.nodes:
            self.stop_group(["live_bridge"])

    def watch_others(self) -> None:
        """A node other than the plant exiting non-zero is a failure (the live bridge's end is
        a warning: the viewer is optional)."""
        for name, node in list(self.nodes.items()):
            if name == self.plant or not node.reap():
                continue
            if name == "live_bridge" and not node.stopped:
                node.stopped = True
                log(f"WARNING: the live bridge {describe(node.rc, self.out)}; the run goes on "
                    f"without the live view (see {self._log(name)})", err=True)
                continue
            if node.rc != 0 and not node.stopped:
                self.fail(name, node.rc)

    def summary(self, elapsed: float) -> str:
        found = re.findall(r"run finished: .*", _read(self._log(self.plant)))
        line = found[-1] if found else ""

        def field(key: str) -> str:
            return summary_field(line, key)

        extra = ""
        if self.launch.mode == "realtime":
            extra = (f", late commands {field('late')}, period p50 {field('period_p50')} ms "
                     f"p99 {field('period_p99')} ms max {field('period_max')} ms")
        return (f"done: {self.launch.labels}: {field('samples') or '?'} samples in "
                f"{field('wall') or '?'} s wall ({field('realtime_ratio') or '?'}x real time)"
                f"{extra}; {int(elapsed)} s in all")

    # ------------------------------------------------------------------ ending
    def check_interrupt(self) -> None:
        if not self.interrupts.received:
            return
        log(f"{self.interrupts.received} received: stopping every node (recorder last)")
        self.stop_all()
        self.finish_message()
        raise Exit(self.interrupts.status())  # of the latest signal, as a shell's trap

    def fail(self, name: str, rc: int) -> None:
        log(f"ERROR: node {name} {describe(rc, self.out)}; stopping the others. Last lines of "
            f"{self._log(name)}:", err=True)
        for line in tail_lines(self._log(name), 15):
            _write("    " + line, err=True)
        self.stop_all()
        self.finish_message()
        raise Exit(rc or 1)

    def finish_message(self) -> None:
        if (self.out / "run").is_dir():
            log(f"recording: {self.out}/run (rosbag2 bag: metadata.yaml, run_0.mcap)")
        log(f"parameters: {self.launch.params}; logs: {self.out}/*.log")

    def stop_all(self) -> None:
        """The nodes first, the recorder last (SIGINT: it finishes the file) once they are
        gone or RECORDER_GRACE_S after their SIGINT; then the rest of each one's stop steps;
        all reaped."""
        others = [name for name in self.nodes if name != "recorder"]
        recorder = ["recorder"] if "recorder" in self.nodes else []
        gone = not others or self.signal_and_wait(RECORDER_GRACE_S, "INT", others)
        if recorder:
            self.let_recorder_open()
            self.signal_and_wait(0.0, "INT", recorder)
        if not gone:  # SIGINT sent: its wait goes on, then SIGTERM and SIGKILL
            self.stop_group(others, ((None, STOP_STEPS[0][1] - RECORDER_GRACE_S),
                                     *STOP_STEPS[1:]))
        if recorder:
            self.stop_group(recorder, ((None, STOP_STEPS[0][1]), *STOP_STEPS[1:]))
        for node in self.nodes.values():
            node.reap()

    def let_recorder_open(self) -> None:
        """Until the recorder has opened its recording (its ready line), it has ended, or
        RECORDER_OPEN_S have passed: the graph may stop while the recorder still starts (a
        second graph on the domain, met at once), and a recording is then still written, if
        empty (test_run_identity's two graphs: no recording and a traceback in one
        clean-clone run)."""
        node, path = self.nodes["recorder"], self._log("recorder")
        deadline = time.monotonic() + RECORDER_OPEN_S
        while READY_RECORDER not in _read(path) and not node.reap() and node.running() \
                and time.monotonic() < deadline:
            time.sleep(0.05)

    def stop_group(self, names: list[str], steps=STOP_STEPS) -> None:
        """Each step in turn (by default SIGINT, then SIGTERM, then SIGKILL; a signal None:
        only the wait) to those still running."""
        alive = [name for name in names if self.nodes[name].running()]
        for i, (sig, seconds) in enumerate(steps):
            if not alive or self.signal_and_wait(seconds, sig, alive):
                return
            if i + 1 < len(steps):
                log(f"still running after SIG{sig or 'INT'}: "
                    f"{self.running_names(alive)}: sending SIG{steps[i + 1][0]}")

    def signal_and_wait(self, seconds: float, sig: str | None, names: list[str]) -> bool:
        """Send ``sig`` (None: none) to each that runs, then wait until they are all gone
        (True) or ``seconds`` have passed (False)."""
        for name in names:
            node = self.nodes[name]
            if sig and node.running() and node.signal(getattr(signal, f"SIG{sig}")):
                node.stopped = True
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            left = False
            for name in names:
                node = self.nodes[name]
                if not node.reap() and node.running():
                    left = True
            if not left:
                return True
            self.interrupts.pause(0.1)
        return False

    def running_names(self, names: list[str]) -> str:
        return ",".join(name for name in names if self.nodes[name].running())


def set_environment(launch: Launch) -> dict:
    """What every node inherits (ROS_DOMAIN_ID, discovery range, unbuffered output, the
    launcher's pid, the Fast DDS profile written to DIR/fastdds.xml unless the user has one);
    returns the executables as ``ros2 run`` resolves them. Raises :class:`LaunchError`."""
    env = os.environ
    if launch.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(launch.domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["AXIS_PARENT_PID"] = str(os.getpid())  # the nodes end with the launcher, even SIGKILLed
    if not (env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE")) \
            and (env.get("RMW_IMPLEMENTATION") or "rmw_fastrtps_cpp").startswith("rmw_fastrtps"):
        path = launch.out / "fastdds.xml"
        try:
            path.write_text(FASTDDS_PROFILE)
        except OSError as exc:
            raise LaunchError(f"ERROR: cannot write {path}: {exc.strerror or exc}") from None
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return resolve_executables()


def main(argv: list[str] | None = None) -> NoReturn:
    """The launcher's process (``scripts/launch.sh``, ``ros2 run axis_runtime launch``):
    :func:`launch_graph`, then the process ends with its status at once, output flushed
    (``os._exit``). The interpreter's finalization gives every Python signal handler back
    to the default, so a Ctrl-C there ended the launcher by the signal (status -2, its
    status 4 lost: a clean-clone run, the SIGINT while a stopped graph's launcher was
    ending); nothing of the launcher's is left to finalize by then."""
    code = launch_graph(argv)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def launch_graph(argv: list[str] | None = None) -> int:
    """Prepare, start and run one graph; its exit status."""
    interrupts = Interrupts()  # first: from here on a signal is noted, never a traceback
    try:
        from .launch_config import prepare  # numpy, yaml, rclpy: after the handlers

        launch = prepare(argv)  # argparse exits 2 (bad argument) or 0 (--help) itself
        if isinstance(launch, int):
            return launch
        paths = set_environment(launch)
        launcher = Launcher(launch, paths, interrupts, use_ros2=shutil.which("ros2") is not None,
                            wrapper=os.environ.get("PPC_NODE_WRAPPER", ""),
                            recorder_args=tuple(os.environ.get("PPC_RECORDER_ARGS", "").split()))
        return launcher.run()
    except LaunchError as exc:
        log(str(exc), err=True)
        return exc.status
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        log(f"ERROR: {type(exc).__name__}: {exc}", err=True)
        return 1
    finally:
        interrupts.close(restore_handlers=False)


if __name__ == "__main__":
    main()
