"""Interrupted work is kept: scripts/tune.sh and scripts/study.sh stopped by real signals.

Real processes (``python -m axis_offline.tuning`` / ``axis_offline.study_cli``, what the
scripts exec) get a real SIGINT (to their process group, as Ctrl-C in a terminal) or SIGTERM (to
the process, as ``kill``). Checked:

* tune.sh, every path that runs a search (the paper cases, ``--controller pid``, ``--spec``,
  ``--plant``): one line on stderr, status 130 / 143, the record holds every finished candidate,
  and ``--resume`` ends in the result of an uninterrupted search (the same JSON but its timing);
* study.sh: SIGINT inside a chunk is answered within 2 s, the finished runs of the chunk are kept
  and counted, and the resumed study gives the uninterrupted table; a run far longer than the
  wait (in process and on a Dask worker) does not delay the answer;
* output paths that cannot be written and counts out of range are refused at once (one line,
  status 2), before any run;
* in process: the batch engine stopped by SIGINT hands back the lanes that finished, equal to an
  uninterrupted batch's.

Budgets are tiny (few candidates, short runs). Every case goes into the reliability table.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from reliability_table import Case, record_case

pytestmark = pytest.mark.faults

ANSWER_S = 2.0  #: the most a stop signal may take to end a command
PAPER = ["--candidates", "6", "--refine", "2", "--duration", "10", "--jobs", "1"]
PID = ["--controller", "pid", "--candidates", "5", "--refine", "2", "--duration", "8",
       "--jobs", "1"]
ROBUST = ["--spec", "spec.yaml", "--candidates", "4", "--refine", "2", "--rounds", "1",
          "--batch", "1"]
PLANT = ["--plant", "plant.yaml", "--method", "random", "--budget", "10", "--duration", "2",
         "--out", "tuned.yaml"]
TUNE_SPEC = """\
name: tiny
duration: 30.0
steady_window: 0.5
seed: 3
draws: 3
controllers:
  aappc: {controller_type: aappc}
scenarios:
  step: {set: {scenario: step}}
uncertain:
  load_force: {params: hydraulic_plant/load_force.offset, value: {uniform: [0.0, 1500.0]}}
"""
PLANT_FILE = """\
/**/hydraulic_plant:
  ros__parameters:
    load_mass: 38.0
/**/ppc_controller:
  ros__parameters:
    load_mass: 38.0
"""
STUDY_SPEC = """\
name: chunk
duration: {duration}
steady_window: 0.5
seed: 11
draws: {draws}
controllers:
  aappc: {{controller_type: aappc}}
  pid: {{controller_type: pid}}
scenarios:
  step: {{set: {{scenario: step}}}}
uncertain:
  load_mass: {{params: hydraulic_plant/load_mass, value: {{uniform: [24.0, 45.0]}}}}
"""


#: one compute thread per process: two processes at a time keep to two cores
ENV = dict(os.environ, NUMBA_NUM_THREADS="1")


@pytest.fixture(scope="module", autouse=True)
def compiled_loops():
    """The compiled loops (batch engine, single run) in numba's cache before any timed case:
    a kernel edited since they were cached is compiled here, not while a signal waits for the
    compiler (LLVM does not return to Python for seconds)."""
    from axis_offline.batch import run_batch
    from axis_offline.simulation import simulate
    from axis_runtime.config import resolve

    config = resolve("default", scenario="step", controller="pid")
    run_batch([config], 0.01)
    simulate(config, 0.01)


def _command(module: str, *args) -> list[str]:
    return [sys.executable, "-m", f"axis_offline.{module}", *map(str, args)]


def _start(module: str, *args, cwd: Path) -> subprocess.Popen:
    """The command in its own session (a process group, as a terminal's foreground job)."""
    return subprocess.Popen(_command(module, *args), cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=ENV)


def _run(module: str, *args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(_command(module, *args), cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=ENV)


def _lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.strip()]


def _results(path: Path) -> int:
    """Candidates the record at ``path`` holds (0 while it is not there or being replaced)."""
    try:
        return len(json.loads(path.read_text()).get("results", []))
    except (OSError, ValueError):
        return 0


def _stop(proc: subprocess.Popen, signum: int, ready, timeout: float = 60) -> float:
    """Once ``ready()``: ``signum`` (SIGINT to the group, SIGTERM to the process); the seconds
    until the process ended."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, f"ended before the signal: {proc.communicate()}"
        assert time.monotonic() < deadline, "never ready"
        time.sleep(0.02)
    sent = time.monotonic()
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    return time.monotonic() - sent


def _same_result(a: Path, b: Path) -> bool:
    """The two result files hold the same JSON but for their timing (``wall_time_s``)."""
    x, y = json.loads(a.read_text()), json.loads(b.read_text())
    for value in (x, y):
        value.pop("wall_time_s")
    return json.dumps(x, sort_keys=True) == json.dumps(y, sort_keys=True)


# ----------------------------------------------------------------------------- tune.sh


def _dirs(tmp_path: Path, files: dict[str, str]) -> tuple[Path, Path]:
    """Two working directories with the same input files: the stopped search, the whole one."""
    dirs = tmp_path / "stopped", tmp_path / "whole"
    for d in dirs:
        d.mkdir()
        for name, text in files.items():
            (d / name).write_text(text)
    return dirs


@pytest.mark.parametrize("path, args, signum, record, least, files", [
    ("paper cases", PAPER + ["--out", "rec.json"], signal.SIGINT, "rec.json", 2, {}),
    ("--controller pid", PID + ["--out", "rec.json"], signal.SIGTERM, "rec.json", 2, {}),
    ("--spec", ROBUST + ["--out", "rec.json"], signal.SIGINT, "rec.json", 2,
     {"spec.yaml": TUNE_SPEC}),
    # the random search (CMA-ES imports scipy: 2 s more): 5 candidates in one batch-engine
    # call, then 5 more (stopped inside that call)
    ("--plant", PLANT, signal.SIGTERM, "tuned.record.json", 1, {"plant.yaml": PLANT_FILE}),
], ids=["paper", "pid", "spec", "plant"])
def test_a_stopped_search_resumes_to_the_uninterrupted_result(tmp_path, path, args, signum,
                                                              record, least, files):
    """Stopped once ``least`` candidates are recorded; resumed; against a whole search run
    beside it (two processes busy at most)."""
    stopped, whole = _dirs(tmp_path, files)
    reference = _start("tuning", *args, cwd=whole)
    proc = _start("tuning", *args, cwd=stopped)
    answer = _stop(proc, signum, lambda: _results(stopped / record) >= least)
    lines = _lines(proc.stderr.read())
    kept = _results(stopped / record)
    name = signal.Signals(signum).name
    stop_ok = (proc.returncode == 128 + signum and len(lines) == 1 and f"by {name}" in lines[0]
               and f"after {kept} of" in lines[0] and "--resume" in lines[0]
               and answer < ANSWER_S and kept >= least)
    resumed = _run("tuning", "--resume", record, cwd=stopped)
    reference.communicate(timeout=120)
    same = resumed.returncode == reference.returncode == 0 and _same_result(
        stopped / record, whole / record)
    if path == "--plant":
        same = same and (stopped / "tuned.yaml").read_text() == (whole / "tuned.yaml").read_text()
    record_case(Case(f"{name} to tune.sh ({path}), then --resume", "in process",
                     f"one line, status {128 + signum} within {ANSWER_S:g} s, every finished "
                     "candidate in the record; --resume ends in the uninterrupted result",
                     f"status {proc.returncode} after {answer:.2f} s, {len(lines)} line(s), "
                     f"{kept} candidates kept; resumed (status {resumed.returncode}): "
                     f"{'the same result' if same else 'ANOTHER result'} but for wall_time_s",
                     ok=stop_ok and same))
    assert stop_ok, (proc.returncode, answer, lines, kept)
    assert "Traceback" not in resumed.stderr and resumed.returncode == 0, resumed.stderr
    assert f"{kept} candidates taken from" in resumed.stdout or path == "--plant"
    assert same


def test_resume_refuses_another_search_and_a_new_search_an_unfinished_record(tmp_path):
    proc = _start("tuning", *PAPER, "--out", "rec.json", cwd=tmp_path)
    _stop(proc, signal.SIGINT, lambda: _results(tmp_path / "rec.json") >= 1)
    before = (tmp_path / "rec.json").read_bytes()
    other = _run("tuning", "--resume", "rec.json", "--seed", "2", cwd=tmp_path)
    again = _run("tuning", *PAPER, "--out", "rec.json", cwd=tmp_path)
    ok = (other.returncode == again.returncode == 2 and len(_lines(other.stderr)) == 1
          and (tmp_path / "rec.json").read_bytes() == before
          and "--seed 2" in other.stderr and len(_lines(again.stderr)) == 1
          and "unfinished search" in again.stderr and "--resume rec.json" in again.stderr)
    record_case(Case("tune.sh --resume with another --seed; a new search onto an unfinished "
                     "record", "in process", "refused: one line each, status 2, the record "
                     "untouched", f"status {other.returncode} and {again.returncode}: "
                     f"{_lines(other.stderr)[-1:]} {_lines(again.stderr)[-1:]}", ok=ok))
    assert ok, (other.stderr, again.stderr)


# ----------------------------------------------------------------------------- study.sh


def _journal_rows(out: Path) -> int:
    journal = out / "runs.jsonl"
    return len(journal.read_text().splitlines()) - 1 if journal.exists() else -1


def test_sigint_inside_a_chunk_keeps_its_finished_runs(tmp_path):
    """One chunk of all 44 runs of 120 s, PID (its runs go one at a time, two lanes at a time
    with ``--threads 1``, so they finish one after the other; AAPPC's go in SIMD blocks of 64
    that finish together: a SIGINT inside the block keeps none of them): SIGINT 2 s after the
    journal is opened. (With runs of 40 s a clean-clone run did all 44 in 1.9 s: the SIGINT
    came as the study ended, not inside the chunk.)"""
    spec = tmp_path / "spec.yaml"
    spec.write_text(STUDY_SPEC.format(duration=120.0, draws=43).replace(
        "  aappc: {controller_type: aappc}\n", ""))
    common = ["--no-progress", "--no-figures", "--spec", spec, "--chunk", "1000", "--threads",
              "1"]
    reference = _start("study_cli", *common, "--out", tmp_path / "whole", cwd=tmp_path)
    proc = _start("study_cli", *common, "--out", tmp_path / "i", cwd=tmp_path)
    opened = []

    def ready():
        if not opened and _journal_rows(tmp_path / "i") >= 0:
            opened.append(time.monotonic())
        return bool(opened) and time.monotonic() - opened[0] > 2.0

    answer = _stop(proc, signal.SIGINT, ready)
    lines = _lines(proc.stderr.read())
    kept = _journal_rows(tmp_path / "i")
    stop_ok = (proc.returncode == 130 and len(lines) == 1 and answer < ANSWER_S
               and 0 < kept < 44 and f"{kept} of 44 runs are kept" in lines[0]
               and "--resume" in lines[0])
    resumed = _run("study_cli", *common, "--out", tmp_path / "i", "--resume", cwd=tmp_path)
    reference.communicate(timeout=120)
    same = resumed.returncode == reference.returncode == 0 and (
        (tmp_path / "i" / "runs.csv").read_bytes() == (tmp_path / "whole" / "runs.csv").read_bytes())
    record_case(Case("SIGINT to study.sh inside a chunk of 44 runs, then --resume", "in process",
                     f"one line, status 130 within {ANSWER_S:g} s, the chunk's finished runs "
                     "in the journal; the resumed table is the uninterrupted one",
                     f"status {proc.returncode} after {answer:.2f} s, {len(lines)} line(s), "
                     f"{kept} of 44 runs kept; resumed table "
                     f"{'the same bytes' if same else 'DIFFERENT'}", ok=stop_ok and same))
    assert stop_ok, (proc.returncode, answer, lines, kept)
    assert same, resumed.stderr


@pytest.mark.parametrize("where, signum", [("in process", signal.SIGTERM),
                                           ("on a Dask worker", signal.SIGINT)])
def test_a_long_run_does_not_delay_the_answer(tmp_path, where, signum):
    """A run of 3000 s (minutes of work): the stop ends the study within 2 s all the same."""
    spec = tmp_path / "long.yaml"
    spec.write_text(STUDY_SPEC.format(duration=3000.0, draws=1).replace(
        "  pid: {controller_type: pid}\n", ""))
    extra = ["--workers", "1"] if where != "in process" else []
    proc = _start("study_cli", "--no-progress", "--spec", spec, "--out", tmp_path / "o",
                  *extra, cwd=tmp_path)
    opened = []

    def ready():  # a Dask cluster takes a few seconds to start its worker
        if not opened and _journal_rows(tmp_path / "o") >= 0:
            opened.append(time.monotonic())
        return bool(opened) and time.monotonic() - opened[0] > (4.0 if extra else 1.0)

    answer = _stop(proc, signum, ready)
    lines = _lines(proc.stderr.read())
    ok = (proc.returncode == 128 + signum and len(lines) == 1 and answer < ANSWER_S
          and "0 of 2 runs are kept" in lines[0])
    name = signal.Signals(signum).name
    record_case(Case(f"{name} to study.sh during a 3000 s run ({where})", "in process",
                     f"one line, status {128 + signum} within {ANSWER_S:g} s",
                     f"status {proc.returncode} after {answer:.2f} s, {len(lines)} line(s)",
                     ok=ok))
    assert ok, (proc.returncode, answer, lines)


# ----------------------------------------------------------------------------- refused at once


def _refused(commands: dict[str, tuple], cwd: Path) -> dict[str, tuple[bool, str]]:
    """Each ``case: (module, *args)`` run (two at a time): whether it was refused at once
    (status 2, one line, within 10 s) and what it showed."""
    out: dict[str, tuple[bool, str]] = {}
    cases = list(commands.items())
    for pair in (cases[i:i + 2] for i in range(0, len(cases), 2)):
        start = time.monotonic()
        procs = [(case, _start(module, *args, cwd=cwd)) for case, (module, *args) in pair]
        for case, proc in procs:
            _, err = proc.communicate(timeout=60)
            spent = time.monotonic() - start
            lines = _lines(err)
            ok = proc.returncode == 2 and len(lines) == 1 and "error:" in lines[0] and spent < 10
            out[case] = ok, f"status {proc.returncode} in {spent:.1f} s: " + (
                lines[-1] if lines else "")
    return out


def test_unwritable_outputs_are_refused_before_any_work(tmp_path):
    (tmp_path / "plant.yaml").write_text(PLANT_FILE)
    spec = tmp_path / "spec.yaml"
    spec.write_text(STUDY_SPEC.format(duration=40.0, draws=14))
    cases = {
        "tune.sh --out /sys/x.json": ("tuning", "--out", "/sys/x.json"),
        "tune.sh --spec --out /sys/x.json": ("tuning", "--spec", spec, "--out", "/sys/x.json"),
        "tune.sh --plant --out /sys/x.yaml": ("tuning", "--plant", "plant.yaml", "--out",
                                              "/sys/x.yaml"),
        "study.sh --report /sys/x.md": ("study_cli", "--no-progress", "--spec", spec, "--out",
                                        tmp_path / "o", "--report", "/sys/x.md"),
        "study.sh --out /sys/x": ("study_cli", "--no-progress", "--spec", spec, "--out",
                                  "/sys/x"),
    }
    failed = []
    for case, (ok, measured) in _refused(cases, tmp_path).items():
        ok = ok and "/sys/x" in measured
        record_case(Case(case, "in process", "refused before any run: one line naming the "
                         "path, status 2", measured, ok=ok))
        failed += [] if ok else [(case, measured)]
    assert not (tmp_path / "o" / "runs.jsonl").exists()
    assert not failed, failed


def test_counts_out_of_range_are_refused_before_any_work(tmp_path):
    (tmp_path / "plant.yaml").write_text(PLANT_FILE)
    (tmp_path / "spec.yaml").write_text(TUNE_SPEC)
    cases = {"--candidates 1000000000": ["--candidates", "1000000000"],
             "--candidates -1": ["--candidates", "-1"], "--refine 10001": ["--refine", "10001"],
             "--jobs 0": ["--jobs", "0"], "--duration 0": ["--duration", "0"],
             "--seed -1": ["--seed", "-1"],
             "--spec --rounds 5": ["--spec", "spec.yaml", "--rounds", "5"],
             "--spec --batch 0": ["--spec", "spec.yaml", "--batch", "0"],
             "--plant --budget 1": ["--plant", "plant.yaml", "--budget", "1"]}
    failed = []
    commands = {case: ("tuning", *args, "--out", "rec.json") for case, args in cases.items()}
    for case, (ok, measured) in _refused(commands, tmp_path).items():
        ok = ok and cases[case][-2] in measured
        record_case(Case(f"tune.sh {case}", "in process", "refused before any candidate is "
                         "built: one line naming the option, status 2", measured, ok=ok))
        failed += [] if ok else [(case, measured)]
    assert not (tmp_path / "rec.json").exists() and not (tmp_path / "rec.record.json").exists()
    assert not failed, failed


# ----------------------------------------------------------------------------- the batch engine


def test_the_batch_engine_hands_back_the_finished_lanes_on_sigint():
    """SIGINT to this process (from another one) during run_batch: BatchInterrupted soon after,
    with the results of the lanes that had finished, each equal to an uninterrupted run's."""
    from axis_offline.batch import BatchInterrupted, run_batch
    from axis_runtime.config import resolve

    configs = [resolve("default", sets=[f"hydraulic_plant/load_mass={30.0 + i}"],
                       scenario="step", controller="pid") for i in range(12)]
    run_batch(configs[:1], 0.01)  # the compiled loop loaded before the clock starts
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    caught, spent = None, 0.0
    killer = subprocess.Popen(["sh", "-c", f"sleep 0.4; kill -INT {os.getpid()}"])
    try:
        start = time.monotonic()
        run_batch(configs, 60.0, threads=1)  # some 2 s of work
    except BatchInterrupted as exc:
        caught, spent = exc, time.monotonic() - start
    finally:
        killer.wait()
        signal.signal(signal.SIGINT, previous)
    done = sorted(caught.results) if caught else []
    alone = run_batch([configs[i] for i in done], 60.0, threads=1) if done else []
    ok = (caught is not None and 0 < len(done) < len(configs) and spent < 0.4 + 0.5
          and alone == [caught.results[i] for i in done])
    record_case(Case("SIGINT during a batch-engine call", "in process",
                     "BatchInterrupted within 0.5 s with the finished lanes, each equal to "
                     "an uninterrupted run's",
                     "no interruption" if caught is None else
                     f"{spent:.2f} s after the start (signal at 0.4 s): "
                     f"{len(caught.results)} of {len(configs)} lanes finished, "
                     f"{'equal' if ok else 'NOT equal'} to the same lanes run whole", ok=ok))
    assert ok, (spent, caught and len(caught.results))
