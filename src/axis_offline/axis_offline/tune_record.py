"""The record of a tuning search, written as the search goes, and what ``--resume`` reads back.

Main entries: :class:`SearchRecord` (settings, command, every finished candidate in id order;
the whole file rewritten after each finished candidate, temp file + ``os.replace``),
:func:`load_record` (a record to continue, checked), :class:`RecordError` (one line for the
user), :func:`check_counts` (the counts of a search, before any work). The search replays its
seeded candidates; each one the record holds (the same point) is taken from it instead of run
again, so a resumed search ends in the result of an uninterrupted one. docs/OFFLINE.md,
"Tuning". No rclpy.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Iterable

from .stopping import held_signals, unwritable, write_json

__all__ = ["RecordError", "SearchRecord", "load_record", "check_counts", "fresh_out", "COUNT_LIMITS",
           "MAX_DURATION_S", "RECORD_VERSION"]

RECORD_VERSION = 1
#: option -> (least, most): the counts of a search (a record holds every candidate, and is
#: rewritten whole after each: 10 000 candidates are some 10 MB)
COUNT_LIMITS = {"seed": (0, 2**63 - 1), "candidates": (0, 10_000), "refine": (0, 10_000),
                "jobs": (1, 64), "rounds": (0, 4), "batch": (1, 1_000), "budget": (2, 10_000)}
#: longest run of a candidate [s]
MAX_DURATION_S = 3600.0


class RecordError(Exception):
    """A record cannot be read, continued (``status`` 2: bad input) or written (1); the
    message is one line."""

    def __init__(self, message: str, status: int = 2) -> None:
        super().__init__(message)
        self.status = status


def check_counts(args, names: Iterable[str]) -> str | None:
    """The first of ``names`` (attributes of ``args``, ``--name`` on the command line) out of
    :data:`COUNT_LIMITS`, or ``duration`` out of (0, :data:`MAX_DURATION_S`]; None if all
    hold."""
    for name in names:
        value = getattr(args, name)
        if name == "duration":
            if not (math.isfinite(value) and 0.0 < value <= MAX_DURATION_S):
                return f"--duration {value:g}: a run lasts more than 0 and at most " \
                       f"{MAX_DURATION_S:g} s"
            continue
        low, high = COUNT_LIMITS[name]
        if not low <= value <= high:
            return f"--{name} {value}: must be an integer from {low} to {high}"
    return None


def adopt_settings(args, earlier: dict | None, defaults: dict) -> str | None:
    """Fill ``args`` with the search's settings: with ``earlier`` (a record to resume) its
    own, an option given that differs being the problem, and the record's directory made the
    working one (its relative paths mean what they meant); else ``defaults`` for what is not
    given. The problem (one line) or None."""
    if earlier is None:
        for key, value in defaults.items():
            if getattr(args, key) is None:
                setattr(args, key, value)
        return None
    for key, default in defaults.items():
        value = earlier["settings"].get(key, default)
        given = getattr(args, key)
        if given is not None and given != value:
            return (f"--{key.replace('_', '-')} {given}: the search of {args.resume} has "
                    f"{value!r}")
        setattr(args, key, value)
    try:
        os.chdir(earlier["cwd"])
    except OSError as exc:
        return f"--resume {args.resume}: the search's directory {earlier['cwd']}: {exc.strerror}"
    return None


def fresh_out(path: str | os.PathLike, option: str) -> str | None:
    """Why ``path`` cannot take a new search's record (not a regular file, unwritable, or an
    unfinished search in it, which a new one would overwrite), or None."""
    where = Path(path)
    if where.exists() and not where.is_file():
        return f"{option} {where}: not a regular file (the record is replaced whole)"
    problem = unwritable(where)
    if problem:
        return f"{option} {where}: {problem}"
    try:
        held = json.loads(where.read_text()) if where.exists() else None
    except (OSError, ValueError):
        return None
    if isinstance(held, dict) and held.get("record") and not held.get("complete"):
        return (f"{option} {where} holds an unfinished search ({held.get('evaluated')} "
                f"candidates): continue it with scripts/tune.sh --resume {where}, or remove it")
    return None


def load_record(path: str | os.PathLike) -> dict:
    """The record at ``path`` (a JSON object with ``search``, ``settings``, ``results``)."""
    where = Path(path)
    try:
        record = json.loads(where.read_text())
    except OSError as exc:
        raise RecordError(f"--resume {where}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise RecordError(f"--resume {where}: not a JSON record ({exc})") from None
    if not isinstance(record, dict) or record.get("record") != RECORD_VERSION \
            or not isinstance(record.get("settings"), dict) or "search" not in record:
        raise RecordError(f"--resume {where}: not a record of scripts/tune.sh (version "
                          f"{RECORD_VERSION})")
    if not record.get("complete"):
        results = record.get("results")
        if not isinstance(results, list) or any(
                not isinstance(r, dict) or r.get("id") != i for i, r in enumerate(results)):
            raise RecordError(f"--resume {where}: its results are not candidates 0, 1, ...")
        if not isinstance(record.get("cwd"), str):
            raise RecordError(f"--resume {where}: it does not say where the search ran (cwd)")
    return record


class SearchRecord:
    """The record of one search at ``path``.

    ``search``: which search (``aappc``, ``pid``, ``robust``, ``plant``); ``settings``: what
    defines it (a resumed search must have the same); ``key``: the field of a result that holds
    the candidate's searched point; ``earlier``: a record read by :func:`load_record` to
    continue (its command, results and time spent are kept)."""

    def __init__(self, path: str | os.PathLike, search: str, settings: dict, command: str,
                 key: str = "point", earlier: dict | None = None) -> None:
        self.path, self.search, self.key = Path(path), search, key
        self.settings = dict(settings)
        self.command = earlier["command"] if earlier else command
        self.cwd = earlier["cwd"] if earlier else os.getcwd()
        self.results: list[dict] = list(earlier["results"]) if earlier else []
        self.spent = float(earlier.get("wall_time_s", 0.0)) if earlier else 0.0
        self.recorded = len(self.results)  # taken from the earlier record
        self.start = time.time()

    def known(self, i: int, point: dict) -> dict | None:
        """The recorded result of candidate ``i``, None if it has none; a
        :class:`RecordError` if it holds another point (not the same search)."""
        if i >= len(self.results):
            return None
        result = self.results[i]
        if result.get(self.key) != point:
            raise RecordError(f"{self.path}: candidate {i} of the record is not this "
                              "search's (another seed, space or version): start afresh")
        return result

    def add(self, results: list[dict]) -> None:
        """Results of the next candidates (ids in order), then the record written; a stop
        signal meanwhile waits until the record holds them."""
        with held_signals():
            for result in results:
                if result.get("id") != len(self.results):
                    raise RecordError(f"{self.path}: candidate {result.get('id')} out of order")
                self.results.append(result)
            if results:
                self.write()

    def wall_time(self) -> float:
        """Seconds spent on the search, earlier sessions included."""
        return round(self.spent + time.time() - self.start, 1)

    def head(self, complete: bool) -> dict:
        return {"record": RECORD_VERSION, "search": self.search, "complete": complete,
                "command": self.command, "settings": self.settings}

    def write(self) -> None:
        """The record so far (``complete`` false)."""
        self._write(dict(self.head(False), cwd=self.cwd, evaluated=len(self.results),
                         wall_time_s=self.wall_time(), results=self.results))

    def finish(self, summary: dict[str, Any]) -> None:
        """The final record: the search's ``summary`` after the record's head."""
        self._write(dict(self.head(True), **summary))

    def _write(self, value: dict) -> None:
        try:
            write_json(self.path, value)
        except OSError as exc:
            raise RecordError(f"cannot write the record {self.path}: "
                              f"{exc.strerror or exc}", 1) from None
