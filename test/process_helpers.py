"""Process and log helpers for tests that start real processes (/proc, log files).

``from process_helpers import alive, processes_with, wait_text, stop_processes``.
"""
from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

__all__ = ["alive", "processes_with", "wait_text", "free_port", "stop_processes"]


def alive(pid: int) -> bool:
    """The process exists and is not a zombie (/proc/<pid>/stat state)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return text[text.rindex(")") + 2:].split()[0] not in ("Z", "X")


def processes_with(marker: str) -> dict[int, str]:
    """Live processes (not this one) whose command line contains ``marker``: pid -> line."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(
                errors="replace")
        except OSError:
            continue
        if marker in cmdline and alive(int(entry)):
            found[int(entry)] = cmdline
    return found


def wait_text(path: Path, text: str, timeout_s: float) -> None:
    """Until ``path`` holds ``text``; an AssertionError with the file's content after
    ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.05)
    raise AssertionError(f"no '{text}' in {path}: "
                         f"{path.read_text(errors='replace') if path.exists() else '(none)'}")


def free_port() -> int:
    """A localhost TCP port nobody listens on (bound and released)."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def stop_processes(*procs) -> None:
    """SIGTERM each ``subprocess.Popen`` still running, SIGKILL after 20 s, and reap it."""
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


#: a line of Fast DDS's own log (its stdout consumer: time stamp, ``[CATEGORY Kind]``), colour
#: codes removed: e.g. its shared-memory transport's "Failed init_port" when it replaced a port
#: a killed process left in /dev/shm (the middleware's, printed whatever our code does)
_FASTDDS_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} \[[A-Z0-9_]+ "
                           r"(Error|Warning|Info)\] ")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def own_lines(text: str) -> list[str]:
    """The non-empty lines of a process's output that are not Fast DDS's own log lines."""
    lines = [_ANSI.sub("", ln) for ln in text.splitlines() if ln.strip()]
    return [ln for ln in lines if not _FASTDDS_LINE.match(ln)]
