"""Start a test node script in its own process and follow its output (no mocks: real DDS).

``NodeProcess(script, ros_args, env)`` runs ``python script --ros-args ...`` with the test
process's interpreter and import path, reads stdout/stderr in background threads and offers
:meth:`wait_for` (a stdout line matching a predicate), :meth:`stop` (SIGINT, exit status) and
:meth:`wait_exit`.
"""
from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

NODES_DIR = Path(__file__).resolve().parent


def child_env(domain_id: int) -> dict:
    """os.environ with this test's domain, LOCALHOST discovery and the test's import path."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env


def dds_env(domain_id: int) -> dict:
    """:func:`child_env` plus launch.sh's Fast DDS profile, as the nodes run under it (unless
    the environment names a profile of its own): a writer's heartbeat every 0.1 s instead of
    Fast DDS's 3 s, so what a reader stalled on a loaded machine missed is repaired within
    0.1 s of its resuming, not up to 3 s later, when its publisher may be gone."""
    from axis_runtime.launch_processes import FASTDDS_PROFILE

    env = child_env(domain_id)
    if not (env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE")):
        path = Path(tempfile.gettempdir()) / f"ppc_test_fastdds_{os.getpid()}.xml"
        if not path.exists():
            path.write_text(FASTDDS_PROFILE)
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return env


class NodeProcess:
    def __init__(self, script: str, ros_args: list[str], domain_id: int) -> None:
        argv = [sys.executable, str(NODES_DIR / script)]
        if ros_args:
            argv += ["--ros-args", *ros_args]
        self.proc = subprocess.Popen(argv, env=child_env(domain_id), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._threads = [threading.Thread(target=self._read, args=(self.proc.stdout, True),
                                          daemon=True),
                         threading.Thread(target=self._read, args=(self.proc.stderr, False),
                                          daemon=True)]
        for t in self._threads:
            t.start()

    def _read(self, stream, is_stdout: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            (self.stdout if is_stdout else self.stderr).append(line)
            if is_stdout:
                self.lines.put(line)

    def wait_for(self, predicate, timeout_s: float = 30.0) -> str:
        """Next stdout line for which ``predicate(line)`` is true; AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(
                    f"no matching output within {timeout_s} s; stdout={self.stdout[-20:]} "
                    f"stderr={self.stderr[-20:]} returncode={self.proc.poll()}")
            try:
                line = self.lines.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    raise AssertionError(
                        f"process exited ({self.proc.returncode}) before matching output; "
                        f"stdout={self.stdout[-20:]} stderr={self.stderr[-20:]}") from None
                continue
            if predicate(line):
                return line

    def wait_for_stderr(self, text: str, timeout_s: float = 10.0) -> bool:
        """True once a stderr line contains ``text`` (the reader thread may lag stdout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(text in line for line in list(self.stderr)):
                return True
            time.sleep(0.02)
        return False

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        self.wait_for(lambda line: line == "READY", timeout_s)

    def wait_exit(self, timeout_s: float = 30.0) -> int:
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"process did not exit within {timeout_s} s; "
                                 f"stderr={self.stderr[-20:]}") from None
        for t in self._threads:
            t.join(timeout=5)
        return rc

    def stop(self, timeout_s: float = 15.0) -> int:
        """SIGINT (what Ctrl-C does), then the exit status; kills after ``timeout_s``."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.wait_exit(timeout_s)

    @property
    def stderr_text(self) -> str:
        return "\n".join(self.stderr)
