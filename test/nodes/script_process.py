"""Run a test script or an installed executable as a child process and follow its stdout.

``ScriptProcess(argv, env)`` starts the process (stdout piped and read by a thread, stderr to a
file so that a chatty child can never block on a full pipe), :meth:`wait_for` returns the
next stdout line matching a predicate, :meth:`signal`/:meth:`wait_exit` end it.
"""
from __future__ import annotations

import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from nodes.node_process import child_env

NODES_DIR = Path(__file__).resolve().parent


def script_argv(script: str, *args: str) -> list[str]:
    """``python test/nodes/<script> args...`` with the test's interpreter."""
    return [sys.executable, str(NODES_DIR / script), *args]


class ScriptProcess:
    def __init__(self, argv: list[str], domain_id: int, env: dict | None = None) -> None:
        self.argv = argv
        fd, self.stderr_path = tempfile.mkstemp(prefix="script_stderr_", suffix=".log")
        self._stderr = os.fdopen(fd, "w")
        self.proc = subprocess.Popen(argv, env=env or child_env(domain_id),
                                     stdout=subprocess.PIPE, stderr=self._stderr, text=True)
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stdout: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.stdout.append(line)
            self.lines.put(line)

    @property
    def stderr_text(self) -> str:
        if not self._stderr.closed:
            self._stderr.flush()
        return Path(self.stderr_path).read_text()

    def wait_for(self, predicate, timeout_s: float = 30.0) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(
                    f"{self.argv[1:2]}: no matching output in {timeout_s} s; "
                    f"stdout={self.stdout[-10:]} stderr={self.stderr_text[-2000:]}")
            try:
                line = self.lines.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    raise AssertionError(
                        f"{self.argv[1:2]} exited ({self.proc.returncode}) before matching "
                        f"output; stdout={self.stdout[-10:]} stderr={self.stderr_text[-2000:]}"
                    ) from None
                continue
            if predicate(line):
                return line

    def signal(self, signum) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signum)

    def wait_exit(self, timeout_s: float = 30.0) -> int:
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"{self.argv[:2]} did not exit within {timeout_s} s; "
                                 f"stderr={self.stderr_text[-2000:]}") from None
        self._thread.join(timeout=5)
        self._stderr.close()
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
