"""The execution layer of a robustness study (axis_offline.study_exec): execute and the journal.

Real parts only: chunks run in process, on a local Dask cluster that ``execute`` starts
(``workers=2``) and on an external one started here (``scheduler=``); the journal is a real
file. The chunk function :func:`square_rows` lives in this module, which the worker processes
import by name (the spawn start method hands them this process's ``sys.path``, test/ included).
No worker process may outlive a test (checked with psutil on this process's children).
"""
from __future__ import annotations

import json
import math
import os
import pathlib
import signal
import socket
import threading
import time

import psutil
import pytest

from process_helpers import free_port

from axis_offline.study_exec import (ChunkInterrupted, Journal, StudyExecError, chunk_runs,
                                   execute, normalise_address, runs_of, spec_hash)

pytestmark = pytest.mark.unit

N_RUNS = 10
#: The clusters started here serve HTTP on a free loopback port, not 8787 (maybe taken).
LOCAL_HTTP = {"dashboard_address": "127.0.0.1:0"}


def square_rows(payload):
    """Chunk function of the tests: one row per run, ``value = scale * run**2``.

    ``payload`` is a list of runs or a mapping with ``"runs"`` and optionally ``"scale"``,
    ``"sleep"`` (seconds, for chunks not starting at run 0; with ``"mark_dir"`` such a chunk
    leaves a file there when it wakes), ``"fail_run"`` (raise a
    ValueError if that run is in the chunk), ``"interrupt_run"`` (raise KeyboardInterrupt
    likewise, as Ctrl-C in process does) and ``"stop_run"`` (raise ChunkInterrupted with the
    rows of the chunk's runs before it, as the batch engine stopped part way). Rows come back in
    reverse run order and every run ``% 4 == 3`` is a fault.
    """
    options = payload if isinstance(payload, dict) else {}
    runs = runs_of(payload)
    if options.get("sleep") and runs[0] != 0:
        time.sleep(options["sleep"])
        if options.get("mark_dir"):  # a file per chunk that slept to its end
            pathlib.Path(options["mark_dir"], f"slept-{runs[0]}").touch()
    if options.get("fail_run") in runs:
        raise ValueError(f"run {options['fail_run']} is broken\nsecond line")
    if options.get("interrupt_run") in runs:
        raise KeyboardInterrupt
    scale = options.get("scale", 1.0)
    rows = [{"run": run, "status": "fault" if run % 4 == 3 else "ok",
             "value": scale * run * run, "label": f"r{run}", "pid": os.getpid()}
            for run in reversed(runs)]
    if options.get("stop_run") in runs:
        raise ChunkInterrupted([row for row in rows if row["run"] < options["stop_run"]])
    return rows


def payloads(chunk_size, n_runs=N_RUNS, **options):
    """Mapping payloads of the chunks of ``n_runs`` runs."""
    return [dict(options, runs=runs) for runs in chunk_runs(n_runs, chunk_size)]


def expected(n_runs=N_RUNS, scale=1.0):
    """The rows of ``n_runs`` runs without the process id, sorted by run."""
    return [{"run": run, "status": "fault" if run % 4 == 3 else "ok",
             "value": scale * run * run, "label": f"r{run}"} for run in range(n_runs)]


def strip(rows):
    """``rows`` without their ``pid``."""
    return [{key: value for key, value in row.items() if key != "pid"} for row in rows]


class Recorder:
    """``on_rows`` and ``progress`` callbacks that keep what they were given."""

    def __init__(self):
        self.chunks, self.calls = [], []

    def on_rows(self, rows):
        self.chunks.append([row["run"] for row in rows])

    def progress(self, done, total, faults):
        self.calls.append((done, total, faults))


def alive_children():
    """Live child processes of this test process (not multiprocessing's resource tracker)."""
    live = []
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() == psutil.STATUS_ZOMBIE:
                continue
            if "resource_tracker" in " ".join(child.cmdline()):
                continue
        except psutil.NoSuchProcess:
            continue
        live.append(child.pid)
    return set(live)


def wait_gone(pids, timeout=10.0):
    """Those of ``pids`` still alive after up to ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        left = pids & alive_children()
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.1)


@pytest.fixture(scope="module", autouse=True)
def no_processes_left():
    """After the module (the external cluster closed too): no child process is alive."""
    before = alive_children()
    yield
    assert not wait_gone(alive_children() - before), "worker processes left behind"


@pytest.fixture(autouse=True)
def no_new_processes():
    """A test leaves no process it started (the module's external cluster is older)."""
    before = alive_children()
    yield
    assert not wait_gone(alive_children() - before), "worker processes left behind"


@pytest.fixture(scope="module")
def external_scheduler(no_processes_left):
    """Address of a running local cluster of one worker process, started here."""
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  scheduler_kwargs=LOCAL_HTTP) as cluster:
        yield cluster.scheduler_address


# ----------------------------------------------------------------------------- chunks


def test_chunk_runs():
    assert chunk_runs(10, 3) == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    assert chunk_runs(3, 5) == [[0, 1, 2]]
    assert chunk_runs(0, 5) == []
    assert chunk_runs(8, 3, skip={0, 1, 5}) == [[2, 3, 4], [6, 7]]
    assert chunk_runs(3, 1, skip=range(3)) == []
    for n_runs, size in ((5, 0), (5, -1), (5, 1.5), (5, True), (-1, 2)):
        with pytest.raises(StudyExecError):
            chunk_runs(n_runs, size)


# ----------------------------------------------------------------------------- in process


def test_in_process_rows_progress_and_chunk_sizes():
    rec = Recorder()
    rows = execute(payloads(3, scale=2.0), square_rows, on_rows=rec.on_rows,
                   progress=rec.progress)
    assert strip(rows) == expected(scale=2.0)
    assert {row["pid"] for row in rows} == {os.getpid()}  # nothing started
    assert rec.chunks == [[2, 1, 0], [5, 4, 3], [8, 7, 6], [9]]
    assert rec.calls == [(3, 10, 0), (6, 10, 1), (9, 10, 2), (10, 10, 2)]
    for size in (1, 4, 100):
        assert strip(execute(chunk_runs(N_RUNS, size), square_rows)) == expected()
    assert execute([], square_rows) == []


def test_in_process_task_error_names_the_chunk():
    rec = Recorder()
    with pytest.raises(StudyExecError) as info:
        execute(payloads(3, fail_run=7), square_rows, on_rows=rec.on_rows)
    assert str(info.value) == ("the chunk starting at run 6 failed: ValueError: run 7 is "
                               "broken second line")
    assert rec.chunks == [[2, 1, 0], [5, 4, 3]]


def test_bad_chunks_and_rows():
    with pytest.raises(StudyExecError, match="run 2 is in more than one chunk"):
        execute([[0, 1, 2], [2, 3]], square_rows)
    with pytest.raises(StudyExecError, match="run 1 is in more than one chunk"):
        execute([[0, 1, 1]], square_rows)
    for bad in ([[]], [[-1]], [["0"]], [{"scale": 1}], ["01"]):
        with pytest.raises(StudyExecError):
            execute(bad, square_rows)
    with pytest.raises(StudyExecError, match="starting at run 0 returned rows for runs"):
        execute([[0, 1]], lambda runs: [{"run": 0}])
    with pytest.raises(StudyExecError, match="not a list of dicts"):
        execute([[0]], lambda runs: {"run": 0})


def test_in_process_keyboard_interrupt_keeps_finished_rows_and_resume(tmp_path):
    journal = Journal(tmp_path / "journal.jsonl", "abc")
    with pytest.raises(KeyboardInterrupt):
        execute(payloads(3, interrupt_run=7), square_rows, on_rows=journal.append)
    assert journal.done_runs() == set(range(6))
    again = Journal(tmp_path / "journal.jsonl", "abc")  # as the CLI resumes
    assert again.done_runs() == set(range(6))
    todo = chunk_runs(N_RUNS, 3, skip=again.done_runs())
    assert todo == [[6, 7, 8], [9]]
    execute([{"runs": runs} for runs in todo], square_rows, on_rows=again.append)
    assert strip(Journal(tmp_path / "journal.jsonl", "abc").rows()) == expected()


def test_in_process_chunk_interrupted_keeps_its_finished_rows(tmp_path):
    """A chunk stopped part way (ChunkInterrupted) passes on the rows of its finished runs,
    then the KeyboardInterrupt goes on; the resumed study runs only the others."""
    journal = Journal(tmp_path / "journal.jsonl", "abc")
    with pytest.raises(KeyboardInterrupt):
        execute(payloads(4, stop_run=6), square_rows, on_rows=journal.append)
    assert journal.done_runs() == set(range(6))  # chunk [4, 5, 6, 7]: runs 4 and 5 kept
    todo = chunk_runs(N_RUNS, 4, skip=Journal(tmp_path / "journal.jsonl", "abc").done_runs())
    assert todo == [[6, 7, 8, 9]]

    def stray(payload):
        raise ChunkInterrupted([{"run": 5}])  # a row of a run not in the chunk

    with pytest.raises(StudyExecError, match="not one row for each"):
        execute([[0, 1]], stray)


# ----------------------------------------------------------------------------- arguments


def test_scheduler_address_format():
    assert normalise_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert normalise_address("localhost:08786") == "tcp://localhost:8786"
    assert normalise_address(" node-3.lan:1 ") == "tcp://node-3.lan:1"
    assert normalise_address("[::1]:8786") == "tcp://[::1]:8786"
    for bad in ("http://127.0.0.1:8786", "tls://127.0.0.1:8786", "127.0.0.1", "tcp://:8786",
                "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536", "tcp://host:port", "",
                "tcp://a b:1"):
        with pytest.raises(StudyExecError) as info:
            execute([[0]], square_rows, scheduler=bad)
        assert str(info.value) == (f"bad Dask scheduler address {bad!r}: expected "
                                   "tcp://HOST:PORT or HOST:PORT")


def test_scheduler_and_workers_together_or_bad_workers():
    with pytest.raises(StudyExecError, match="not both"):
        execute([[0]], square_rows, scheduler="tcp://127.0.0.1:8786", workers=2)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(StudyExecError, match="number of workers"):
            execute([[0]], square_rows, workers=bad)
    assert execute([], square_rows, workers=2) == []  # nothing to run: nothing started


def test_unreachable_scheduler_fails_fast_before_any_run():
    address = f"tcp://127.0.0.1:{free_port()}"
    rec = Recorder()
    start = time.monotonic()
    with pytest.raises(StudyExecError) as info:
        execute(payloads(3), square_rows, scheduler=address, on_rows=rec.on_rows)
    assert time.monotonic() - start < 10.0
    message = str(info.value)
    assert message.startswith(f"cannot reach the Dask scheduler at {address}: ")
    assert "\n" not in message
    assert rec.chunks == []


# ----------------------------------------------------------------------------- local cluster


@pytest.mark.graph
def test_local_cluster_same_rows_any_chunk_size():
    for size in (1, 4):
        rec = Recorder()
        rows = execute(payloads(size, scale=2.0), square_rows, workers=2,
                       on_rows=rec.on_rows, progress=rec.progress)
        assert strip(rows) == expected(scale=2.0)
        pids = {row["pid"] for row in rows}
        assert os.getpid() not in pids and len(pids) <= 2
        assert sorted(run for chunk in rec.chunks for run in chunk) == list(range(N_RUNS))
        assert sorted(len(chunk) for chunk in rec.chunks) == sorted(
            len(runs) for runs in chunk_runs(N_RUNS, size))
        done = [call[0] for call in rec.calls]
        assert done == sorted(done) and len(set(done)) == len(done) == len(rec.chunks)
        assert all(total == N_RUNS for _, total, _ in rec.calls)
        assert rec.calls[-1] == (N_RUNS, N_RUNS, 2)


@pytest.mark.graph
def test_local_cluster_task_error_cancels_the_rest(tmp_path):
    with pytest.raises(StudyExecError) as info:
        execute(payloads(2, fail_run=0, sleep=3.0, mark_dir=str(tmp_path)), square_rows,
                workers=2)
    assert str(info.value) == ("the chunk starting at run 0 failed: ValueError: run 0 is "
                               "broken second line")
    # did not wait for the 4 other chunks of 3 s: at most the two the workers had started
    # (one each) slept to their end; waiting for every chunk would leave four files
    time.sleep(3.5)  # a chunk still sleeping in a worker that was not stopped would wake now
    assert len(list(tmp_path.glob("slept-*"))) <= 2


@pytest.mark.graph
def test_local_cluster_ctrl_c():
    """SIGINT to this process while chunks run: KeyboardInterrupt, finished rows kept."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timers, rec = [], Recorder()

    def on_rows(rows):
        rec.on_rows(rows)
        if len(rec.chunks) == 1:
            timers.append(threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)))
            timers[0].start()

    start = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            execute(payloads(2, sleep=4.0), square_rows, workers=2, on_rows=on_rows)
    finally:
        for timer in timers:
            timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert rec.chunks == [[1, 0]]
    assert time.monotonic() - start < 8.0  # not the 4 s x 2 rounds the other chunks need


# ----------------------------------------------------------------------------- external cluster


@pytest.mark.graph
def test_external_scheduler_same_rows(external_scheduler):
    assert external_scheduler.startswith("tcp://127.0.0.1:")
    rec = Recorder()
    rows = execute(payloads(3), square_rows, scheduler=external_scheduler,
                   on_rows=rec.on_rows, progress=rec.progress)
    assert strip(rows) == expected()
    assert len({row["pid"] for row in rows} - {os.getpid()}) == 1
    assert rec.calls[-1] == (N_RUNS, N_RUNS, 2)
    bare = external_scheduler[len("tcp://"):]
    assert strip(execute(chunk_runs(N_RUNS, 7), square_rows, scheduler=bare)) == expected()


@pytest.mark.graph
def test_external_scheduler_task_error(external_scheduler):
    with pytest.raises(StudyExecError, match="^the chunk starting at run 3 failed: ValueError"):
        execute(payloads(3, fail_run=4), square_rows, scheduler=external_scheduler)
    # the cluster is still usable
    assert strip(execute(payloads(5), square_rows, scheduler=external_scheduler)) == expected()


@pytest.mark.graph
def test_external_scheduler_without_workers():
    import distributed

    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs=LOCAL_HTTP) as cluster:
        with pytest.raises(StudyExecError, match="has no worker"):
            execute([[0]], square_rows, scheduler=cluster.scheduler_address,
                    connect_timeout=1.0)


# ----------------------------------------------------------------------------- journal


def test_journal_round_trip_exact(tmp_path):
    np = pytest.importorskip("numpy")
    path = tmp_path / "journal.jsonl"
    journal = Journal(path, "h1")
    special = {"nan": math.nan, "inf": math.inf, "ninf": -math.inf, "none": None,
               "zero": -0.0, "third": 0.1 + 0.2, "tiny": 5e-324, "big": 2 ** 70,
               "text": "é\n\"x\"", "flag": True, "f32": np.float32(0.1), "i64": np.int64(7)}
    journal.append([dict(special, run=1)])
    journal.append([{"run": 0, "status": "ok", "value": 1.5}])
    lines = path.read_text(encoding="utf-8").splitlines()
    assert json.loads(lines[0]) == {"journal": 1, "spec_hash": "h1"}
    assert len(lines) == 3 and "NaN" in lines[1] and "-Infinity" in lines[1]
    for rows in (journal.rows(), Journal(path, "h1").rows()):
        assert [row["run"] for row in rows] == [0, 1]
        row = rows[1]
        assert math.isnan(row["nan"]) and row["inf"] == math.inf and row["ninf"] == -math.inf
        assert row["none"] is None and row["text"] == special["text"] and row["flag"] is True
        assert math.copysign(1.0, row["zero"]) == -1.0 and row["third"] == 0.1 + 0.2
        assert row["tiny"] == 5e-324 and row["big"] == 2 ** 70 and type(row["big"]) is int
        assert row["f32"] == float(np.float32(0.1)) and type(row["i64"]) is int
    assert Journal(path, "h1").done_runs() == {0, 1}
    with pytest.raises(StudyExecError, match="cannot be journalled"):
        journal.append([{"run": 2, "value": object()}])
    with pytest.raises(StudyExecError, match="int 'run'"):
        journal.append([{"run": "2"}])


def test_journal_torn_last_line_ignored_and_cut(tmp_path):
    path = tmp_path / "journal.jsonl"
    journal = Journal(path, "h1")
    journal.append([{"run": 0, "x": 1.0}, {"run": 1, "x": 2.0}])
    with open(path, "ab") as stream:
        stream.write(b'{"run":2,"x":3.')  # a crash in the middle of a line
    again = Journal(path, "h1")
    assert again.done_runs() == {0, 1}
    again.append([{"run": 2, "x": 3.0}])
    assert Journal(path, "h1").rows() == [{"run": 0, "x": 1.0}, {"run": 1, "x": 2.0},
                                          {"run": 2, "x": 3.0}]
    path.write_bytes(b'{"journal": 1, "spec_h')  # torn header: a new journal
    assert Journal(path, "h1").done_runs() == set()
    assert json.loads(path.read_text()) == {"journal": 1, "spec_hash": "h1"}


def test_journal_of_another_spec_or_not_a_journal(tmp_path):
    path = tmp_path / "journal.jsonl"
    Journal(path, spec_hash({"runs": 10})).append([{"run": 0}])
    with pytest.raises(StudyExecError) as info:
        Journal(path, spec_hash({"runs": 11}))
    assert str(info.value) == (f"{tmp_path} holds a study of another spec; use a new --out "
                               "or --overwrite")
    assert Journal(path, spec_hash({"runs": 11}), overwrite=True).done_runs() == set()
    assert Journal(path, spec_hash({"runs": 11})).rows() == []
    path.write_text('{"journal": 1, "spec_hash": "h"}\n{"run": 0}\nnot json\n{"run": 1}\n')
    with pytest.raises(StudyExecError, match="line 3 is not a journal row"):
        Journal(path, "h")
    for text in ("hello\n", "[1, 2]\n", "abc"):
        path.write_text(text)
        with pytest.raises(StudyExecError, match="is not a study journal"):
            Journal(path, "h")
    assert spec_hash({"a": 1, "b": [1.5]}) == spec_hash({"b": [1.5], "a": 1})
