"""Report of a robustness study: per-run table, metrics.json, figures, worst cases, markdown.

Main entries: :func:`write_table` / :func:`read_table`, :func:`summarize`, :func:`worst_cases`,
:func:`markdown`, :func:`succeeded`, :func:`fault_kind`. The row's keys and what a success is:
docs/OFFLINE.md, "Studies". No rclpy.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import numpy as np

from axis_runtime import config
from .study_runs import Quantity, StudySpec, quantity_columns, simulate_command

__all__ = ["HEAD", "METRICS", "FAULT_KINDS", "PERCENTILES", "REFERENCE", "columns", "succeeded",
           "fault_kind", "write_table", "read_table", "summarize", "worst_cases", "markdown",
           "quantities_of", "unit_of", "value_type", "me_of", "check_labels"]

HEAD = ("run", "controller", "scenario", "point", "kind")  #: first columns of the table
METRICS = ("status", "fault_time", "fault_cause", "M_e", "mu", "sigma", "rms", "max_abs_u",
           "max_abs_chi1", "max_abs_chi2", "max_abs_chi3", "bounds_held", "bound_violations",
           "samples")  #: last columns of the table
FAULT_KINDS = ("bound violated", "limit", "end-stop", "non-finite", "other")  #: fault causes by kind
PERCENTILES = (50, 90, 95, 99)  #: percentiles of M_e in the summary
REFERENCE = "aappc"  #: the controller compared with the others in the report
_INTS = ("run", "point", "bound_violations", "samples")
_FLOATS = ("fault_time", "M_e", "mu", "sigma", "rms", "max_abs_u", "max_abs_chi1",
           "max_abs_chi2", "max_abs_chi3")
_CAUSES = (("prescribed bound", "bound violated"), ("soft limit", "limit"),
           ("velocity limit", "limit"), ("end-stop", "end-stop"),
           ("non-finite", "non-finite"))


# ------------------------------------------------------------------------------ rows
def columns(spec: StudySpec) -> tuple[str, ...]:
    """The columns of the per-run table: :data:`HEAD`, the quantity labels, :data:`METRICS`."""
    return HEAD + quantity_columns(spec) + METRICS


def succeeded(row: Mapping[str, Any]) -> bool:
    """Status "ok", the bounds not broken (``bounds_held`` not False) and no clamped sample."""
    return (row.get("status") == "ok" and row.get("bounds_held") is not False
            and not row.get("bound_violations"))


def fault_kind(cause: Optional[str]) -> str:
    """The kind (one of :data:`FAULT_KINDS`) of a fault from its cause text."""
    text = (cause or "").lower()
    return next((kind for key, kind in _CAUSES if key in text), "other")


def quantities_of(spec: StudySpec) -> dict[str, Quantity]:
    """Every quantity of ``spec`` by label (global ones, then each scenario's)."""
    out = dict(spec.uncertain)
    for scenario in spec.scenarios.values():
        out.update(scenario.uncertain)
    return out


def unit_of(q: Quantity) -> str:
    """Unit of a quantity's column: "x nominal" for a factor, else its first parameter's."""
    return "x nominal" if q.mode == "factor" else config.NODE_GROUPS[q.params[0][0]][q.params[0][1]].unit


def value_type(q: Quantity) -> type:
    """Python type of a quantity's values: its first parameter's (a factor is a float)."""
    return float if q.mode == "factor" else config.NODE_GROUPS[q.params[0][0]][q.params[0][1]].python_type


# ------------------------------------------------------------------------------ table
def _cell(value: Any) -> str:
    """CSV text of a value: None empty, floats by repr (exact), bools True/False."""
    value = value.item() if isinstance(value, np.generic) else value
    return "" if value is None else repr(value) if isinstance(value, float) else str(value)


def _parser(kind: type) -> Callable[[str], Any]:
    if kind is bool:
        return lambda text: {"True": True, "False": False}[text]
    return kind


def write_table(rows: Iterable[Mapping[str, Any]], spec: StudySpec, path: "str | Path") -> Path:
    """Write the per-run table as CSV: a header of :func:`columns`, one line per row.

    Parameters
    ----------
    rows : iterable of mapping
        The runs (keys: docs/OFFLINE.md, "Studies"; a missing key is None), in the order
        written.
    spec : StudySpec
        The study (its quantity columns).
    path : str or Path
        The CSV file (UTF-8, replaced). Floats are written by repr (read back exactly),
        None as an empty cell, bools as True/False.

    Returns
    -------
    Path
        ``path``.
    """
    path, names = Path(path), columns(spec)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(names)
        for row in rows:
            writer.writerow([_cell(row.get(name)) for name in names])
    return path


def read_table(path: "str | Path", spec: StudySpec) -> list[dict]:
    """Read a table of :func:`write_table` back, each cell with its type (exact round trip).

    Parameters
    ----------
    path : str or Path
        The CSV file; its header must be :func:`columns` of ``spec``.
    spec : StudySpec
        The study (a quantity's type is its first parameter's, a factor's float).

    Returns
    -------
    list of dict
        The rows; an empty cell is None (so is an empty text). A ValueError names a wrong
        header or the row and column of a cell that does not parse.
    """
    names = columns(spec)
    kinds = {n: int for n in _INTS} | {n: float for n in _FLOATS} | {"bounds_held": bool}
    kinds |= {label: value_type(q) for label, q in quantities_of(spec).items()}
    parsers = [_parser(kinds.get(n, str)) for n in names]
    rows = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = tuple(next(reader, ()))
        if header != names:
            raise ValueError(f"{path}: the columns {', '.join(header) or '(none)'} are not those "
                             f"of study '{spec.name}': {', '.join(names)}")
        for line, cells in enumerate(reader, start=1):
            if len(cells) != len(names):
                raise ValueError(f"{path}: row {line} has {len(cells)} cells, expected {len(names)}")
            row = {}
            for name, parse, text in zip(names, parsers, cells):
                try:
                    row[name] = None if text == "" else parse(text)
                except (KeyError, ValueError):
                    raise ValueError(f"{path}: row {line}, column {name}: cannot read "
                                     f"{text!r}") from None
            rows.append(row)
    return rows


# ------------------------------------------------------------------------------ summary
def _json(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and every non-finite float as None."""
    if isinstance(value, Mapping):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    value = value.item() if isinstance(value, np.generic) else value
    return None if isinstance(value, float) and not math.isfinite(value) else value


def me_of(row: Mapping[str, Any]) -> float:
    """M_e of a row [m], NaN when missing."""
    value = row.get("M_e")
    return math.nan if value is None else float(value)


def _severity(row: Mapping[str, Any]) -> tuple:
    """Sort key, worst first: faults by earliest fault time, then the largest M_e (a missing
    or NaN M_e of an ok run is the worst of those), then the run index."""
    if row.get("status") != "ok":
        t = row.get("fault_time")
        return (0, math.inf if t is None else float(t), row["run"])
    me = me_of(row)
    return (1, -math.inf if math.isnan(me) else -me, row["run"])


def _stats(rows: Sequence[Mapping[str, Any]]) -> dict:
    """Summary of a group of runs (see :func:`summarize`)."""
    n = len(rows)
    ok = [r for r in rows if r.get("status") == "ok"]
    me = np.array([me_of(r) for r in ok if r.get("M_e") is not None], float)
    mu = [float(r["mu"]) for r in ok if r.get("mu") is not None]
    levels = np.percentile(me, PERCENTILES) if me.size else [None] * len(PERCENTILES)
    spread = {f"p{p}": v for p, v in zip(PERCENTILES, levels)}
    spread["max"] = float(me.max()) if me.size else None
    faults = dict.fromkeys(FAULT_KINDS, 0)
    status: dict[str, int] = {}
    for r in rows:
        status[r.get("status")] = status.get(r.get("status"), 0) + 1
        if r.get("status") != "ok":
            faults[fault_kind(r.get("fault_cause"))] += 1
    good = sum(succeeded(r) for r in rows)
    worst = min(rows, key=_severity) if rows else None
    return {"runs": n, "ok": len(ok), "succeeded": good,
            "ok_fraction": len(ok) / n if n else None, "success_fraction": good / n if n else None,
            "M_e": spread, "mu_median": float(np.median(mu)) if mu else None,
            "worst": None if worst is None else {"run": worst["run"], "M_e": worst.get("M_e"),
                                                 "status": worst.get("status")},
            "faults": faults, "status": status}


def check_labels(rows: Sequence[Mapping[str, Any]], spec: StudySpec) -> None:
    for r in rows:
        if r.get("controller") not in spec.controllers or r.get("scenario") not in spec.scenarios:
            raise ValueError(f"run {r.get('run')!r}: controller {r.get('controller')!r} / scenario "
                             f"{r.get('scenario')!r} is not of study '{spec.name}'")


def summarize(rows: Sequence[Mapping[str, Any]], spec: StudySpec) -> dict:
    """The summary of metrics.json, JSON-clean (a non-finite or missing number is None).

    Parameters
    ----------
    rows, spec : the runs (keys: docs/OFFLINE.md, "Studies") and their study.

    Returns
    -------
    dict
        ``study``, ``preset``, ``planned_runs`` (of the spec), ``runs`` (rows given), ``units``
        and ``controllers``: label -> ``{"all": S, "scenarios": {label: S}}``, S holding
        ``runs``, ``ok``, ``succeeded`` (counts), ``ok_fraction`` (no fault),
        ``success_fraction`` (:func:`succeeded`), ``M_e`` (``p50``, ``p90``, ``p95``, ``p99``,
        ``max`` over the ok runs [m], numpy's linear percentiles), ``mu_median`` [m],
        ``worst`` (``run``, ``M_e``, ``status`` of the worst run: :func:`worst_cases`' order),
        ``faults`` (count by :data:`FAULT_KINDS`) and ``status`` (count by status).
    """
    check_labels(rows, spec)
    controllers = {}
    for ctl in spec.controllers:
        mine = [r for r in rows if r["controller"] == ctl]
        controllers[ctl] = {"all": _stats(mine), "scenarios": {
            sc: _stats([r for r in mine if r["scenario"] == sc]) for sc in spec.scenarios}}
    return _json({"study": spec.name, "preset": spec.preset, "planned_runs": len(spec.runs()),
                  "runs": len(rows), "units": {"M_e": "m", "mu": "m", "fault_time": "s"},
                  "controllers": controllers})


# ------------------------------------------------------------------------------ success grid



# ------------------------------------------------------------------------------ worst cases
def worst_cases(rows: Sequence[Mapping[str, Any]], spec: StudySpec, n: int = 10) -> list[dict]:
    """The ``n`` worst runs of each controller, each with the command that reproduces it.

    Parameters
    ----------
    rows, spec : the runs and their study (a row not of ``spec.runs()`` is a ValueError).
    n : int
        Runs per controller.

    Returns
    -------
    list of dict
        By controller (spec order), worst first: faults by earliest ``fault_time``, then the
        largest ``M_e``. Keys: ``controller``, ``rank`` (1 ...), ``run``, ``scenario``,
        ``point``, ``kind``, ``status``, ``fault_time`` [s], ``fault_cause``, ``M_e`` [m],
        ``values`` (label -> value), ``command`` (:func:`~axis_offline.study_spec.simulate_command`);
        JSON-clean, as :func:`summarize`.
    """
    by_index = {r.run: r for r in spec.runs()}
    out = []
    for ctl in spec.controllers:
        mine = sorted((r for r in rows if r["controller"] == ctl), key=_severity)
        for rank, row in enumerate(mine[:max(n, 0)], start=1):
            run = by_index.get(row["run"])
            if run is None or (run.controller, run.scenario) != (row["controller"], row["scenario"]):
                raise ValueError(f"run {row['run']!r} ({row['controller']}, {row['scenario']}) is "
                                 f"not a run of study '{spec.name}'")
            out.append(_json({"controller": ctl, "rank": rank, "run": run.run, "scenario": run.scenario,
                        "point": run.point, "kind": run.kind, "status": row.get("status"),
                        "fault_time": row.get("fault_time"), "fault_cause": row.get("fault_cause"),
                        "M_e": row.get("M_e"), "values": dict(run.values),
                        "command": simulate_command(run, spec)}))
    return out


# ------------------------------------------------------------------------------ markdown
def _pct(x: Optional[float]) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _um(x: Optional[float]) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{1e6 * x:.4g}"


def _cell_md(text: object) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _table(head: Sequence[str], body: Iterable[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return lines + ["| " + " | ".join(_cell_md(c) for c in row) + " |" for row in body]


def _envelope(spec: StudySpec) -> list[str]:
    scope = {label: "every scenario" for label in spec.uncertain}
    for sc in spec.scenarios.values():
        scope.update({label: sc.label for label in sc.uncertain})
    body = []
    for label, q in quantities_of(spec).items():
        args = ", ".join(f"{a:.10g}" if isinstance(a, float) else str(a) for a in q.dist.args)
        body.append([f"`{label}`", ", ".join(f"`{n}/{p}`" for n, p in q.params),
                     f"{q.mode}: {q.dist.kind} [{args}]", _cell_md(q.nominal),
                     unit_of(q) or "-", scope[label]])
    if not body:
        return ["No uncertain quantity: every run is at the preset's values."]
    return _table(["quantity", "parameters", "distribution", "nominal", "unit", "scenarios"], body)


def _entry(summary: Mapping, controller: str, scope: Optional[str]) -> Optional[Mapping]:
    groups = summary.get("controllers", {}).get(controller)
    if not groups:
        return None
    return groups.get("all") if scope is None else groups.get("scenarios", {}).get(scope)


def _scope_title(scope: Optional[str]) -> str:
    return "all scenarios" if scope is None else f"scenario {scope}"


def _summary_tables(spec: StudySpec, summary: Mapping) -> list[str]:
    lines: list[str] = []
    head = ["controller", "runs", "ok", "success", "M_e p50 [µm]", "M_e p95 [µm]",
            "M_e max [µm]", "faults: " + " / ".join(FAULT_KINDS)]
    for scope in list(spec.scenarios) + [None]:
        body = []
        for ctl in spec.controllers:
            s = _entry(summary, ctl, scope)
            if s:
                me = s["M_e"]
                body.append([ctl, s["runs"], _pct(s["ok_fraction"]), _pct(s["success_fraction"]),
                             _um(me["p50"]), _um(me["p95"]), _um(me["max"]),
                             " / ".join(str(s["faults"][k]) for k in FAULT_KINDS)])
        lines += ["", f"### {_scope_title(scope).capitalize()}", ""] + _table(head, body)
    return lines


_CAPTIONS = {
    "success_grid": "Success fraction (status ok, bounds held, no clamped sample) over {grid}, "
                    "{bins} x {bins} bins over each quantity's range; one panel per scenario and "
                    "controller; blank cells hold no run.",
    "me_cdf": "Cumulative distribution of M_e (max |z1| over the steady window [µm]) per "
              "controller, one panel per scenario; a faulted run counts as M_e = +inf, so a "
              "curve ends at its ok fraction (legend).",
}


def _figure_lines(spec: StudySpec, figures: Sequence["str | Path"]) -> list[str]:
    if not figures:
        return ["", "None drawn (`--no-figures`)."]
    stems: dict[str, list[str]] = {}
    for f in figures:
        path = Path(f).as_posix()
        stems.setdefault(path.rsplit(".", 1)[0], []).append(path)
    grid = " x ".join(spec.figures.success_grid or ())
    lines: list[str] = []
    for stem, paths in stems.items():
        name = stem.rsplit("/", 1)[-1]
        caption = _CAPTIONS.get(name, name).format(grid=grid, bins=spec.figures.bins)
        png = next((p for p in paths if p.endswith(".png")), None)
        links = " ".join(f"[{p.rsplit('.', 1)[-1].upper()}]({p})" for p in paths if p != png)
        lines += [""] + ([f"![{name}]({png})", ""] if png else []) + [f"*{caption}* {links}".rstrip()]
    return lines


def _worst_lines(spec: StudySpec, worst: Sequence[Mapping]) -> list[str]:
    lines: list[str] = []
    for ctl in spec.controllers:
        mine = [w for w in worst if w["controller"] == ctl]
        if not mine:
            continue
        body = [[w["rank"], w["run"], w["scenario"], f"{w['kind']} {w['point']}", w["status"],
                 "-" if w["fault_time"] is None else f"{w['fault_time']:.4g}", _um(w["M_e"]),
                 w["fault_cause"] or "-"] for w in mine]
        lines += ["", f"### {ctl}", ""]
        lines += _table(["rank", "run", "scenario", "point", "status", "fault time [s]",
                         "M_e [µm]", "cause"], body)
        lines += ["", "```sh"]
        for w in mine:
            lines += [f"# {w['rank']}. run {w['run']} ({w['scenario']}, {w['kind']} point "
                      f"{w['point']})", w["command"]]
        lines.append("```")
    return lines


def _reference(spec: StudySpec) -> Optional[str]:
    """The AAPPC controller: the one labelled :data:`REFERENCE`, else the first of that type."""
    if REFERENCE in spec.controllers:
        return REFERENCE
    return next((c.label for c in spec.controllers.values() if c.controller_type == REFERENCE), None)


def _compare(ref: str, other: str, scope: Optional[str], a: Mapping, b: Mapping) -> str:
    """One sentence: ``ref`` against ``other`` on success fraction and M_e p95, with numbers."""
    sa, sb = a["success_fraction"], b["success_fraction"]
    how = "more often than" if sa > sb else "less often than" if sa < sb else "as often as"
    signs = {(sa > sb) - (sa < sb)}
    pa, pb = a["M_e"]["p95"], b["M_e"]["p95"]
    if pa is None or pb is None:
        missing = " and ".join(c for c, p in ((ref, pa), (other, pb)) if p is None)
        tail = f"M_e p95 cannot be compared ({missing}: no ok run)"
    else:
        size = "smaller than" if pa < pb else "larger than" if pa > pb else "equal to"
        tail = f"its M_e p95 over the ok runs is {size} {other}'s ({_um(pa)} µm vs {_um(pb)} µm)"
        signs.add((pa < pb) - (pa > pb))
    signs.discard(0)
    verdict = "neither is better on both" if len(signs) > 1 else "they are even" if not signs \
        else f"{ref} is {'better' if signs.pop() > 0 else 'worse'} here"
    runs = f"{a['runs']} runs each" if a["runs"] == b["runs"] else f"{a['runs']} and {b['runs']} runs"
    return (f"In {_scope_title(scope)}, {ref} succeeds {how} {other} ({_pct(sa)} vs {_pct(sb)} "
            f"of {runs}) and {tail}, so {verdict}.")


def _comparison_lines(spec: StudySpec, summary: Mapping) -> list[str]:
    ref = _reference(spec)
    if ref is None:
        return ["", f"No {REFERENCE} controller in this study: nothing to compare."]
    lines = [""]
    for scope in list(spec.scenarios) + [None]:
        a = _entry(summary, ref, scope)
        for other in spec.controllers:
            b = _entry(summary, other, scope)
            if other != ref and a and b and a["runs"] and b["runs"]:
                lines.append(f"- {_compare(ref, other, scope, a, b)}")
    return lines if len(lines) > 1 else ["", "No runs to compare."]


def markdown(spec: StudySpec, summary: Mapping, worst: Sequence[Mapping],
             figures: Sequence["str | Path"], command: str) -> str:
    """The report page of a study (for docs/ROBUSTNESS.md), as markdown text.

    Parameters
    ----------
    spec, summary, worst : the study, :func:`summarize` (or metrics.json) and :func:`worst_cases`.
    figures : sequence of str or Path
        Figure files relative to the page's directory (PNG shown, the other formats linked).
    command : str
        The command that regenerates the page (in a code block).

    Notes
    -----
    Sections: the command, setup, controllers, envelope, a summary table per scenario and over
    all (ok and success in percent, ``f"{100 * x:.1f} %"``; M_e in µm, ``f"{1e6 * x:.4g}"``),
    figures, worst cases with their commands, and "Where AAPPC is better and where it is not":
    per scenario and other controller, one sentence on success fraction and M_e p95.
    """
    points = ", ".join(f"{sc}: {len(spec.points(sc))} points" for sc in spec.scenarios)
    ctls = _table(["controller", "controller_type", "overrides"],
                  [[c.label, c.controller_type, ", ".join(f"{k}={v!r}" for k, v in c.set) or "-"]
                   for c in spec.controllers.values()])
    lines = [f"# Robustness study `{spec.name}`", "", "Regenerate this page with:", "", "```sh",
             command, "```", "", f"Preset `{spec.preset}`, {spec.duration:g} s per run, metrics "
             f"over the last {spec.steady_window:g} s, seed {spec.seed}, {spec.draws} draws, "
             f"corners: {spec.corners if spec.corners is not None else 'none'}, nominal point: "
             f"{'yes' if spec.nominal else 'no'}.", "",
             f"Runs: {summary.get('runs')} of {summary.get('planned_runs')} planned ({points}; "
             f"each point with every one of the {len(spec.controllers)} controllers). A run "
             "succeeds when it ends without a fault, its prescribed bounds held and no sample "
             "was computed with a clamped bound ratio.", "", "## Controllers", "", *ctls, "",
             "## Envelope", "", *_envelope(spec), "", "## Summary",
             *_summary_tables(spec, summary), "", "## Figures", *_figure_lines(spec, figures), "",
             "## Worst cases", *_worst_lines(spec, worst), "",
             "## Where AAPPC is better and where it is not", *_comparison_lines(spec, summary)]
    return "\n".join(lines) + "\n"
