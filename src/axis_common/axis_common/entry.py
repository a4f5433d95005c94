"""Entry points that a Ctrl-C before a program handles it ends quietly.

A program's imports (rclpy, numpy, numba, the kernels) take up to about a second, and a
SIGINT then raised KeyboardInterrupt inside some module's import: its traceback printed and
the process died by the signal. Every executable starts through this module instead:

* the console scripts (``ros2 run``): each package's ``entry`` module names its executables
  with :func:`guarded`;
* the scripts: ``python -m axis_common.entry MODULE [ARG ...]`` runs ``MODULE.main()`` with
  ``sys.argv`` as ``python -m MODULE [ARG ...]`` would give it.

From this module's import on, until the program's ``main`` starts, a SIGINT ends the process
at once with status 130 (128 + SIGINT, as a shell reports it) and nothing printed (its
handler, installed at import: so import this module from entry points only; a SIGINT that
was ignored, as in a shell's background job, stays ignored). ``main`` then gets Python's
usual KeyboardInterrupt, and one that it lets escape ends the process the same way. Once
``main`` has returned, the first SIGINT is ignored (:func:`_finishing`). At import, too:
one BLAS thread unless the user set a count (:mod:`axis_common.threads`). Only the
standard library is imported here.
"""
from __future__ import annotations

import importlib
import os
import signal
import sys
from typing import Callable, NoReturn

from axis_common.threads import one_blas_thread

one_blas_thread()  # before the program imports numpy

__all__ = ["guarded", "run_module", "EXIT_INTERRUPTED"]

#: a program interrupted before it handled the interrupt: 128 + SIGINT
EXIT_INTERRUPTED = 130


def _interrupted(*_signal) -> NoReturn:
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)  # modules may be half imported: no interpreter teardown


def _finishing(*_signal) -> None:
    """SIGINT once ``main`` has returned: its work is done and its status decided, so the first
    Ctrl-C in the interpreter's exit (atexit work, a Dask cluster closing) is ignored instead of
    raising there (a traceback, a death by the signal: status -2); a second one ends at once."""
    if _finishing.seen:
        _interrupted()
    _finishing.seen = True


_finishing.seen = False
_GUARDING = signal.getsignal(signal.SIGINT) is signal.default_int_handler
if _GUARDING:
    signal.signal(signal.SIGINT, _interrupted)


def _start(module_name: str, function: str, as_script: bool = False):
    try:
        module = importlib.import_module(module_name)
        run = getattr(module, function)
        if as_script:
            sys.argv[0] = module.__file__  # what ``python -m MODULE`` puts there
        if signal.getsignal(signal.SIGINT) is _interrupted:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            return run()
        finally:
            if _GUARDING:
                signal.signal(signal.SIGINT, _finishing)
    except KeyboardInterrupt:
        _interrupted()


def guarded(target: str) -> Callable[[], object]:
    """The console-script function for ``"package.module:function"``."""
    module_name, _, function = target.partition(":")

    def main():
        return _start(module_name, function)

    main.__qualname__ = main.__name__ = function
    main.__doc__ = f"Run {target}; a Ctrl-C before or out of it: status 130, no traceback."
    return main


def run_module(module_name: str) -> NoReturn:
    """``python -m module_name``'s run of its ``main()``, the same guard; exits with its
    status."""
    sys.exit(_start(module_name, "main", as_script=True))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python -m axis_common.entry MODULE [ARG ...]", file=sys.stderr)
        sys.exit(2)
    run_module(sys.argv.pop(1))
