"""What an identification reads: a recording (a bag directory or an MCAP file), or an .npy /
CSV of the same signals, checked and turned into :class:`~axis_offline.identify_fit.Signals`.

Main entries: :func:`load_signals` and :class:`DataError` (one line naming the problem: a
missing signal, NaN samples, gaps, mixed sample times, a run that faulted, too few samples).
A recording gives the measured y, P1, P2 (what the sensors reported: the state the plant
published) and the command u the plant applied; the true state a simulated plant keeps beside
them is never read here. No rclpy.
"""
from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from axis_common.contract import PLANT_LOG, PLANT_STATUS, STATE, COMMAND
from .identify_fit import Signals

__all__ = ["DataError", "load_signals", "check_signals", "COLUMNS", "MIN_SECONDS"]

#: the columns an .npy / CSV must hold (other columns are ignored)
COLUMNS = ("t", "u", "y", "P1", "P2")
#: the shortest recording a fit takes [s]
MIN_SECONDS = 2.0
_FAULTS = {1.0: "a plant fault (end stop or non-finite state)", 2.0: "a missing peer or a "
           "command timeout", 3.0: "an interruption (SIGINT/SIGTERM)", 4.0: "a command of "
           "another run", 5.0: "a stroke or velocity limit"}


class DataError(ValueError):
    """The recording cannot be identified from; the message names why."""


def load_signals(path: str | os.PathLike) -> Signals:
    """The signals of ``path``: ``.npy`` (a structured array with the fields :data:`COLUMNS`,
    or a 2-D array whose columns are t, u, y, P1, P2), ``.csv`` (a header naming at least
    :data:`COLUMNS`), else a bag directory or an MCAP file. Raises :class:`DataError`."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: no such file or directory")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        columns = _npy_columns(p)
    elif suffix == ".csv":
        columns = _csv_columns(p)
    else:
        columns = _recording_columns(p)
    return check_signals(columns, str(p))


def _npy_columns(p: Path) -> dict[str, np.ndarray]:
    try:
        a = np.load(p, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise DataError(f"{p}: not a readable .npy file ({exc})") from None
    if a.dtype.names:
        missing = [c for c in COLUMNS if c not in a.dtype.names]
        if missing:
            raise DataError(f"{p}: no column {', '.join(missing)} (an .npy needs the fields "
                            f"{', '.join(COLUMNS)})")
        return {c: np.asarray(a[c], float) for c in COLUMNS}
    if a.ndim != 2 or a.shape[1] < len(COLUMNS):
        raise DataError(f"{p}: a {a.shape} array; an .npy without field names needs "
                        f"{len(COLUMNS)} columns: {', '.join(COLUMNS)}")
    return {c: np.asarray(a[:, i], float) for i, c in enumerate(COLUMNS)}


def _csv_columns(p: Path) -> dict[str, np.ndarray]:
    with open(p, newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise DataError(f"{p}: no column {', '.join(missing)} in the header (a CSV needs "
                            f"{', '.join(COLUMNS)})")
        index = [header.index(c) for c in COLUMNS]
        rows = []
        for n, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[i]) if row[i].strip() else np.nan for i in index])
            except (ValueError, IndexError):
                raise DataError(f"{p}: line {n} is not a row of numbers") from None
    data = np.array(rows, float).reshape(-1, len(COLUMNS))
    return {c: data[:, i] for i, c in enumerate(COLUMNS)}


def _recording_columns(p: Path) -> dict[str, np.ndarray]:
    from axis_runtime.mcap_reader import RecordingError, read_arrays, read_metadata, \
        resolve_input
    from .report import ReportError, run_namespace

    try:
        target, _warning = resolve_input(p)
        arrays = read_arrays(target)
        meta = read_metadata(target).get("run", {})
        namespace = run_namespace(arrays, meta)
    except (RecordingError, ReportError) as exc:
        raise DataError(f"{p}: {exc}") from None
    prefix = namespace.rstrip("/")
    _check_status(arrays.get(f"{prefix}/{PLANT_STATUS.name}"), p)
    log = arrays.get(f"{prefix}/{PLANT_LOG.name}")
    if log is not None and all(f in log.fields for f in ("k", "t", "y", "P1", "P2", "u")):
        cols = {f: log.data[:, log.fields.index(f)] for f in ("k", "t", "y", "P1", "P2", "u")}
        last = np.isnan(cols["u"])  # the final state: no command after it
        return _unique({f: c[~last] for f, c in cols.items()})
    state = arrays.get(f"{prefix}/{STATE.name}")
    command = arrays.get(f"{prefix}/{COMMAND.name}")
    need = {"y": state, "P1": state, "P2": state, "u": command}
    missing = [n for n, table in need.items() if table is None or n not in table.fields]
    if missing:
        what = " and ".join(x for x, names in (("no pressures", ("P1", "P2")),
                                              ("no position", ("y",)),
                                              ("no command", ("u",)))
                            if any(m in names for m in missing))
        raise DataError(f"{p}: the recording has {what} ({', '.join(missing)} missing: it "
                        f"needs {prefix}/{PLANT_LOG.name}, or {prefix}/{STATE.name} and "
                        f"{prefix}/{COMMAND.name})")
    s = _unique({f: state.data[:, state.fields.index(f)] for f in ("k", "t", "y", "P1", "P2")})
    c = _unique({f: command.data[:, command.fields.index(f)] for f in ("k", "u")})
    common, si, ci = np.intersect1d(s["k"], c["k"], return_indices=True)
    out = {f: s[f][si] for f in ("k", "t", "y", "P1", "P2")}
    out["u"] = c["u"][ci]
    return out


def _unique(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Rows in sample order, a sample recorded twice kept once."""
    _, first = np.unique(cols["k"], return_index=True)
    return {f: c[first] for f, c in cols.items()}


def _check_status(status, p: Path) -> None:
    if status is None or not len(status.data):
        return
    fault = float(status.data[-1, status.fields.index("fault")])
    if fault != 0.0:
        t = float(status.data[-1, status.fields.index("t")])
        raise DataError(f"{p}: the run ended with {_FAULTS.get(fault, f'fault {fault:g}')} "
                        f"at t = {t:.4g} s: identify from a run that completed")


def check_signals(cols: dict[str, np.ndarray], source: str) -> Signals:
    """:class:`Signals` of checked columns (t, u, y, P1, P2 and optionally k): one sample time,
    no gap, no NaN, at least :data:`MIN_SECONDS`. Raises :class:`DataError`."""
    t = np.asarray(cols["t"], float)
    n = len(t)
    if n < 3:
        raise DataError(f"{source}: {n} samples: too short to identify from (at least "
                        f"{MIN_SECONDS:g} s)")
    for name in COLUMNS:
        bad = ~np.isfinite(np.asarray(cols[name], float))
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(f"{source}: {int(bad.sum())} samples of {name} are NaN or "
                            f"infinite (the first at t = {t[i]:.6g} s): remove or repair them")
    dt = np.diff(t)
    T = float(np.median(dt))
    if not T > 0.0:
        raise DataError(f"{source}: the times do not increase (median step {T:g} s)")
    if "k" in cols:
        gaps = np.flatnonzero(np.diff(cols["k"]) != 1)
        if gaps.size:
            i = int(gaps[0])
            raise DataError(f"{source}: {gaps.size} gaps in the samples (the first after "
                            f"sample {int(cols['k'][i])}, t = {t[i]:.6g} s): the fit needs "
                            f"every sample")
    off = np.flatnonzero(np.abs(dt - T) > 1e-6 * T + 1e-9)
    if off.size:
        i = int(off[0])
        # a few long steps are gaps; many steps off the median are another sample time
        kind = "a gap" if dt[i] > 1.5 * T and off.size <= 0.01 * n else "mixed sample times"
        raise DataError(f"{source}: {kind}: the step at t = {t[i]:.6g} s is {dt[i]:.6g} s, "
                        f"not the sample time {T:.6g} s ({off.size} such steps)")
    if n * T < MIN_SECONDS:
        raise DataError(f"{source}: {n * T:.3g} s of samples: too short to identify from "
                        f"(at least {MIN_SECONDS:g} s; identify.sh experiment records 60 s)")
    u, y = np.asarray(cols["u"], float), np.asarray(cols["y"], float)
    if np.ptp(u) == 0.0 or np.ptp(y) == 0.0:
        raise DataError(f"{source}: no excitation ({'u' if np.ptp(u) == 0.0 else 'y'} is "
                        f"constant): nothing can be determined; record an experiment with "
                        f"identify.sh experiment")
    return Signals(T, u, y, np.asarray(cols["P1"], float), np.asarray(cols["P2"], float),
                   source)
