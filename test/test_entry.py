"""A Ctrl-C while a program is still starting ends it quietly: status 130, no traceback.

Real processes, the ways users start them: a console script (``ros2 run``'s path) and the
scripts. Each gets SIGINT to its process group (what a terminal's Ctrl-C sends) at several
instants of its first second: in the interpreter's imports (rclpy, numpy, numba, the kernels)
and after. Before axis_common.entry guarded the imports, the early ones ended with a
KeyboardInterrupt traceback and a death by the signal (status -2).
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest

from ros_helpers import REPO_ROOT, resolve_executable

pytestmark = pytest.mark.graph

#: the imports after whose end the SIGINT comes (Python's own PYTHONPROFILEIMPORTTIME lines
#: say when each import by an import statement ends): the guard's own module (its handler is
#: in place from then on, the package's entry module still running), then heavy ones
MARKERS = {
    "plant_node": ("axis_common.entry", "rclpy", "numpy"),
    "simulate": ("axis_common.entry", "numpy", "axis_offline.closed_loop"),
    "simulate.sh": ("numpy", "axis_offline.closed_loop"),
    "launch.sh": ("numpy", "rclpy"),
}


def _command(kind: str, out: str) -> list[str]:
    if kind == "plant_node":  # a node waiting for its peers after its imports
        return [resolve_executable("hydraulic_plant", "plant_node")]
    if kind == "simulate":
        return [resolve_executable("axis_offline", "simulate"), "--duration", "20",
                "--out", out]
    if kind == "simulate.sh":
        return ["bash", str(REPO_ROOT / "scripts" / "simulate.sh"), "--duration", "20",
                "--out", out]
    return ["bash", str(REPO_ROOT / "scripts" / "launch.sh"), "--duration", "5",
            "--no-record", "--out", out]


@contextlib.contextmanager
def _group(command: list[str], env: dict, cwd):
    """``command`` in a process group of its own (a terminal's foreground job), output in one
    pipe; SIGKILLed on the way out if still running."""
    proc = subprocess.Popen(command, env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _interrupt_after(command: list[str], marker: str, env: dict, cwd) -> tuple[int, str]:
    """Start ``command``, SIGINT its group once the import of ``marker`` ended: status, text
    (without the import-time lines)."""
    lines = []
    with _group(command, {**env, "PYTHONPROFILEIMPORTTIME": "1"}, cwd) as proc:
        for raw in proc.stdout:
            line = raw.decode(errors="replace")
            lines.append(line)
            if line.startswith("import time:") and line.rsplit("|", 1)[-1].strip() == marker:
                os.killpg(proc.pid, signal.SIGINT)
                break
        else:
            pytest.fail(f"no import of {marker} seen: {''.join(lines)[-2000:]}")
        lines.append(proc.communicate(timeout=60)[0].decode(errors="replace"))
    text = "".join(line for line in "".join(lines).splitlines(keepends=True)
                   if not line.startswith("import time:"))
    return proc.returncode, text


@pytest.mark.parametrize("kind", MARKERS)
def test_a_ctrl_c_during_the_imports_is_status_130_without_a_traceback(kind, ros_env, tmp_path):
    for marker in MARKERS[kind]:
        code, text = _interrupt_after(_command(kind, str(tmp_path / marker)), marker, ros_env,
                                      tmp_path)
        assert "Traceback" not in text and "KeyboardInterrupt" not in text, (marker, text)
        assert code == 130, (marker, code, text)


@pytest.mark.parametrize("tool,args", [("param.sh", ["get", "/axis/nobody", "x"]),
                                       ("lifecycle.sh", ["get", "/axis/nobody"])])
def test_a_ctrl_c_of_a_tool_waiting_for_a_node_is_status_130_and_quiet(tool, args, ros_env,
                                                                      tmp_path):
    """param.sh / lifecycle.sh waiting for a node that is not there: Ctrl-C ends them at once
    with 130 and nothing printed, not after their timeout."""
    env = {**ros_env, "AXIS_GRAPH_AGENT": "off"}
    command = ["bash", str(REPO_ROOT / "scripts" / tool), *args, "--timeout", "30"]
    with _group(command, env, tmp_path) as proc:
        time.sleep(3.0)  # imports done, waiting for the node's services
        assert proc.poll() is None, proc.communicate()[0]
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        text = proc.communicate(timeout=30)[0].decode(errors="replace")
        took = time.monotonic() - t0
    assert (proc.returncode, text) == (130, ""), (proc.returncode, text)
    assert took < 10.0, took  # not the 30 s timeout


def test_a_ctrl_c_after_main_returned_keeps_its_status(tmp_path, ros_env):
    """A program whose main has returned 3 and whose exit still works (an atexit handler of 3
    s, as a Dask cluster's closing): the first SIGINT then is ignored, status 3, nothing
    printed (Python raised KeyboardInterrupt in the handler: a traceback; a study.sh SIGINTed
    just as it finished died by the signal, status -2, in a clean-clone run); a second SIGINT
    ends it at once with 130."""
    (tmp_path / "late_exit.py").write_text(
        "import atexit, sys, time\n"
        "def main():\n"
        "    atexit.register(time.sleep, 3.0)\n"
        "    print('main returned', flush=True)\n"
        "    return 3\n")
    env = {**ros_env, "PYTHONPATH": f"{tmp_path}:{ros_env.get('PYTHONPATH', '')}"}
    for sigints in (1, 2):
        with _group([sys.executable, "-m", "axis_common.entry", "late_exit"], env,
                    tmp_path) as proc:
            assert proc.stdout.readline() == b"main returned\n"
            time.sleep(0.5)  # in the atexit handler
            for _ in range(sigints):
                os.killpg(proc.pid, signal.SIGINT)
                time.sleep(0.2)
            t0 = time.monotonic()
            text = proc.communicate(timeout=30)[0].decode(errors="replace")
            took = time.monotonic() - t0
        assert text == "", (sigints, text)
        assert proc.returncode == (3 if sigints == 1 else 130), (sigints, proc.returncode)
        if sigints == 2:
            assert took < 1.5, took  # not the rest of the 3 s


@pytest.mark.unit
def test_a_program_runs_with_one_blas_thread_unless_the_user_set_a_count(tmp_path):
    """axis_common.threads: every executable (through axis_common.entry) and the processes it
    starts see OPENBLAS_NUM_THREADS=1 before numpy loads OpenBLAS; a count of the user's
    stays."""
    (tmp_path / "blas_probe.py").write_text(
        "import os, subprocess, sys\n"
        "def main():\n"
        "    import numpy\n"
        "    child = subprocess.run([sys.executable, '-c', 'import os; "
        "print(os.environ.get(\"OPENBLAS_NUM_THREADS\"))'], capture_output=True, text=True)\n"
        "    print(os.environ.get('OPENBLAS_NUM_THREADS'), child.stdout.strip())\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = f"{tmp_path}:{env.get('PYTHONPATH', '')}"
    for given, want in ((None, "1 1"), ("3", "3 3")):
        run_env = env if given is None else {**env, "OPENBLAS_NUM_THREADS": given}
        out = subprocess.run([sys.executable, "-m", "axis_common.entry", "blas_probe"],
                             env=run_env, capture_output=True, text=True, timeout=60)
        assert (out.returncode, out.stdout.strip()) == (0, want), (given, out.stderr)
