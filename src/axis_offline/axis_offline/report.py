"""``scripts/report.sh BAG|FILE.mcap [BAG2 ...] --out DIR [--csv TOPIC ...]``.

Main entries: :func:`main`, :func:`load_run` (a recording -> the run's columns, status and
metrics, without rclpy), :func:`write_report`. How a run is found, joined and judged, the
outputs and the exit statuses: docs/OFFLINE.md, "Reports and figures".
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np
from tqdm import tqdm

from axis_common.codec import FLOAT64_MULTIARRAY
from axis_common.contract import (DEFAULT_NAMESPACE, DIAGNOSTICS_NAME, PLANT_STATUS, REFERENCE,
                                  STATE, normalize_namespace, qualify)
from axis_runtime.cli import EXIT_BAD_INPUT, Parser, fail, run_cli
from axis_runtime import mcap_reader
from axis_runtime.config import NODE_GROUPS
from axis_runtime.health_log import read_statuses, worst
from .metrics import bound_ratio_matrix, bound_ratios_of, compute_metrics, tracking_error
from axis_runtime.mcap_reader import RecordingError, resolve_input

__all__ = ["RecordedRun", "load_run", "run_columns", "run_namespace", "run_parameters",
           "write_report", "progress_bar", "main", "CASES"]

#: scenario -> (figure title, number of the first figure) as in the paper
CASES = {"step": ("Case 1 (step-like)", 3), "sine": ("Case 2 (sine-like)", 10)}
_FAULTS = {1.0: "bound violated", 2.0: "non-finite value"}
_PLANT_FAULTS = {1.0: "end-stop or non-finite state", 2.0: "missing peer or command timeout",
                 3.0: "interrupted (SIGINT or SIGTERM)", 4.0: "a command of another run",
                 5.0: "a stroke or velocity limit (stroke.limit_action = stop)"}


def progress_bar(iterable=None, *, total: Optional[int] = None, desc: str = "",
                 unit: str = "run", enabled: Optional[bool] = None):
    """A tqdm bar on stderr (count, rate, ETA): ``enabled=None`` shows it only when stderr is a
    terminal, ``True`` always, ``False`` never. Write other lines with ``bar.write(text,
    file=sys.stdout)`` so that they do not mix with it."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr,
                disable=None if enabled is None else not enabled, dynamic_ncols=True)


class ReportError(Exception):
    """A recording cannot be reported (no run in it, unknown topic)."""


@dataclass
class RecordedRun:
    """One recording decoded into run columns and metrics."""

    path: str
    labels: dict  # scenario, controller, preset ('' when unknown)
    params: dict  # node -> {name: value} from the 'run' metadata
    columns: dict  # name -> array, one value per sample
    metrics: dict
    truncated: bool = False
    problem: str = ""
    warnings: list = field(default_factory=list)
    label: str = ""
    counts: dict = field(default_factory=dict)
    namespace: str = DEFAULT_NAMESPACE  # of the run's topics ('' = root)
    corrupt_chunks: int = 0  # chunks skipped (CRC mismatch, not decompressible)
    samples_not_computed: int = 0  # samples without a controller row (realtime skips)
    health: dict = field(default_factory=dict)  # /diagnostics: status name -> its worst

    @property
    def stem(self) -> str:
        return Path(self.path).stem


# ------------------------------------------------------------------------------- metadata
def _typed(node: str, name: str, text: str) -> object:
    group = NODE_GROUPS.get(node)
    kind = group[name].type_name if group is not None and name in group else None
    try:
        if kind == "double":
            return float(text)
        if kind == "integer":
            return int(text)
        if kind == "bool" or (kind is None and text in ("true", "false")):
            return text == "true"
        if kind == "string":
            return text
        for convert in (int, float):
            try:
                return convert(text)
            except ValueError:
                pass
    except ValueError:
        pass
    return text


def run_parameters(run_meta: Mapping[str, str]) -> dict[str, dict[str, object]]:
    """``{node: {name: value}}`` from the ``run`` metadata's ``<node>/<name>`` entries, typed by
    the parameter declarations (unknown names: int, float, bool or text)."""
    out: dict[str, dict[str, object]] = {}
    for key, text in run_meta.items():
        node, sep, name = key.partition("/")
        if not sep or not name or node in ("version", "lost"):
            continue
        out.setdefault(node, {})[name] = _typed(node, name, text)
    return out


# ------------------------------------------------------------------------------- columns
def _rows_by_k(table: mcap_reader.ArrayTable, topic: str, warnings: list
               ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    fields, data, _ = table
    if "k" not in fields or data.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), {}
    k = data[:, fields.index("k")].astype(np.int64)
    uk, first = np.unique(k, return_index=True)
    if uk.size != k.size:
        warnings.append(f"{topic}: {k.size - uk.size} duplicate samples ignored")
    return uk, {f: data[first, j] for j, f in enumerate(fields)}


def run_columns(arrays: Mapping[str, mcap_reader.ArrayTable], warnings: list,
                namespace: str = DEFAULT_NAMESPACE) -> dict[str, np.ndarray]:
    """Join the state, reference and diagnostics rows of ``namespace`` by ``k``; ``computed``
    marks the samples with a diagnostics row (docs/OFFLINE.md, "Reports and figures")."""
    state, reference, diagnostics = (qualify(n, namespace) for n in (
        STATE.name, REFERENCE.name, DIAGNOSTICS_NAME))
    parts = {}
    for topic in (state, reference, diagnostics):
        if topic not in arrays:
            raise ReportError(f"no {topic} in the recording: it holds no closed-loop run")
        parts[topic] = _rows_by_k(arrays[topic], topic, warnings)
    common = np.intersect1d(parts[state][0], parts[reference][0], assume_unique=True)
    cols: dict[str, np.ndarray] = {"k": common}
    for topic in (reference, state):
        ks, values = parts[topic]
        idx = np.searchsorted(ks, common)
        for name, column in values.items():
            if name != "k":
                cols[name] = column[idx]
    ks, values = parts[diagnostics]
    idx = np.minimum(np.searchsorted(ks, common), max(ks.size - 1, 0))
    have = (ks[idx] == common) if ks.size else np.zeros(common.size, dtype=bool)
    for name, column in values.items():  # none when the topic has no row
        if name not in ("k", "t"):
            cols[name] = np.where(have, column[idx], np.nan)
    cols["computed"] = have.astype(float)
    return cols


def _true_theta(cols: dict, plant: Mapping[str, object]) -> Optional[str]:
    from hydraulic_plant.model import HydraulicPlant
    from hydraulic_plant.parameters import PLANT_CORE

    missing = [n for n in PLANT_CORE.names() if n not in plant]
    if missing:
        return f"true theta not drawn: plant parameters missing from the metadata ({len(missing)})"
    try:
        model = HydraulicPlant(PLANT_CORE.select(plant))
    except Exception as exc:  # recorded values the model refuses
        return f"true theta not drawn: {exc}"
    truth = np.array([model.true_theta(t, y) for t, y in zip(cols["t"].tolist(),
                                                             cols["y"].tolist())],
                     dtype=float).reshape(-1, 6)
    for i in range(6):
        cols[f"true_theta{i + 1}"] = truth[:, i]
    return None


def _status(cols: dict, arrays, params: dict, samples_expected: Optional[int],
            namespace: str = DEFAULT_NAMESPACE) -> tuple[dict, str, Optional[float]]:
    """Cut a faulted run at its first fault; return (columns, status, fault_time).

    The fault is looked up in every diagnostics row, joined or not (the faulting sample's
    row may have no partner, e.g. when the plant stopped first).
    """
    diag = arrays.get(qualify(DIAGNOSTICS_NAME, namespace))
    if diag is not None and diag.data.shape[0] and {"fault", "k", "t"} <= set(diag.fields):
        fields, data = diag.fields, diag.data
        bad = np.flatnonzero(data[:, fields.index("fault")] != 0.0)
        if bad.size:
            row = data[bad[np.argmin(data[bad, fields.index("k")])]]
            code, t = float(row[fields.index("fault")]), float(row[fields.index("t")])
            keep = cols["k"] < row[fields.index("k")]
            cut = {n: c[keep] for n, c in cols.items()}
            chi = [abs(float(row[fields.index(f"chi{j}")])) for j in (1, 2, 3)
                   if f"chi{j}" in fields]
            where = f" (chi_{int(np.argmax(chi)) + 1})" if chi and max(chi) >= 1.0 else ""
            return cut, (f"controller fault at t={t:.6f} s{where}: "
                         f"{_FAULTS.get(code, 'unknown fault')} (diagnostics fault = {code:g})"), t
    ps = arrays.get(PLANT_STATUS.topic(namespace))
    if ps is not None and ps.data.shape[0] and "fault" in ps.fields:
        row = ps.data[-1]
        code = float(row[ps.fields.index("fault")])
        if code != 0.0:
            t = float(row[ps.fields.index("t")])
            return cols, (f"plant fault at t={t:.6f} s: {_PLANT_FAULTS.get(code, 'unknown')} "
                          f"(plant_status fault = {code:g})"), t
    n = cols["k"].size
    if n and (int(cols["k"][-1]) - int(cols["k"][0]) + 1 != n or int(cols["k"][0]) != 0):
        return cols, f"incomplete: {n} samples with gaps in k (0..{int(cols['k'][-1])})", None
    if samples_expected and n < samples_expected:
        return cols, f"incomplete: {n} of {samples_expected} samples recorded", None
    missing = int(n - np.count_nonzero(cols["computed"]))
    if missing and params.get("hydraulic_plant", {}).get("run_mode") != "realtime":
        return cols, (f"incomplete: {missing} of {n} samples have no controller diagnostics "
                      f"row (a lockstep controller answers every state)"), None
    last = int(diag.data[:, diag.fields.index("k")].max()) if diag is not None and \
        diag.data.shape[0] and "k" in diag.fields else -1
    if missing and last < int(cols["k"][-1]):  # not a skip: nothing computed after it
        return cols, (f"incomplete: the controller diagnostics end at sample {last}, the "
                      f"state goes on to {int(cols['k'][-1])}"), None
    return cols, "ok", None


def run_namespace(arrays: Mapping[str, mcap_reader.ArrayTable],
                  run_meta: Mapping[str, str]) -> str:
    """Namespace of the run's topics ('' = root): the ``run`` metadata's ``namespace`` if the
    recorder wrote one, else that of the one Float64MultiArray topic ``<namespace>/state``
    (``arrays`` as :func:`~axis_runtime.mcap_reader.read_arrays` returns them). Raises
    :class:`ReportError` when no topic or several topics qualify."""
    if "namespace" in run_meta:
        return normalize_namespace(run_meta["namespace"])
    suffix = "/" + STATE.name
    found = sorted(t for t in arrays if t.endswith(suffix))
    if not found:
        raise ReportError(f"no Float64MultiArray topic .../{STATE.name} in the recording: it "
                          f"holds no closed-loop run (arrays: "
                          f"{', '.join(sorted(arrays)) or 'none'})")
    if len(found) > 1:
        raise ReportError(f"several runs in the recording ({', '.join(found)}) and no "
                          f"'namespace' in its 'run' metadata to choose one")
    return normalize_namespace(found[0][:-len(suffix)])


def load_run(path: str) -> RecordedRun:
    """Decode one recording into a :class:`RecordedRun` (raises RecordingError/ReportError)."""
    arrays = mcap_reader.read_arrays(path)
    meta = mcap_reader.read_metadata(path)
    run_meta = meta.get("run", {})
    namespace = run_namespace(arrays, run_meta)
    params = run_parameters(run_meta)
    labels = {k: run_meta.get(k, "") for k in ("scenario", "controller", "preset")}
    labels["scenario"] = labels["scenario"] or str(params.get("reference_gen", {})
                                                   .get("scenario", ""))
    labels["controller"] = labels["controller"] or str(params.get("ppc_controller", {})
                                                       .get("controller_type", ""))
    warnings: list = []
    cols = run_columns(arrays, warnings, namespace)
    if not cols["computed"].any():  # no sample, or not one the controller computed
        raise ReportError("the recording has no complete sample (state, reference and "
                          "diagnostics of one k)")
    plant = params.get("hydraulic_plant", {})
    T = next((float(params[n]["sample_time"]) for n in ("hydraulic_plant", "ppc_controller")
              if "sample_time" in params.get(n, {})), None)
    if T is None:
        T = float(np.median(np.diff(cols["t"]))) if cols["t"].size > 1 else 5e-4
    recorded = float(plant.get("duration", 0.0) or 0.0)
    expected = int(round(recorded / T)) if recorded > 0 else None
    if expected is not None and cols["k"].size and cols["k"][-1] >= expected:
        # the plant publishes its final state N and the controller answers it; the run (as in
        # the simulator) is the samples k = 0 .. N-1 whose command the plant applied
        keep = cols["k"] < expected
        cols = {n: c[keep] for n, c in cols.items()}
    cols, status, fault_time = _status(cols, arrays, params, expected, namespace)
    duration = recorded if recorded > 0 else cols["k"].size * T
    note = _true_theta(cols, plant) if cols["t"].size else None
    if note:
        warnings.append(note)
    computed = cols["computed"] != 0.0
    skipped = int(computed.size - np.count_nonzero(computed))
    if skipped and status == "ok":
        warnings.append(f"{skipped} of {computed.size} samples have no controller row (states "
                        f"the realtime controller skipped, acting on a newer one): u and the "
                        f"bounds are checked on the {computed.size - skipped} computed samples")
    chi = bound_ratio_matrix(cols, bound_ratios_of(labels["controller"], cols))
    metrics = compute_metrics(cols["t"], tracking_error(cols), cols["u"], chi, duration, status,
                              fault_time, computed=computed)
    counts = meta.get("counts", {})
    if counts.get("lost_total", "0") not in ("", "0"):
        warnings.append(f"the recorder reports {counts['lost_total']} messages published but "
                        f"not delivered to it")
    if arrays.truncated:
        warnings.append(f"truncated recording ({arrays.problem}): reporting the "
                        f"{arrays.messages} messages of its complete chunks")
    if arrays.corrupt_chunks:
        warnings.append(f"corrupt recording: {arrays.corruption}; reporting the "
                        f"{arrays.messages} messages of its intact chunks")
    if not meta.get("counts") and not arrays.truncated:
        warnings.append("no 'counts' metadata: the recorder did not close this file itself")
    return RecordedRun(str(path), labels, params, cols, metrics, arrays.truncated,
                       arrays.problem, warnings, counts=counts, namespace=namespace,
                       corrupt_chunks=arrays.corrupt_chunks, samples_not_computed=skipped,
                       health=run_health(path, namespace))


def run_health(path, namespace: str) -> dict:
    """The worst status of each of the run's nodes on /diagnostics (names under its
    namespace; a recording without the topic: none)."""
    return {name: s for name, s in worst(read_statuses(path)).items()
            if name.startswith(f"{namespace}/")}


# ------------------------------------------------------------------------------- outputs
def _label_runs(runs: Sequence[RecordedRun]) -> None:
    base = [f"{r.labels['controller']}/{r.labels['scenario']}"
            if r.labels["controller"] and r.labels["scenario"] else r.stem for r in runs]
    for r, b in zip(runs, base):
        r.label = b if base.count(b) == 1 else f"{b} ({r.stem})"
    labels = [r.label for r in runs]
    for i, r in enumerate(runs):  # same stem in two directories
        if labels.count(r.label) > 1:
            r.label = f"{r.label} #{i + 1}"


def _um(x) -> str:
    return "-" if x is None else f"{x * 1e6:.3f}"


def metrics_table(runs: Sequence[RecordedRun]) -> str:
    """``metrics.md``: one line per run."""
    lines = ["# Recorded runs", "",
             "Tracking error z1 over the steady-state window (last 10 s of the run): M_e = max|z1|,"
             " mu = mean|z1|, sigma = std|z1|, RMS; in micrometres.", "",
             "| run | file | status | window [s] | M_e [um] | mu [um] | sigma [um] | RMS [um] | "
             "max abs u [V] | bounds held |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        m = r.metrics
        w = m["steady_state_window"]
        umax = "-" if m["max_abs_u"] is None else f"{m['max_abs_u']:.4f}"
        lines.append(f"| {r.label} | {Path(r.path).name} | {m['status']} | {w[0]:g}-{w[1]:g} | "
                     f"{_um(m['max_abs_z1'])} | {_um(m['mean_abs_z1'])} | "
                     f"{_um(m['std_abs_z1'])} | {_um(m['rms_z1'])} | {umax} | "
                     f"{'n/a' if m['bounds_held'] is None else 'yes' if m['bounds_held'] else 'no'} |")
    return "\n".join(lines) + "\n"


def health_table(runs: Sequence[RecordedRun]) -> str:
    """``metrics.md``'s diagnostics: each node's worst status on /diagnostics."""
    lines = ["## Diagnostics", "",
             "Each node's worst status on /diagnostics (docs/NODES.md, \"Diagnostics\").", "",
             "| run | status | level | t [s] | message |", "|---|---|---|---|---|"]
    for r in runs:
        for name, s in sorted(r.health.items()):
            lines.append(f"| {r.label} | {name} | {s.level_name} | {s.t:g} | "
                         f"{s.message.replace('|', '/')} |")
        if not r.health:
            lines.append(f"| {r.label} | (none recorded) | - | - | - |")
    return "\n".join(lines) + "\n"


def _figures(runs: Sequence[RecordedRun], out: Path, progress: Optional[bool] = None) -> list:
    """The figures of every scenario (drawn, then saved under a progress bar)."""
    from .figures import case_figures, save_figure

    groups: dict[str, list[RecordedRun]] = {}
    for r in runs:
        if r.columns["t"].size:
            groups.setdefault(r.labels["scenario"] or "unlabelled", []).append(r)
    drawn = []
    extra = 17
    for scenario, members in groups.items():
        if scenario in CASES:
            title, number = CASES[scenario]
        else:
            title, number = f"{scenario.capitalize()} command", extra
            extra += 7
        names = [m.labels["controller"].upper() or m.label for m in members]
        if len(set(names)) != len(names):
            names = [m.label for m in members]
        series = {n: m.columns for n, m in zip(names, members)}
        main = "AAPPC" if "AAPPC" in series else names[0]
        drawn.append(case_figures(series, title, number, main=main))
    todo = [f for group in drawn for f in group]
    with progress_bar(todo, desc="figures", unit="figure", enabled=progress) as bar:
        return [save_figure(f, out) for f in bar]


def _sanitize(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text.strip("/")) or "topic"


def write_report(runs: Sequence[RecordedRun], out_dir, csv_topics: Sequence[str] = (),
                 progress: Optional[bool] = None, figures: bool = True) -> dict[str, list[Path]]:
    """Write metrics.json, metrics.md, the figures (unless ``figures`` is false: matplotlib
    is then not imported) and the CSV tables; returns the paths (``figures``: one PNG per
    figure; ``figure_files``: every file of every figure)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _label_runs(runs)
    doc = {}
    for r in runs:
        lost = r.counts.get("lost_total", "")
        doc[r.label] = dict(r.metrics, **r.labels, recording=str(Path(r.path).resolve()),
                            truncated=r.truncated, corrupt_chunks=r.corrupt_chunks,
                            samples_not_computed=r.samples_not_computed,
                            messages_lost=int(lost) if lost.isdigit()
                            else None, warnings=list(r.warnings),
                            diagnostics={n: {"level": h.level_name, "t": h.t,
                                             "message": h.message}
                                         for n, h in sorted(r.health.items())})
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    drawn = _figures(runs, out, progress) if figures else []
    table = metrics_table(runs) + "\n" + health_table(runs)
    if drawn:
        from .figures import markdown

        table += "\n".join(["", "## Figures", ""] + markdown(drawn))
    (out / "metrics.md").write_text(table)
    written = {"metrics": [out / "metrics.json", out / "metrics.md"],
               "figures": [f.png for f in drawn],
               "figure_files": [p for f in drawn for p in f.files], "csv": []}
    for r in runs:
        for topic in csv_topics:
            name = _sanitize(topic) + ".csv"
            if len(runs) > 1:
                name = f"{_sanitize(r.label)}_{name}"
            mcap_reader.export_csv(r.path, qualify(topic, r.namespace), out / name)
            written["csv"].append(out / name)
    return written


def _check_csv_topics(run: RecordedRun, topics: Sequence[str]) -> None:
    if not topics:
        return
    available = mcap_reader.recording_info(run.path).topics
    arrays = [t for t, info in available.items() if info["type"] == FLOAT64_MULTIARRAY]
    for name in topics:
        topic = qualify(name, run.namespace)
        if topic not in available:
            raise ReportError(f"--csv {topic}: no such topic in {run.path} (topics: "
                              f"{', '.join(sorted(available))})")
        if topic not in arrays:
            raise ReportError(f"--csv {topic}: not a Float64MultiArray topic; CSV export "
                              f"takes one of {', '.join(sorted(arrays))}")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="report.sh", description="Figures, metrics and CSV tables from recorded runs "
        "(MCAP), decoded without the project's nodes.")
    ap.add_argument("files", nargs="+", metavar="BAG|FILE.mcap",
                    help="rosbag2 bag directories (launch.sh: DIR/run) or MCAP files")
    ap.add_argument("--out", required=True, metavar="DIR", help="output directory")
    ap.add_argument("--csv", nargs="+", action="extend", default=[], metavar="TOPIC",
                    help="also export these Float64MultiArray topics as CSV")
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                    help="progress bar on stderr (files, figures, ETA); default: only when "
                    "stderr is a terminal")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="draw the paper's figures (PNG and SVG); --no-figures: metrics and "
                    "CSV tables only, without matplotlib (default: draw)")
    return ap


def _fail(message: str) -> int:
    return fail("report.sh", message)


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of report.sh; returns the exit status (docs/ARCHITECTURE.md, "Reports and
    figures")."""
    return run_cli("report.sh", _main, build_parser().parse_args(argv), interrupted=130)


def _load_all(args) -> list[RecordedRun]:
    """Every file of ``args.files`` decoded (raises ReportError naming the file)."""
    runs = []
    with progress_bar(args.files, desc="recordings", unit="file", enabled=args.progress) as bar:
        for path in bar:
            try:
                _file, note = resolve_input(path)
                if note:
                    print(f"report.sh: warning: {note}", file=sys.stderr, flush=True)
                run = load_run(path)
                _check_csv_topics(run, args.csv)
            except (RecordingError, ReportError) as exc:
                raise ReportError(f"{path}: {exc}" if path not in str(exc) else str(exc)) from exc
            runs.append(run)
    return runs


def _main(args) -> int:
    try:
        runs = _load_all(args)
    except (RecordingError, ReportError) as exc:
        return _fail(str(exc))
    try:
        written = write_report(runs, args.out, args.csv, args.progress, args.figures)
    except (RecordingError, OSError) as exc:
        return _fail(str(exc))
    bad = False
    for r in runs:
        m = r.metrics
        for w in r.warnings:
            print(f"report.sh: warning: {r.path}: {w}", file=sys.stderr, flush=True)
        bad = bad or r.truncated or r.corrupt_chunks > 0
        print(f"{r.label}: {m['status']}; {m['samples']} samples, steady-state max|z1| "
              f"{_um(m['max_abs_z1'])} um, rms {_um(m['rms_z1'])} um, bounds held: "
              f"{'n/a (no prescribed bounds)' if m['bounds_held'] is None else m['bounds_held']}")
    print(f"report written to {Path(args.out).resolve()}: metrics.json, metrics.md, "
          f"{len(written['figures'])} figures, {len(written['csv'])} CSV tables")
    return EXIT_BAD_INPUT if bad else 0


if __name__ == "__main__":
    sys.exit(main())
