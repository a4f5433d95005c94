"""Progress bars of the long jobs (tune, reproduce), on real subprocesses of short runs.

With ``--progress`` the bar (count/total, ETA) is on stderr and stdout keeps only its own lines
(no carriage returns, no bar); without it, with stderr a pipe (not a terminal), there is no bar;
``--no-progress`` never shows one. report.sh's bar is checked in test_report.py.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

#: the tools' modules, run as ``scripts/tune.sh`` and ``scripts/reproduce.sh`` run them
MODULES = {"tune": "axis_offline.tuning", "reproduce": "axis_offline.reproduction"}
BAR = re.compile(r"(\d+)/(\d+) \[[0-9:]+<[0-9:?]+")  # tqdm's "n/total [elapsed<remaining"


def run(tool: str, *args) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", MODULES[tool], *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=300)


def bars(stderr: str, desc: str) -> list[tuple[int, int]]:
    """(n, total) of every refresh of the bar named ``desc``."""
    return [(int(m.group(1)), int(m.group(2))) for part in stderr.replace("\r", "\n").splitlines()
            if part.startswith(f"{desc}:") for m in [BAR.search(part)] if m]


def assert_clean_stdout(stdout: str) -> None:
    assert "\r" not in stdout and "\x1b" not in stdout
    assert not BAR.search(stdout), stdout


def assert_stdout_of_tune(stdout: str) -> None:
    """One line per candidate as it comes in, the table, the winner, the summary line."""
    assert_clean_stdout(stdout)
    lines = stdout.splitlines()
    assert [ln.split()[0] for ln in lines if ln.startswith("[")] == ["[1/3", "[2/3", "[3/3"]
    assert lines[-2].startswith("winner overrides: {")
    assert lines[-1].startswith("3 candidates in ")


@pytest.fixture(scope="module")
def tune(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tune")
    args = ("--candidates", 1, "--refine", 1, "--jobs", 1, "--duration", 0.2)
    return tmp, {flag: run("tune", *args, "--out", tmp / f"{flag or 'auto'}.json",
                           *([flag] if flag else []))
                 for flag in ("--progress", "", "--no-progress")}


def test_tune_progress_is_on_stderr_when_forced(tune):
    tmp, procs = tune
    proc = procs["--progress"]
    assert proc.returncode == 0, proc.stderr
    seen = bars(proc.stderr, "candidates")
    assert seen and seen[-1] == (3, 3), proc.stderr  # start point + 1 random + 1 refinement
    assert_stdout_of_tune(proc.stdout)
    assert (tmp / "--progress.json").is_file()


@pytest.mark.parametrize("flag", ["", "--no-progress"])
def test_tune_has_no_bar_on_a_pipe_or_when_turned_off(tune, flag):
    proc = tune[1][flag]
    assert proc.returncode == 0, proc.stderr
    assert not bars(proc.stderr, "candidates") and "candidates:" not in proc.stderr
    assert_stdout_of_tune(proc.stdout)


def test_reproduce_progress_is_on_stderr_and_stdout_is_one_line(tmp_path):
    proc = run("reproduce", "--duration", 0.2, "--jobs", 1, "--out", tmp_path / "out",
               "--docs", tmp_path / "docs", "--progress")
    assert proc.returncode == 0, proc.stderr
    runs, figs = bars(proc.stderr, "runs"), bars(proc.stderr, "figures")
    assert runs and runs[-1][0] == runs[-1][1] > 10, proc.stderr
    assert figs and figs[-1] == (16, 16), proc.stderr
    assert_clean_stdout(proc.stdout)
    assert proc.stdout.splitlines() == [
        f"wrote {tmp_path / 'docs' / 'REPRODUCTION.md'} and 16 figures in "
        f"{tmp_path / 'docs' / 'figures'}"]


def test_help_documents_the_progress_flags():
    for script in ("tune", "reproduce"):
        proc = run(script, "--help")
        assert proc.returncode == 0
        assert "--progress, --no-progress" in proc.stdout
        assert "terminal" in proc.stdout
