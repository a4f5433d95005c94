"""The teardown's last resort: a process exit that fires while a C call holds the GIL.

A node's middleware teardown was seen spinning for minutes inside a C call after a finished
run; the Python watchdog timer of ``teardown`` could not fire (it needs the GIL). These
tests hold the GIL the same way, in a real process: ``ctypes.PyDLL`` calls ``sleep`` without
releasing it.
"""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from reliability_table import Case, record_case

pytestmark = [pytest.mark.faults,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux timers")]

HOLD_GIL = "import ctypes; ctypes.PyDLL(None).sleep(30)"  # a C call that keeps the GIL


def _run(code: str, timeout: float = 25.0) -> tuple[int, str, float]:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout)
    return proc.returncode, proc.stderr, time.monotonic() - start


def test_a_python_timer_cannot_fire_while_the_gil_is_held():
    """The premise: threading.Timer (teardown's first watchdog) waits for the C call."""
    code = ("import os, threading; t = threading.Timer(0.5, lambda: os._exit(9)); "
            "t.daemon = True; t.start(); import ctypes; ctypes.PyDLL(None).sleep(3)")
    status, _, wall = _run(code)
    # due at 0.5 s, the timer's exit (9) can come only once the 3 s call has returned, if at
    # all (the interpreter may end first: 0)
    assert status in (0, 9) and wall >= 2.9, (status, wall)


@pytest.mark.parametrize("status", [0, 3, 130])
def test_exit_later_ends_a_process_stuck_with_the_gil_with_its_status(status):
    code = ("from axis_common.exit_timer import exit_later; "
            f"assert exit_later(1.0, {status}, dump_after_s=0.5) is not None; " + HOLD_GIL)
    got, stderr, wall = _run(code)
    assert got == status
    assert wall < 10.0  # not the 30 s of the call
    # the stacks were dumped first: where the process was stuck
    assert "Timeout (0:00:00.500000)!" in stderr and 'File "<string>", line 1' in stderr, stderr


def test_a_cancelled_exit_timer_does_not_fire():
    code = ("import time; from axis_common.exit_timer import exit_later; "
            "w = exit_later(0.3, 7, dump_after_s=0.2); w.cancel(); time.sleep(1.0)")
    status, stderr, _ = _run(code)
    assert status == 0 and "Timeout" not in stderr


def test_teardown_exits_with_the_run_status_when_closing_a_node_holds_the_gil():
    """node_support.teardown around a node whose close() is stuck in a C call: the process
    ends with the status the run had (here 0) about a second after the Python watchdog's
    time, with the stacks on stderr naming the stuck close()."""
    code = ("import ctypes; from axis_common import node_support as ns\n"
            "class Stuck:\n"
            "    def close(self):\n"
            "        ctypes.PyDLL(None).sleep(60)\n"
            "ns.teardown([Stuck()], 'stuck_node', 0)\n"
            "raise SystemExit(42)  # not reached\n")
    status, stderr, wall = _run(code, timeout=40.0)
    assert status == 0, stderr
    assert 5.0 <= wall < 20.0, wall
    assert "in close" in stderr, stderr
    record_case(Case("node teardown stuck in a C call that holds the GIL, after a finished run",
                     "any", "the process exits with the run's status about 6 s later (its "
                     "Python watchdog cannot run), every thread's stack on stderr",
                     f"status {status} after {wall:.1f} s; the stack names the stuck close()",
                     ok=True))
