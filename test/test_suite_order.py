"""The order of the suite's parallel phase: test/module_durations.txt, made from a pytest
``--durations`` report by scripts/dev/module_durations.py, names test modules that exist, and
the collected tests come longest module first (test/conftest.py)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

HERE = Path(__file__).resolve().parent
TOOL = HERE.parent / "scripts" / "dev" / "module_durations.py"
REPORT = """\
============================= slowest durations ==============================
12.50s call     test/test_b.py::test_one[x]
0.25s setup    test/test_a.py::test_two
3.00s teardown test/test_b.py::test_three
1.75s call     test/test_a.py::test_two
(12 durations < 0.005s hidden.  Use -vv to show these durations.)
"""


def test_the_tool_sums_each_module_and_orders_them_longest_first(tmp_path):
    log = tmp_path / "report.log"
    log.write_text(REPORT)
    out = subprocess.run([sys.executable, str(TOOL), str(log)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[1:] == ["15.5 test_b.py", "2.0 test_a.py"]
    log.write_text("no durations here\n")
    out = subprocess.run([sys.executable, str(TOOL), str(log)], capture_output=True, text=True)
    assert out.returncode == 1 and out.stderr.count("\n") == 1, out.stderr
    out = subprocess.run([sys.executable, str(TOOL), str(tmp_path / "none.log")],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "cannot read" in out.stderr, out.stderr


def test_the_table_names_existing_modules_and_orders_the_collection(request):
    from conftest import module_seconds

    seconds = module_seconds()
    assert len(seconds) > 20
    missing = sorted(name for name in seconds if not (HERE / name).is_file())
    assert not missing, f"test/module_durations.txt names modules that are gone: {missing}"
    order = [item.path.name for item in request.session.items]
    first_seen = list(dict.fromkeys(order))
    known = [name for name in first_seen if name in seconds]
    assert [seconds[n] for n in known] == sorted((seconds[n] for n in known), reverse=True)
