"""Stopping a long offline command (a tuning, a study): SIGINT and SIGTERM, records kept whole.

Main entries: :func:`catch_signals` (both signals raise :class:`Stopped`, a KeyboardInterrupt,
in the main thread; a second one while the command winds down is ignored), :func:`exit_status`
(130 after SIGINT, 143 after SIGTERM), :func:`quiet_worker` (a pool worker leaves the stop to
its parent), :func:`write_json` (temp file + ``os.replace``, the signals held off meanwhile) and
:func:`unwritable` (why an output file could not be written, checked before any work).
docs/OFFLINE.md, "Tuning" and "Studies". No rclpy.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["Stopped", "catch_signals", "exit_status", "signal_name", "quiet_worker",
           "held_signals", "write_json", "unwritable"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []  # the first stop signal
_raised: list[bool] = []  # Stopped has been raised for it
_holding: list[bool] = []  # inside held_signals (nested)


class Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _on_signal(signum: int, frame) -> None:
    if _received:  # already stopping: the wind-down is short, let it finish
        return
    _received.append(signum)
    if not _holding:
        _raised.append(True)
        raise Stopped(signum)


def catch_signals() -> None:
    """SIGINT and SIGTERM raise :class:`Stopped` from now on (main thread only); a signal the
    parent left ignored (a background job's SIGINT) stays ignored."""
    for signum in _SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            signal.signal(signum, _on_signal)


def exit_status() -> int:
    """128 + the stop signal: 130 (SIGINT, also for a KeyboardInterrupt without handler) or
    143 (SIGTERM)."""
    return 128 + (_received[0] if _received else signal.SIGINT)


def signal_name() -> str:
    """``SIGINT`` or ``SIGTERM``: the signal that stopped the command."""
    return signal.Signals(_received[0] if _received else signal.SIGINT).name


def quiet_worker() -> None:
    """Initializer of a worker process: SIGINT ignored (a Ctrl-C reaches the whole process
    group; the parent stops the pool), SIGTERM kills it (how a pool is terminated)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def held_signals():
    """A stop signal (with :func:`catch_signals`) inside the block raises :class:`Stopped`
    when the block ends, not within it."""
    _holding.append(True)
    try:
        yield
    finally:
        _holding.pop()
    if _received and not _raised and not _holding:
        _raised.append(True)
        raise Stopped(_received[0])


def write_json(path: str | os.PathLike, value: Any) -> None:
    """``value`` as JSON (indent 1, numpy scalars as floats) at ``path``, whole or not at all:
    a temporary file beside it, fsync'ed, then ``os.replace``; a stop signal waits for it."""
    target = Path(path)
    with held_signals():
        text = json.dumps(value, indent=1, default=float)
        fd, temp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as stream:
                stream.write(text)
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temp, target)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temp)


def unwritable(path: str | os.PathLike) -> str | None:
    """Why a file could not be written at ``path`` (its directory is made if missing, and a
    probe file created and removed there), or None."""
    target = Path(path)
    if target.is_dir():
        return f"{target} is a directory"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                     suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write {target}: {exc.strerror or exc}"
    if target.exists() and not os.access(target, os.W_OK):
        return f"cannot write {target}: not writable"
    return None
