"""The ``ros2 run`` path on the built workspace (scripts/env.sh builds and sources it).

There is no ros2 CLI here; ``ros2 run PKG EXE`` is ``get_package_prefix(PKG)/lib/PKG/EXE``
executed directly, so resolving the executables through the ament index of <repo>/install
and running them is the same path.
"""
from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ros_helpers import EXECUTABLES, PACKAGES, REPO_ROOT, package_share, resolve_executable

pytestmark = pytest.mark.unit

ament_packages = pytest.importorskip("ament_index_python.packages")

HINT = ("not in the ament index of this workspace: run the tests with scripts/test.sh "
        "(or `source scripts/env.sh` first)")


def _prefix(pkg: str) -> str:
    try:
        return ament_packages.get_package_prefix(pkg)
    except ament_packages.PackageNotFoundError:
        pytest.fail(f"{pkg} {HINT}")


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_is_in_ament_index_of_this_workspace(pkg):
    prefix = _prefix(pkg)
    assert Path(prefix).resolve() == (REPO_ROOT / "install" / pkg).resolve(), (
        f"{pkg} resolves to {prefix}, not this workspace's install/ (another overlay first?)")
    _content, where = ament_packages.get_resource("packages", pkg)
    assert Path(where).resolve() == Path(prefix).resolve()
    marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / pkg
    assert marker.is_file(), f"{marker} missing"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_share_directory_has_package_xml(pkg):
    _prefix(pkg)
    share = Path(package_share(pkg))
    xml = share / "package.xml"
    assert xml.is_file(), f"{xml} missing"
    assert f"<name>{pkg}</name>" in xml.read_text(encoding="utf-8")


def test_config_files_in_axis_runtime_share():
    configs = sorted(p.name for p in (REPO_ROOT / "config").glob("*.yaml"))
    if not configs:
        pytest.skip("no config/*.yaml in the repository yet")
    _prefix("axis_runtime")
    share = Path(package_share("axis_runtime")) / "config"
    missing = [c for c in configs if not (share / c).is_file()]
    assert not missing, (f"not installed in {share}: {missing} "
                         "(rebuild: PPC_ENV_FORCE_BUILD=1 source scripts/env.sh)")


@pytest.mark.parametrize("pkg,exe,module", EXECUTABLES, ids=[e[1] for e in EXECUTABLES])
def test_executable_resolves_like_ros2_run(pkg, exe, module):
    prefix = _prefix(pkg)
    path = resolve_executable(pkg, exe)
    assert path == os.path.join(prefix, "lib", pkg, exe)
    assert os.access(path, os.X_OK)
    with open(path, "rb") as f:
        first = f.readline().decode("utf-8", "replace").strip()
    assert first.startswith("#!"), f"{path} has no shebang"
    interpreter = first[2:].split()[0]
    assert os.access(interpreter, os.X_OK), f"{path}: interpreter {interpreter} not executable"


def test_resolve_executable_rejects_unknown_names():
    _prefix("ppc_controller")
    with pytest.raises(FileNotFoundError):
        resolve_executable("ppc_controller", "no_such_node")
    with pytest.raises(ament_packages.PackageNotFoundError):
        resolve_executable("no_such_package_xyz", "node")


def _colcon_list() -> dict[str, tuple[str, str]]:
    if importlib.util.find_spec("colcon_core") is None:
        pytest.skip("colcon is not installed")
    out = subprocess.run(
        [sys.executable, "-c",
         "import sys; from colcon_core.command import main; sys.argv[0] = 'colcon'; "
         "sys.exit(main())",
         "--log-base", os.devnull, "list", "--base-paths", str(REPO_ROOT / "src")],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120, check=True).stdout
    rows = {}
    for line in out.splitlines():
        parts = line.split("\t")
        if len(parts) == 3:
            rows[parts[0]] = (parts[1], parts[2])
    return rows


@pytest.mark.graph
def test_colcon_identifies_ament_python_packages():
    rows = _colcon_list()
    for pkg in PACKAGES:
        assert pkg in rows, f"colcon list does not show {pkg}: {rows}"
        path, kind = rows[pkg]
        assert kind == "(ros.ament_python)", (
            f"{pkg} is {kind}: colcon did not accept its package.xml as a ROS package")
        assert Path(path).resolve() == (REPO_ROOT / "src" / pkg).resolve()


STARTUP_S = 3.0
STOP_TIMEOUT_S = 15.0


NODES = [e for e in EXECUTABLES if e[1].endswith("_node")]
TOOLS = [e for e in EXECUTABLES if not e[1].endswith("_node")]


@pytest.mark.parametrize("pkg,exe,module", TOOLS, ids=[e[1] for e in TOOLS])
@pytest.mark.graph
def test_tool_executable_answers_help(pkg, exe, module, ros_env, tmp_path):
    """`ros2 run axis_runtime|axis_offline TOOL --help` reaches the tool (the scripts call the same code)."""
    _prefix(pkg)
    proc = subprocess.run([resolve_executable(pkg, exe), "--help"], env=ros_env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage:"), proc.stdout


@pytest.mark.parametrize("pkg,exe,module", NODES, ids=[e[1] for e in NODES])
@pytest.mark.graph
def test_executable_starts_and_stops_on_sigint(pkg, exe, module, ros_env, tmp_path):
    """`ros2 run PKG EXE` with no arguments: it starts (no crash within a few seconds; the
    composed graph may have finished its whole run by then, exit 0) and ends after SIGINT
    (Ctrl-C), as under ros2 run."""
    assert importlib.util.find_spec(module) is not None, module
    _prefix(pkg)
    argv = [resolve_executable(pkg, exe)]
    if exe == "recorder_node":  # the recorder refuses to start without a file (exit 2)
        argv += ["--ros-args", "-p", f"output_path:={tmp_path / 'run.mcap'}"]
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(out, "wb") as fo, open(err, "wb") as fe:
        proc = subprocess.Popen(argv, env=ros_env, cwd=tmp_path, stdout=fo, stderr=fe,
                                stdin=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + STARTUP_S
            while time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.1)
            early = proc.poll()
            if early is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                    pytest.fail(f"{exe} did not stop within {STOP_TIMEOUT_S} s of SIGINT; "
                                f"stderr:\n{err.read_text(errors='replace')[-3000:]}")
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = err.read_text(errors="replace")
    finished = exe == "composed_node" and early == 0 and "run finished" in text
    assert early is None or finished, (
        f"`ros2 run {pkg} {exe}` exited with {early} within {STARTUP_S} s; stderr:\n"
        + text[-3000:])
