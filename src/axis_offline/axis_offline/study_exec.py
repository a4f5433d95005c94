"""Execution layer of a robustness study: run chunks of runs, in process or on Dask, and journal.

Main entries: :func:`chunk_runs`, :func:`execute` (in process, on a local Dask cluster or on a
running one; rows sorted by run) and :class:`Journal` (the resume journal, JSON Lines). How
chunks, Ctrl-C (:class:`ChunkInterrupted`: the finished runs of a chunk in process) and the
journal behave: docs/OFFLINE.md, "Studies". No rclpy.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Union

__all__ = ["StudyExecError", "ChunkInterrupted", "CONNECT_TIMEOUT_S", "LOCAL_HTTP_ADDRESS",
           "JOURNAL_VERSION", "chunk_runs", "runs_of", "normalise_address", "execute", "spec_hash",
           "Journal"]

#: Seconds to reach an external scheduler (and to see one of its workers) before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Where a local cluster's scheduler serves HTTP (its health and metrics routes; the dashboard
#: is off): a free port on the loopback interface, not 8787.
LOCAL_HTTP_ADDRESS = "127.0.0.1:0"
#: Version written in (and required of) a journal's header line.
JOURNAL_VERSION = 1
#: Seconds to wait for the result of a chunk known to be finished, after a Ctrl-C.
_HARVEST_TIMEOUT_S = 5.0
#: Seconds a local worker process gets to stop before it is killed, when the cluster closes.
_STOP_TIMEOUT_S = 1.0

PathLike = Union[str, os.PathLike]
Rows = list[dict]
_HEADER_START = b'{"journal": '
_ADDRESS = re.compile(r"(?:tcp://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_](?:[A-Za-z0-9_.-]*"
                      r"[A-Za-z0-9_])?):(?P<port>[0-9]{1,5})")


class StudyExecError(Exception):
    """A study cannot be executed or journalled; the message is one line for the user."""


class ChunkInterrupted(KeyboardInterrupt):
    """Raised by a chunk function stopped by a Ctrl-C (or SIGTERM) part way: ``rows`` are those
    of the runs of the chunk it had finished (one per run, any subset of the chunk's)."""

    def __init__(self, rows: Rows) -> None:
        super().__init__(f"{len(rows)} runs of the chunk finished")
        self.rows = rows


def _one_line(text: object, limit: int = 300) -> str:
    """``text`` with its whitespace runs (newlines included) collapsed, at most ``limit`` chars."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[:limit - 3] + "..."


def _describe(exc: BaseException) -> str:
    """``Type: message`` of an exception, on one line."""
    text = str(exc)
    return _one_line(f"{type(exc).__name__}: {text}" if text else type(exc).__name__)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


# ----------------------------------------------------------------------------- chunks


def chunk_runs(n_runs: int, chunk_size: int, *, skip: Iterable[int] = ()) -> list[list[int]]:
    """Split runs ``0 .. n_runs-1`` into chunks of at most ``chunk_size`` consecutive runs.

    Parameters
    ----------
    n_runs : int
        Number of runs of the study (>= 0).
    chunk_size : int
        Runs per chunk (>= 1); the last chunk may be shorter.
    skip : iterable of int, optional
        Runs to leave out (those a journal already holds, to resume); the remaining runs are
        chunked in order.

    Returns
    -------
    list of list of int
        The chunks, in run order; empty when no run is left.

    Raises
    ------
    StudyExecError
        ``n_runs`` is not an int >= 0 or ``chunk_size`` not an int >= 1.
    """
    if not _is_int(n_runs) or n_runs < 0:
        raise StudyExecError(f"the number of runs must be an integer >= 0, not {n_runs!r}")
    if not _is_int(chunk_size) or chunk_size < 1:
        raise StudyExecError(f"the chunk size must be an integer >= 1, not {chunk_size!r}")
    done = set(skip)
    runs = [run for run in range(n_runs) if run not in done]
    return [runs[i:i + chunk_size] for i in range(0, len(runs), chunk_size)]


def runs_of(payload: Union[Sequence[int], Mapping[str, Any]]) -> list[int]:
    """Run indices of a chunk payload: the payload itself, or its ``"runs"`` entry.

    Raises
    ------
    StudyExecError
        The payload names no runs, or one that is not an int >= 0.
    """
    runs = payload.get("runs") if isinstance(payload, Mapping) else payload
    if runs is None or isinstance(runs, (str, bytes)):
        raise StudyExecError("a chunk must be a list of run indices or a mapping with 'runs'")
    runs = list(runs)
    if not runs or not all(_is_int(run) and run >= 0 for run in runs):
        raise StudyExecError(f"a chunk's runs must be integers >= 0, not {_one_line(runs, 80)}")
    return runs


def _plan(chunks: Iterable[Any]) -> list[tuple[Any, list[int]]]:
    """``(payload, runs)`` of every chunk; no run in two chunks."""
    plan, seen = [], set()
    for payload in chunks:
        runs = runs_of(payload)
        for run in runs:
            if run in seen:
                raise StudyExecError(f"run {run} is in more than one chunk (or twice in one)")
            seen.add(run)
        plan.append((payload, runs))
    return plan


# ----------------------------------------------------------------------------- collecting rows


class _Collector:
    """Checks each chunk's rows, passes them to ``on_rows`` and ``progress``, keeps them."""

    def __init__(self, total: int, on_rows: Optional[Callable[[Rows], Any]],
                 progress: Optional[Callable[[int, int, int], Any]]):
        self.total, self.on_rows, self.progress = total, on_rows, progress
        self.rows: Rows = []
        self.faults = 0

    def accept(self, runs: list[int], rows: Any, part: bool = False) -> None:
        """Take the rows ``fn`` returned for the chunk of ``runs`` (``part``: for some of
        them, an interrupted chunk's)."""
        rows = _checked_rows(runs, rows, part)
        self.rows.extend(rows)
        self.faults += sum(1 for row in rows if row.get("status") != "ok")
        if self.on_rows is not None:
            self.on_rows(rows)
        if self.progress is not None:
            self.progress(len(self.rows), self.total, self.faults)

    def result(self) -> Rows:
        """All rows taken, sorted by run."""
        return sorted(self.rows, key=lambda row: row["run"])


def _checked_rows(runs: list[int], rows: Any, part: bool = False) -> Rows:
    """``rows`` as a list, if it is one dict per run of ``runs`` (``part``: of some of them; a
    ``StudyExecError`` if not)."""
    where = f"the chunk starting at run {runs[0]}"
    if not isinstance(rows, (list, tuple)) or not all(isinstance(row, dict) for row in rows):
        raise StudyExecError(f"{where} returned {type(rows).__name__}, not a list of dicts")
    got = [row.get("run") for row in rows]
    fits = all(_is_int(run) for run in got)
    if fits and part:
        fits = len(set(got)) == len(got) and set(got) <= set(runs)
    elif fits:
        fits = sorted(got) == sorted(runs)
    if not fits:
        raise StudyExecError(f"{where} returned rows for runs {_one_line(got, 80)}, "
                             f"not one row for each of {_one_line(runs, 80)}")
    return list(rows)


def _task_error(runs: list[int], exc: BaseException) -> StudyExecError:
    return StudyExecError(f"the chunk starting at run {runs[0]} failed: {_describe(exc)}")


# ----------------------------------------------------------------------------- execution


def normalise_address(address: str) -> str:
    """``tcp://HOST:PORT`` of a scheduler address given as ``tcp://HOST:PORT`` or ``HOST:PORT``.

    Raises
    ------
    StudyExecError
        Any other form (another protocol, no port, a port outside 1..65535).
    """
    text = address.strip() if isinstance(address, str) else ""
    match = _ADDRESS.fullmatch(text)
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise StudyExecError(f"bad Dask scheduler address {address!r}: expected tcp://HOST:PORT "
                             "or HOST:PORT")
    return f"tcp://{match['host']}:{int(match['port'])}"


def execute(chunks: Iterable[Any], fn: Callable[[Any], Rows], *,
            scheduler: Optional[str] = None, workers: Optional[int] = None,
            on_rows: Optional[Callable[[Rows], Any]] = None,
            progress: Optional[Callable[[int, int, int], Any]] = None,
            connect_timeout: float = CONNECT_TIMEOUT_S) -> Rows:
    """Run every chunk with ``fn`` and return all rows, sorted by ``"run"``.

    Parameters
    ----------
    chunks : iterable
        Chunk payloads: lists of run indices (:func:`chunk_runs`) or mappings with ``"runs"``.
        No run may be in two chunks.
    fn : callable
        ``fn(payload) -> list[dict]``: one row per run of the chunk, each with an int
        ``"run"``. For a cluster it must be picklable (a module-level function).
    scheduler : str, optional
        Address of a running Dask scheduler, ``tcp://HOST:PORT`` or ``HOST:PORT``.
    workers : int, optional
        Start a local cluster of this many single-threaded worker processes (>= 1).
    on_rows : callable, optional
        ``on_rows(rows)``, in this process, with the rows of each chunk as it finishes.
    progress : callable, optional
        ``progress(done_runs, total_runs, faults_so_far)`` after each chunk; a row is a fault
        when its ``"status"`` is not ``"ok"``.
    connect_timeout : float, optional
        Seconds to reach ``scheduler`` and see one of its workers.

    Returns
    -------
    list of dict
        The rows of all chunks, sorted by run. With no chunk nothing is started: ``[]``.

    Raises
    ------
    StudyExecError
        Bad arguments, an unreachable scheduler (before any run), a chunk whose ``fn`` raised
        (the rest cancelled) or returned rows that are not one per run.
    KeyboardInterrupt
        Re-raised after the pending chunks were cancelled, the rows of the finished ones
        passed to ``on_rows`` and the cluster closed. In this process, a chunk whose ``fn``
        raises :class:`ChunkInterrupted` passes the rows of its finished runs on first.
    """
    if scheduler is not None and workers is not None:
        raise StudyExecError("give either a Dask scheduler address or a number of workers, "
                             "not both")
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise StudyExecError(f"the number of workers must be an integer >= 1, not {workers!r}")
    address = normalise_address(scheduler) if scheduler is not None else None
    plan = _plan(chunks)
    collector = _Collector(sum(len(runs) for _, runs in plan), on_rows, progress)
    if not plan:
        return []
    if address is None and workers is None:
        for payload, runs in plan:
            try:
                rows = fn(payload)
            except ChunkInterrupted as stop:
                collector.accept(runs, stop.rows, part=True)
                raise
            except Exception as exc:
                raise _task_error(runs, exc) from exc
            collector.accept(runs, rows)
        return collector.result()
    with contextlib.ExitStack() as stack:
        if address is not None:
            client = _connect(stack, address, connect_timeout)
        else:
            client = _start_local(stack, workers)
        _run_on(client, plan, fn, collector)
    return collector.result()


def _connect(stack: contextlib.ExitStack, address: str, timeout: float):
    """A Client of the scheduler at ``address`` with at least one worker, closed by ``stack``."""
    import distributed

    try:
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:
        raise StudyExecError(f"cannot reach the Dask scheduler at {address}: "
                             f"{_describe(exc)}") from None
    stack.callback(_quietly, client.close)
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception as exc:
        raise StudyExecError(f"the Dask scheduler at {address} has no worker "
                             f"({_describe(exc)})") from None
    return client


def _start_local(stack: contextlib.ExitStack, workers: int):
    """A local cluster of ``workers`` processes on 127.0.0.1 and its Client, closed by ``stack``."""
    import logging

    import distributed

    try:
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, worker_dashboard_address=None,
            scheduler_kwargs={"dashboard_address": LOCAL_HTTP_ADDRESS},
            silence_logs=logging.CRITICAL)
    except Exception as exc:
        raise StudyExecError(f"cannot start a local Dask cluster of {workers} workers: "
                             f"{_describe(exc)}") from None
    stack.callback(_close_local, cluster)
    client = distributed.Client(cluster, set_as_default=False)
    stack.callback(_quietly, client.close)
    return client


def _close_local(cluster) -> None:
    """Close a local cluster without waiting for running tasks (a Ctrl-C, a failed chunk).

    Its nannies stop their worker processes first, killing a busy one after about a second
    (``cluster.close`` alone waits some 4 s for a running task before it kills).
    """
    import asyncio

    async def stop(nannies):
        await asyncio.gather(*(nanny.close(timeout=_STOP_TIMEOUT_S) for nanny in nannies),
                             return_exceptions=True)

    _quietly(lambda: cluster.sync(stop, list(cluster.workers.values())))
    _quietly(cluster.close)


def _quietly(close: Callable[[], Any]) -> None:
    """``close()``, ignoring its errors (a scheduler gone, a connection closed)."""
    with contextlib.suppress(Exception):
        close()


def _run_on(client, plan: list[tuple[Any, list[int]]], fn: Callable[[Any], Rows],
            collector: _Collector) -> None:
    """Submit one task per chunk to ``client`` and collect the rows as they finish."""
    import distributed

    pending: dict = {}
    try:
        for payload, runs in plan:
            pending[client.submit(fn, payload, pure=False)] = runs
        for future in distributed.as_completed(list(pending), loop=client.loop):
            runs = pending[future]
            try:
                rows = future.result()
            except Exception as exc:
                raise _task_error(runs, exc) from None
            collector.accept(runs, rows)
            del pending[future]  # after on_rows: a Ctrl-C inside it passes them on again
    except KeyboardInterrupt:
        _cancel(client, pending)
        _harvest(pending, collector)
        raise
    finally:
        _cancel(client, pending)


def _cancel(client, pending: dict) -> None:
    """Cancel the futures of ``pending`` that have not finished."""
    futures = [future for future in pending if not future.done()]
    if futures:
        _quietly(lambda: client.cancel(futures))


def _harvest(pending: dict, collector: _Collector) -> None:
    """Pass on the rows of the chunks that finished but were not collected yet."""
    for future, runs in list(pending.items()):
        if future.status == "finished":
            try:
                rows = future.result(timeout=_HARVEST_TIMEOUT_S)
            except Exception:
                continue
            collector.accept(runs, rows)
            del pending[future]


# ----------------------------------------------------------------------------- journal


def spec_hash(spec: Any) -> str:
    """SHA-256 (hex) of ``spec`` as canonical JSON (sorted keys): a study's identity."""
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), allow_nan=True,
                      default=_plain)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _plain(value: Any) -> Any:
    """JSON ``default`` hook: numpy scalars as Python numbers; anything else a TypeError."""
    item = getattr(value, "item", None)
    if callable(item) and getattr(value, "shape", None) == ():
        return item()
    raise TypeError(f"{type(value).__name__} is not a JSON value")


def _encode(row: Mapping[str, Any]) -> str:
    """One journal line (no newline) of ``row``."""
    try:
        return json.dumps(row, allow_nan=True, separators=(",", ":"), default=_plain)
    except (TypeError, ValueError) as exc:
        raise StudyExecError(f"run {row.get('run')!r}: the row cannot be journalled: "
                             f"{_describe(exc)}") from None


class Journal:
    """Append-only resume journal of a study: JSON Lines, one row per line.

    Parameters
    ----------
    path : str or os.PathLike
        The journal file (its directory is the study's output directory, which must exist).
    spec_hash : str
        Identity of the study (:func:`spec_hash`); an existing journal must hold the same.
    overwrite : bool, optional
        Start a new journal even if ``path`` holds one (of any study).

    Raises
    ------
    StudyExecError
        ``path`` holds a journal of another spec, something that is not a journal, or a line
        (other than the last) that does not parse; or it cannot be read or written.

    Notes
    -----
    A last line cut short by a crash or Ctrl-C (no newline, or not parseable) is ignored and
    cut off the file, so that the next :meth:`append` starts on a fresh line. A run written
    twice keeps its last row.
    """

    def __init__(self, path: PathLike, spec_hash: str, *, overwrite: bool = False):
        self.path = Path(path)
        self.spec_hash = str(spec_hash)
        self._rows: dict[int, dict] = {}
        try:
            if overwrite or not self._load():
                self._write_header()
        except OSError as exc:
            raise StudyExecError(f"journal {self.path}: {_describe(exc)}") from None

    def _write_header(self) -> None:
        header = {"journal": JOURNAL_VERSION, "spec_hash": self.spec_hash}
        with open(self.path, "wb") as stream:
            stream.write((json.dumps(header) + "\n").encode("utf-8"))
            stream.flush()
            os.fsync(stream.fileno())
        self._rows = {}

    def _load(self) -> bool:
        """Read an existing journal into memory; False if there is none (or a torn header)."""
        if not self.path.exists():
            return False
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        values, kept = [], 0  # kept: bytes of the complete, parseable lines
        for number, line in enumerate(lines[:-1], 1):
            try:
                values.append(json.loads(line))
            except ValueError:
                if number < len(lines) - 1:
                    raise StudyExecError(f"{self.path}: line {number} is not a journal "
                                         "row") from None
                break  # a complete but garbled last line: torn too
            kept += len(line) + 1
        if not values:  # empty, or a header cut short: start again, if it is one
            if not (data.startswith(_HEADER_START) or _HEADER_START.startswith(data)):
                raise StudyExecError(f"{self.path} is not a study journal")
            return False
        self._check_header(values[0])
        for number, row in enumerate(values[1:], 2):
            if not isinstance(row, dict) or not _is_int(row.get("run")):
                raise StudyExecError(f"{self.path}: line {number} is not a journal row")
            self._rows[row["run"]] = row
        if kept < len(data):
            with open(self.path, "r+b") as stream:
                stream.truncate(kept)
                os.fsync(stream.fileno())
        return True

    def _check_header(self, header: Any) -> None:
        if not isinstance(header, dict) or "journal" not in header:
            raise StudyExecError(f"{self.path} is not a study journal")
        if header.get("journal") != JOURNAL_VERSION:
            raise StudyExecError(f"{self.path}: journal version {header.get('journal')!r} "
                                 f"is not {JOURNAL_VERSION}")
        if header.get("spec_hash") != self.spec_hash:
            raise StudyExecError(f"{self.path.parent} holds a study of another spec; use a "
                                 "new --out or --overwrite")

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append ``rows`` (each with an int ``"run"``), one line each, then flush and fsync."""
        rows = [dict(row) for row in rows]
        for row in rows:
            if not _is_int(row.get("run")):
                raise StudyExecError(f"a journal row needs an int 'run', not "
                                     f"{row.get('run')!r}")
        lines = [_encode(row) for row in rows]  # no newline inside: json escapes it
        if not lines:
            return
        try:
            with open(self.path, "ab") as stream:
                stream.write("".join(line + "\n" for line in lines).encode("utf-8"))
                stream.flush()
                os.fsync(stream.fileno())
        except OSError as exc:
            raise StudyExecError(f"journal {self.path}: {_describe(exc)}") from None
        for line in lines:
            row = json.loads(line)  # as a later reader sees it (numpy scalars made plain)
            self._rows[row["run"]] = row

    def done_runs(self) -> set[int]:
        """Runs the journal holds a row of."""
        return set(self._rows)

    def rows(self) -> Rows:
        """The journal's rows, one per run, sorted by run."""
        return [dict(self._rows[run]) for run in sorted(self._rows)]

