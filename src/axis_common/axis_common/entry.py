"""Entry points that a Ctrl-C before a program handles it ends quietly.

A program's imports (rclpy, numpy, numba, the kernels) take up to about a second, and a
SIGINT then raised KeyboardInterrupt inside some module's import: its traceback printed and
the process died by the signal. Every executable starts through this module instead, so a
KeyboardInterrupt that reaches it (one during the imports; a program's ``main`` handles
SIGINT itself from then on) ends the process at once with status 130 (128 + SIGINT, as a
shell reports it) and nothing printed:

* the console scripts (``ros2 run``): each package's ``entry`` module names its executables
  with :func:`guarded`;
* the scripts: ``python -m axis_common.entry MODULE [ARG ...]`` runs MODULE as ``python -m
  MODULE [ARG ...]`` would.

Only the standard library is imported here.
"""
from __future__ import annotations

import importlib
import os
import runpy
import sys
from typing import Callable, NoReturn

__all__ = ["guarded", "run_module", "EXIT_INTERRUPTED"]

#: a program interrupted before it handled the interrupt: 128 + SIGINT
EXIT_INTERRUPTED = 130


def _interrupted() -> NoReturn:
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)  # modules may be half imported: no interpreter teardown


def guarded(target: str) -> Callable[[], object]:
    """The console-script function for ``"package.module:function"``."""
    module_name, _, function = target.partition(":")

    def main():
        try:
            return getattr(importlib.import_module(module_name), function)()
        except KeyboardInterrupt:
            _interrupted()

    main.__qualname__ = main.__name__ = function
    main.__doc__ = f"Run {target}; a Ctrl-C it does not handle: status 130, no traceback."
    return main


def run_module(module_name: str) -> None:
    """``python -m module_name`` (``sys.argv[0]`` its file), the same guard."""
    try:
        runpy.run_module(module_name, run_name="__main__", alter_sys=True)
    except KeyboardInterrupt:
        _interrupted()


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python -m axis_common.entry MODULE [ARG ...]", file=sys.stderr)
        sys.exit(2)
    run_module(sys.argv.pop(1))
