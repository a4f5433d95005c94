"""A process exit that fires even while a thread holds the GIL: the teardown's last resort.

Main entry: :func:`exit_later` (a POSIX ``SIGEV_THREAD`` timer whose expiry calls ``_exit``,
after a GIL-free stack dump). Why a Python timer is not enough: docs/ARCHITECTURE.md, "A node's
start and end". Linux with glibc only; elsewhere :func:`exit_later` returns None.
"""
from __future__ import annotations

import ctypes
import faulthandler
import sys
from typing import Optional

__all__ = ["ExitTimer", "exit_later"]

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _SigevThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigevUnion(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("thread", _SigevThread)]


class _Sigevent(ctypes.Structure):  # struct sigevent, 64 bytes
    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int),
                ("un", _SigevUnion)]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("interval", _Timespec), ("value", _Timespec)]


class ExitTimer:
    """An armed exit; :meth:`cancel` disarms it (and the stack dump) once the work is done."""

    def __init__(self, libc, timer: ctypes.c_void_p, dumps: bool) -> None:
        self._libc, self._timer, self._dumps = libc, timer, dumps

    def cancel(self) -> None:
        if self._timer is not None:
            self._libc.timer_delete(self._timer)
            self._timer = None
        if self._dumps:
            faulthandler.cancel_dump_traceback_later()
            self._dumps = False


def exit_later(delay_s: float, status: int, dump_after_s: Optional[float] = None
               ) -> Optional[ExitTimer]:
    """``_exit(status)`` after ``delay_s`` [s] unless cancelled, GIL or not; with
    ``dump_after_s`` the stacks of every thread go to stderr after that time first. None where
    it cannot be armed (not Linux / glibc, or ``timer_create`` failed)."""
    if not sys.platform.startswith("linux") or not 0 <= int(status) <= 255:
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        notify = ctypes.cast(libc._exit, ctypes.c_void_p).value
        event = _Sigevent()
        event.notify = _SIGEV_THREAD
        event.value = int(status) or None  # sigval: _exit's argument (None: 0)
        event.un.thread.function = notify
        timer = ctypes.c_void_p()
        if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            return None
        whole = int(delay_s)
        spec = _Itimerspec(value=_Timespec(whole, int((delay_s - whole) * 1e9)))
        if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
            libc.timer_delete(timer)
            return None
    except (OSError, AttributeError, ValueError):
        return None
    dumps = dump_after_s is not None
    if dumps:
        faulthandler.dump_traceback_later(dump_after_s, exit=False, file=sys.stderr)
    return ExitTimer(libc, timer, dumps)
