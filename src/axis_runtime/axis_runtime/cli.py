"""What the command-line tools share: one-line errors and exit statuses, never a traceback."""
from __future__ import annotations

import argparse
import sys
from typing import Callable

__all__ = ["EXIT_BAD_INPUT", "fail", "run_cli", "Parser", "real", "whole", "ros_init",
           "ros_shutdown", "host_ros"]

#: Exit status for bad input (a file, a flag, a parameter).
EXIT_BAD_INPUT = 2
#: whether the ROS context belongs to a host (axis_runtime.graph_agent) that runs the tools
_HOSTED: list[bool] = [False]


def host_ros() -> None:
    """This process's default ROS context is initialised and stays: the tools run in it
    (:func:`ros_init` and :func:`ros_shutdown` leave it alone)."""
    _HOSTED[0] = True


def ros_init() -> None:
    """A tool's ``rclpy.init()``, unless a host's context serves it."""
    if not _HOSTED[0]:
        import rclpy

        rclpy.init()


def ros_shutdown() -> None:
    """A tool's ``rclpy.try_shutdown()``, unless a host's context serves it."""
    if not _HOSTED[0]:
        import rclpy

        rclpy.try_shutdown()


def fail(prog: str, message: str, status: int = EXIT_BAD_INPUT) -> int:
    """Print ``prog: error: message`` on stderr; return ``status``."""
    print(f"{prog}: error: {message}", file=sys.stderr, flush=True)
    return status


def run_cli(prog: str, body: Callable[[object], int], args: object,
            interrupted: int = 130) -> int:
    """``body(args)``; Ctrl-C gives ``interrupted``, any other exception one line and 1."""
    try:
        return body(args)
    except KeyboardInterrupt:
        return interrupted
    except Exception as exc:  # noqa: BLE001 - never a traceback for a user
        return fail(prog, f"{type(exc).__name__}: {exc}", 1)


class Parser(argparse.ArgumentParser):
    """argparse whose refusal of an argument is one line, ``prog: error: message (usage:
    prog --help)``, with status :data:`EXIT_BAD_INPUT` (argparse prints the usage first)."""

    def error(self, message: str):
        text = " ".join(str(message).split())
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {text[:400]} (usage: {self.prog} "
                                  f"--help)\n")


def real(text: str) -> float:
    """argparse type: a finite number, read with the project's number grammar
    (docs/PARAMETERS.md, "How values are read"; ``inf`` and ``nan`` named as such)."""
    from axis_common.yaml_io import read_number

    try:
        return float(read_number(text))
    except (ValueError, OverflowError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def whole(text: str) -> int:
    """argparse type: an integer, read with the project's number grammar."""
    from axis_common.yaml_io import read_number

    try:
        value = read_number(text)
    except (ValueError, OverflowError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not isinstance(value, int):
        raise argparse.ArgumentTypeError(f"'{text[:40]}' is not an integer")
    return value
