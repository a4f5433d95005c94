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


def pytest_configure(config):
    config.addinivalue_line("markers", "faults: the fault-injection suite (test_faults.py): "
                            "signals to the nodes of real runs; its table is "
                            "docs/RELIABILITY.md")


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
