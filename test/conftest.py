"""Test-session set-up shared by every test module.

* DDS discovery is kept on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST is forced
  for the test process and everything it starts.
* The project packages normally come from the colcon install that scripts/env.sh builds and
  sources (scripts/test.sh does both). Only if they are not importable (pytest run by hand
  without the environment) are src/* put on sys.path, so that pure-Python tests still run;
  tests of the ament index / executables then fail with a hint.
* Fixtures: ``ros_domain_id`` (an int, unique among concurrently running tests on this
  machine) and ``ros_env`` (a copy of os.environ with that ROS_DOMAIN_ID and LOCALHOST
  discovery) for tests that start processes.
* Helpers such as ``resolve_executable`` (what ``ros2 run`` does) live in ros_helpers.py:
  ``from ros_helpers import resolve_executable``.
* Kinds of tests (markers): every test has exactly one of ``unit`` (no process started, no
  rclpy node, no DDS), ``graph`` (starts processes or nodes, uses DDS) and ``faults`` (the
  fault-injection modules that scripts/reliability.sh runs); ``slow`` marks, whatever its
  kind, a test that alone takes more than about 15 s. A module states its kind with one
  ``pytestmark = pytest.mark.KIND`` line after its imports; a test of another kind in it
  carries its own ``@pytest.mark.KIND``, which replaces the module's (the nearest kind wins).
  Collection fails, naming the test, if a test has no kind or two at the same level.
  ``scripts/test.sh --fast`` runs ``-m "unit and not slow"``.
"""
from __future__ import annotations

import importlib.util
import os
import signal
import sys
from pathlib import Path

import pytest

# A suite started in the background by a non-interactive shell inherits SIGINT ignored, and so
# would every process a test starts (an ignored signal stays ignored across exec): the Ctrl-C
# tests would then time out instead of testing anything. A handler here is reset to the
# default action in each child at exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

_TEST_DIR = Path(__file__).resolve().parent
_REPO_ROOT = _TEST_DIR.parent
if str(_TEST_DIR) not in sys.path:
    sys.path.insert(0, str(_TEST_DIR))

from ros_helpers import PACKAGES, allocate_domain_id  # noqa: E402


def _add_sources_if_needed() -> list[str]:
    added = []
    for package in PACKAGES:
        if importlib.util.find_spec(package) is None:
            src = _REPO_ROOT / "src" / package
            if src.is_dir() and str(src) not in sys.path:
                sys.path.insert(0, str(src))
                added.append(str(src))
    return added


_SOURCES_ADDED = _add_sources_if_needed()

from axis_common.threads import one_blas_thread  # noqa: E402

# the project's executables run with one BLAS thread (axis_common.threads), and so do the
# tests that call its code in this process, and every process they start
one_blas_thread()


KINDS = ("unit", "graph", "faults")

def module_seconds() -> dict[str, float]:
    """Seconds of each test module in the parallel phase, as last measured
    (test/module_durations.txt, written by scripts/dev/module_durations.py)."""
    table = Path(__file__).with_name("module_durations.txt")
    seconds = {}
    for line in table.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            value, name = line.split()
            seconds[name] = float(value)
    return seconds


def pytest_configure(config):
    config.addinivalue_line("markers", "unit: starts no process, no rclpy node, no DDS "
                            "(scripts/test.sh --fast runs the unit tests that are not slow)")
    config.addinivalue_line("markers", "graph: starts processes or ROS nodes, uses DDS")
    config.addinivalue_line("markers", "faults: the fault-injection modules that "
                            "scripts/reliability.sh runs (signals, full disks, foreign "
                            "runs); their table is docs/RELIABILITY.md")
    config.addinivalue_line("markers", "slow: takes more than about 15 s on its own, "
                            "whatever its kind (not in scripts/test.sh --fast)")
    config.addinivalue_line("markers", "serial: its outcome depends on wall-clock timing "
                            "(realtime runs, fault injection): scripts/test.sh runs these "
                            "alone, after the others ran on three workers; every faults test "
                            "is serial unless it is untimed")
    config.addinivalue_line("markers", "untimed: a faults test whose outcome does not depend "
                            "on wall-clock timing (lockstep runs: the plant waits for every "
                            "command, a pause only makes the run longer): it runs beside "
                            "the others, not alone")


def _kind_marks(item) -> tuple[list, object]:
    """The kind marks at the level nearest to ``item`` that has any (the test itself, its
    class, its module) and that node; ``([], None)`` if no level has one."""
    for node in reversed(item.listchain()):  # the test itself first
        marks = [m for m in node.own_markers if m.name in KINDS]
        if marks:
            return marks, node
    return [], None


@pytest.hookimpl(tryfirst=True)  # before -m deselects: every collected test is checked
def pytest_collection_modifyitems(session, config, items):
    """Every collected test has exactly one kind (KINDS); a test's own kind replaces its
    module's. The kind is moved onto each test, so that ``-m`` sees only that one."""
    bad = []
    for item in items:
        marks, node = _kind_marks(item)
        if len(marks) != 1:
            bad.append((item, marks))
        elif node is not item:
            item.own_markers.append(marks[0])
    if bad:
        item, marks = bad[0]
        more = (f" (and {len(bad) - 1} more test{'s' if len(bad) > 2 else ''})"
                if len(bad) > 1 else "")
        what = ("no kind marker" if not marks else
                "more than one kind marker (" + ", ".join(m.name for m in marks) + ")")
        raise pytest.UsageError(
            f"{item.nodeid}{more}: {what}; give its module one `pytestmark = "
            f"pytest.mark.unit` (or graph, faults) line, or the test its own decorator "
            f"(see test/conftest.py)")
    for item in items:
        for node in item.listchain():
            if node is not item:
                node.own_markers[:] = [m for m in node.own_markers if m.name not in KINDS]
    # the modules that take longest first (a module not in the table last): pytest-xdist
    # hands out modules in this order (scripts/test.sh: --no-loadscope-reorder, else it orders
    # them by their number of tests), so none of them is left for the end, run by one worker
    # while the others have nothing left to do
    seconds = module_seconds()
    items.sort(key=lambda it: -seconds.get(it.path.name, 0.0))
    for item in items:  # fault injection measures timing too: never beside another test
        if item.get_closest_marker("faults") and not item.get_closest_marker("serial") \
                and not item.get_closest_marker("untimed"):
            item.add_marker(pytest.mark.serial)


def pytest_sessionfinish(session, exitstatus):
    from reliability_table import write_tables

    write_tables()


def pytest_report_header(config):
    lines = [f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '(unset)')} "
             f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"]
    if _SOURCES_ADDED:
        lines.append("project packages not installed: using sources from " + ", ".join(
            _SOURCES_ADDED) + " (source scripts/env.sh for the colcon install)")
    return lines


@pytest.fixture
def ros_domain_id():
    """A ROS_DOMAIN_ID (1..100) no other test on this machine holds while this test runs.

    Pass it to processes a test starts (``env["ROS_DOMAIN_ID"] = str(ros_domain_id)``, or use
    ``ros_env``) or to ``rclpy.init(domain_id=...)``.
    """
    lease = allocate_domain_id()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros_env(ros_domain_id):
    """os.environ copy for child processes: own ROS_DOMAIN_ID, LOCALHOST discovery."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env
