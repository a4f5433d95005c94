"""Figures of a robustness study: success over a 2-D grid of two quantities, CDF of M_e.

Main entries: :func:`success_grid`, :func:`write_figures` (PNG and SVG, captions in the report
page). The rows: :mod:`axis_offline.study_report`. No rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figures import PaperFigure, save_figure  # noqa: E402
from .study_report import (REFERENCE, check_labels, me_of, quantities_of,  # noqa: E402
                           succeeded, unit_of, value_type)
from .study_runs import Quantity, StudySpec  # noqa: E402

__all__ = ["CMAP", "success_grid", "write_figures"]

CMAP = "viridis"  #: colormap of the success fraction (0 ... 1)
_STYLES = ("-", "--", "-.", ":")
_ME_UM = r"$M_e$ [$\mathrm{\mu}$m]"


@dataclass(frozen=True)
class _Axis:
    """An axis of the success grid: bin ``edges``, value -> coordinate, category ticks, log."""
    edges: np.ndarray
    coord: Callable[[Any], float]
    ticks: Optional[tuple] = None
    log: bool = False


def _axis(rows: Sequence[Mapping[str, Any]], spec: StudySpec, label: str) -> _Axis:
    """The bins of quantity ``label`` (see :func:`success_grid`)."""
    q = quantities_of(spec)[label]
    values = [r[label] for r in rows if r.get(label) is not None]
    if value_type(q) in (str, bool):
        cats = list(dict.fromkeys(list(q.dist.args) + values))
        return _Axis(np.arange(len(cats) + 1) - 0.5, lambda v: float(cats.index(v)),
                     (tuple(range(len(cats))), tuple(str(c) for c in cats)))
    if q.dist.ranged:
        lo, hi = q.dist.args
    else:
        lo, hi = (min(values), max(values)) if values else (q.nominal, q.nominal)
    lo, hi = float(lo), float(hi)
    if lo == hi:
        half = 0.5 * abs(lo) or 0.5
        lo, hi = lo - half, hi + half
    log = q.dist.kind == "loguniform"
    edges = (np.geomspace if log else np.linspace)(lo, hi, spec.figures.bins + 1)
    return _Axis(edges, float, None, log)


def _bin(edges: np.ndarray, x: float) -> Optional[int]:
    """Index of the bin ``[e_i, e_i+1)`` holding ``x`` (the last bin closed), or None."""
    n = len(edges) - 1
    if not math.isfinite(x) or not edges[0] <= x <= edges[-1]:
        return None
    return n - 1 if x == edges[-1] else int(np.searchsorted(edges, x, side="right")) - 1


def success_grid(rows: Sequence[Mapping[str, Any]], spec: StudySpec, controller: str,
                 scenario: Optional[str] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Success fraction of ``controller`` over the quantities of ``spec.figures.success_grid``.

    Parameters
    ----------
    rows, spec : the runs and their study; the edges are over every row (any controller).
    controller : str
    scenario : str, optional
        Only this scenario's runs (default: every run that has both quantities).

    Returns
    -------
    x_edges, y_edges : ndarray
        ``spec.figures.bins`` bins over each quantity's range (uniform/loguniform: its range,
        log-spaced for loguniform; else its values' range), in its unit; a text or bool
        quantity has one bin per value, at 0, 1, ...
    fraction : ndarray, shape (len(x_edges) - 1, len(y_edges) - 1)
        ``fraction[i, j]``: the succeeded share of the runs in ``[x_edges[i], x_edges[i+1])`` x
        ``[y_edges[j], y_edges[j+1])`` (last bins closed); NaN where there is no run.
    """
    if spec.figures.success_grid is None:
        raise ValueError(f"study '{spec.name}' has no figures.success_grid")
    qx, qy = spec.figures.success_grid
    ax, ay = _axis(rows, spec, qx), _axis(rows, spec, qy)
    total = np.zeros((len(ax.edges) - 1, len(ay.edges) - 1))
    good = np.zeros_like(total)
    for r in rows:
        if r["controller"] != controller or (scenario is not None and r["scenario"] != scenario) \
                or r.get(qx) is None or r.get(qy) is None:
            continue
        i, j = _bin(ax.edges, ax.coord(r[qx])), _bin(ay.edges, ay.coord(r[qy]))
        if i is not None and j is not None:
            total[i, j] += 1
            good[i, j] += succeeded(r)
    fraction = np.divide(good, total, out=np.full_like(total, np.nan), where=total > 0)
    return ax.edges, ay.edges, fraction


# ------------------------------------------------------------------------------ figures
def _dress(axes, axis: _Axis, which: str, q: Quantity) -> None:
    """Scale, category ticks and label (quantity [unit]) of the x or y axis of a panel."""
    if axis.log:
        getattr(axes, f"set_{which}scale")("log")
    if axis.ticks:
        getattr(axes, f"set_{which}ticks")(*axis.ticks)
    getattr(axes, f"set_{which}label")(f"{q.label} [{unit_of(q)}]" if unit_of(q) else q.label)


def _grid_figure(rows: Sequence[Mapping[str, Any]], spec: StudySpec) -> Optional[plt.Figure]:
    """Success fraction: one panel per scenario (row) and controller (column)."""
    qx, qy = spec.figures.success_grid
    scenarios = [s for s in spec.scenarios if {qx, qy} <= {q.label for q in spec.quantities(s)}]
    if not scenarios:
        return None
    quantities, ctls = quantities_of(spec), list(spec.controllers)
    ax_x, ax_y = _axis(rows, spec, qx), _axis(rows, spec, qy)
    fig, axes = plt.subplots(len(scenarios), len(ctls), squeeze=False, sharex=True, sharey=True,
                             figsize=(1.4 + 3.2 * len(ctls), 0.6 + 2.8 * len(scenarios)),
                             layout="constrained")
    for row, sc in zip(axes, scenarios):
        for ax, ctl in zip(row, ctls):
            xe, ye, fraction = success_grid(rows, spec, ctl, sc)
            mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(fraction.T), cmap=CMAP,
                                 vmin=0.0, vmax=1.0)
            ax.set_title(f"{ctl}, {sc}", fontsize=9)
            _dress(ax, ax_x, "x", quantities[qx])
            _dress(ax, ax_y, "y", quantities[qy])
            ax.label_outer()
    fig.colorbar(mesh, ax=axes, label="success fraction [1]", shrink=0.9)
    return fig


def _cdf_panel(ax, rows: Sequence[Mapping[str, Any]], spec: StudySpec, scenario: str) -> None:
    """CDF of M_e [µm] of every controller in ``scenario``, faulted runs at +inf."""
    curves = {}
    for ctl in spec.controllers:
        mine = [r for r in rows if r["controller"] == ctl and r["scenario"] == scenario]
        ok = [r for r in mine if r.get("status") == "ok"]
        x = np.sort([1e6 * me_of(r) for r in ok if math.isfinite(me_of(r))])
        curves[ctl] = (x, len(mine), len(ok))
    finite = np.concatenate([c[0] for c in curves.values()])
    positive = finite[finite > 0]
    right = float(finite.max()) if finite.size else 1.0
    for j, (ctl, (x, n, ok)) in enumerate(curves.items()):
        label = f"{ctl} (ok {100 * ok / n:.0f} %)" if n else f"{ctl} (no run)"
        style = dict(color=f"C{j}", ls=_STYLES[j % len(_STYLES)], lw=1.3, label=label,
                     zorder=3 if ctl == REFERENCE else 2)
        if x.size:
            y = np.arange(1, x.size + 1) / n
            ax.step(np.r_[x[0], x, right], np.r_[0.0, y, y[-1]], where="post", **style)
        else:
            ax.plot([], [], **style)
    if positive.size and positive.max() > 10 * positive.min():
        ax.set_xscale("log")
    ax.set_ylim(0.0, 1.02)
    ax.set_title(scenario, fontsize=9)
    ax.set_xlabel(_ME_UM)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, fontsize=8, frameon=False)


def write_figures(rows: Sequence[Mapping[str, Any]], spec: StudySpec,
                  out_dir: "str | Path") -> list[Path]:
    """Draw the figures of a study; save each as PNG and SVG in ``out_dir``; the files.

    ``success_grid`` (if ``spec.figures.success_grid`` is set): :func:`success_grid` of each
    scenario (rows) and controller (columns), colormap :data:`CMAP` over 0 ... 1, blank cells
    without runs. ``me_cdf``: the CDF of M_e [µm] per controller, one panel per scenario, a
    faulted run at +inf (the curve ends at the ok fraction the legend gives), log x beyond a
    decade. Captions are in :func:`markdown`, not in the images.
    """
    check_labels(rows, spec)
    drawn = []
    if spec.figures.success_grid is not None:
        drawn.append(("success_grid", _grid_figure(rows, spec)))
    fig, axes = plt.subplots(1, len(spec.scenarios), squeeze=False, sharey=True,
                             figsize=(0.8 + 4.0 * len(spec.scenarios), 3.8), layout="constrained")
    for ax, sc in zip(axes[0], spec.scenarios):
        _cdf_panel(ax, rows, spec, sc)
    axes[0, 0].set_ylabel(r"fraction of runs with $M_e \leq x$ [1]")
    drawn.append(("me_cdf", fig))
    files: list[Path] = []
    for number, (name, fig) in enumerate((d for d in drawn if d[1] is not None), start=1):
        files += save_figure(PaperFigure(number, name, "", fig), out_dir).files
    return files
