"""Helpers for tests that do what the ``ros2`` command line would (it has no wheels here).

* :func:`resolve_executable` is what ``ros2 run PKG EXE`` does to find the program:
  ``ament_index_python.get_package_prefix(PKG) + /lib/PKG/EXE``, which must be an executable
  file. ``ros2 run`` then executes that path directly (its shebang names the interpreter).
* :func:`ros2_run_argv` gives the argv ``ros2 run PKG EXE args...`` would execute.
* :func:`allocate_domain_id` / :func:`release_domain_id` hand out ROS_DOMAIN_IDs in 1..100
  that no other cooperating process on this machine holds at the same time (an exclusive
  ``flock`` on a file per id under the temp dir, held until released). The ``ros_domain_id``
  fixture in conftest.py uses them.

Importable from any test module (``from ros_helpers import resolve_executable``): pytest puts
this directory on ``sys.path`` (rootdir conftest, no ``__init__.py``), and conftest.py makes
sure of it.
"""
from __future__ import annotations

import errno
import fcntl
import itertools
import os
import tempfile
from pathlib import Path

__all__ = [
    "PACKAGES", "EXECUTABLES", "REPO_ROOT", "resolve_executable", "ros2_run_argv",
    "package_share", "allocate_domain_id", "release_domain_id", "DomainIdLease",
]

REPO_ROOT = Path(__file__).resolve().parent.parent

# Package dependency order: each package may depend only on those before it
# (axis_common <- hydraulic_plant, reference_gen, ppc_controller <- axis_runtime <- axis_offline).
PACKAGES = ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller",
            "axis_runtime", "axis_offline")

# (package, executable, module providing main) for every console script the packages declare.
EXECUTABLES = (
    ("hydraulic_plant", "plant_node", "hydraulic_plant.plant_node"),
    ("reference_gen", "reference_node", "reference_gen.reference_node"),
    ("ppc_controller", "controller_node", "ppc_controller.controller_node"),
    ("axis_runtime", "recorder_node", "axis_runtime.recorder_node"),
    ("axis_offline", "simulate", "axis_offline.simulate_cli"),
    ("axis_offline", "study", "axis_offline.study_cli"),
    ("axis_offline", "report", "axis_offline.report"),
    ("axis_offline", "tune", "axis_offline.tuning"),
    ("axis_offline", "reproduce", "axis_offline.reproduction"),
    ("axis_runtime", "composed_node", "axis_runtime.composed"),
    ("axis_runtime", "play", "axis_runtime.playback"),
    ("axis_runtime", "param", "axis_runtime.param_cli"),
    ("axis_runtime", "lifecycle", "axis_runtime.lifecycle_cli"),
    ("axis_runtime", "live_bridge", "axis_runtime.live_bridge"),
    ("axis_runtime", "launch", "axis_runtime.launcher"),
    ("axis_runtime", "graph_agent", "axis_runtime.graph_agent"),
)


def resolve_executable(package: str, executable: str) -> str:
    """Path of ``executable`` of ``package`` exactly as ``ros2 run`` resolves it.

    Raises ``ament_index_python.packages.PackageNotFoundError`` if the package is not in the
    ament index (AMENT_PREFIX_PATH: source install/setup.bash, i.e. scripts/env.sh), and
    ``FileNotFoundError`` if the package has no such executable file.
    """
    from ament_index_python.packages import get_package_prefix

    prefix = get_package_prefix(package)
    path = os.path.join(prefix, "lib", package, executable)
    if not os.path.isfile(path):
        raise FileNotFoundError(
            errno.ENOENT, f"No executable found ({package} {executable})", path)
    if not os.access(path, os.X_OK):
        raise PermissionError(errno.EACCES, f"Not executable ({package} {executable})", path)
    return path


def ros2_run_argv(package: str, executable: str, *args: str) -> list[str]:
    """The argv that ``ros2 run package executable args...`` executes."""
    return [resolve_executable(package, executable), *args]


def package_share(package: str) -> str:
    """``get_package_share_directory(package)``."""
    from ament_index_python.packages import get_package_share_directory

    return get_package_share_directory(package)


# --- ROS_DOMAIN_ID allocation -----------------------------------------------------------

DOMAIN_MIN, DOMAIN_MAX = 1, 100
_LOCK_DIR = Path(tempfile.gettempdir()) / "ppc_ros_domain_ids"
_counter = itertools.count()


class DomainIdLease:
    """A ROS_DOMAIN_ID held exclusively (among processes using this module) until released."""

    def __init__(self, domain_id: int, fd: int):
        self.domain_id = domain_id
        self._fd = fd

    def release(self) -> None:
        if self._fd >= 0:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = -1

    def __int__(self) -> int:
        return self.domain_id

    def __enter__(self) -> "DomainIdLease":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _excluded() -> set[int]:
    try:
        return {int(os.environ.get("ROS_DOMAIN_ID", "0"))}  # the session's own domain
    except ValueError:
        return set()


def allocate_domain_id() -> DomainIdLease:
    """Lease a ROS_DOMAIN_ID in 1..100, distinct from every other live lease on this machine.

    The search starts at a place derived from this process's pid and a per-process counter,
    so successive tests and concurrent pytest runs spread over the range; ids are locked
    with ``flock`` (released automatically if the process dies). Never returns the
    ROS_DOMAIN_ID of the test session itself.
    """
    _LOCK_DIR.mkdir(mode=0o777, exist_ok=True)
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    start = (os.getpid() * 7 + next(_counter) * 13) % span
    excluded = _excluded()
    for i in range(span):
        domain_id = DOMAIN_MIN + (start + i) % span
        if domain_id in excluded:
            continue
        fd = os.open(_LOCK_DIR / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainIdLease(domain_id, fd)
    raise RuntimeError(f"all ROS_DOMAIN_IDs {DOMAIN_MIN}..{DOMAIN_MAX} are leased")


def release_domain_id(lease: DomainIdLease) -> None:
    lease.release()
