"""The paper's figures (Figs. 3-9 for Case 1, 10-16 for Case 2) and the law comparison, from
run tables.

Main entries: :func:`paper_figures`, :func:`law_comparison`, :func:`markdown` (the captions).
A run is a mapping column -> array with at least ``t, r, y, u, z1``. What is drawn and how:
docs/OFFLINE.md, "Reports and figures".
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["PaperFigure", "case_figures", "law_comparison_figure", "save_figure",
           "paper_figures", "law_comparison", "zoom_limits", "markdown", "FIGURES", "FORMATS",
           "TOP", "ZOOM_WINDOW_S"]

Run = Mapping[str, np.ndarray]

#: file formats of every figure
FORMATS = ("png", "svg")
#: the run drawn on top of the others where runs overlay (the paper's law)
TOP = "AAPPC"
#: the zoom panels' window: the last seconds of the run (the metrics' steady-state window)
ZOOM_WINDOW_S = 10.0
ZOOM_MARGIN = 0.08  # fraction of the largest peak added above and below
DPI = 150
Z_OTHERS, Z_TOP = 2.0, 3.0

#: (suffix, caption) of the seven figures of one case, in the paper's order; {main} is the run
#: shown, {runs} the runs overlaid, {window} the zoom window
FIGURES = (
    ("tracking", "tracking performance of {main}: reference r and output y."),
    ("z1", "tracking error z₁ of {runs} with the prescribed bound ±Φ₁ of {main} (top); "
           "bottom: the steady-state window {window}, scaled to its largest |z₁|."),
    ("theta1-3", "estimates θ₁, θ₂, θ₃ of {main} and the true values a₁, a₂, a₃."),
    ("theta4-6", "estimates θ₄, θ₅, θ₆ of {main} and the true values −f/m, C_t, −D₂ "
                 "(the law's sign convention, Eqs. 10-11)."),
    ("z2", "control error z₂ of {main} with the prescribed bound ±Φ₂."),
    ("z3", "control error z₃ of {main} with the prescribed bound ±Φ₃."),
    ("input", "control input u of {main}."),
)
_THETA_LABELS = (r"$\theta_1 \to a_1$ [N s/m]", r"$\theta_2 \to a_2$ [N]",
                 r"$\theta_3 \to a_3$ [N]", r"$\theta_4 \to -f/m$ [m/s$^2$]",
                 r"$\theta_5 \to C_t$ [m$^5$/(N s)]", r"$\theta_6 \to -D_2$ [m/s$^3$]")
_STYLES = ("-", "--", ":", "-.")
_Z1 = r"$z_1$ [$\mathrm{\mu}$m]"
_TIME = "time [s]"


@dataclass
class PaperFigure:
    """One figure: its number, file stem, caption (markdown), the open matplotlib figure
    (``None`` once saved) and the files written."""

    number: int
    name: str
    caption: str
    figure: Optional[plt.Figure] = None
    files: list = field(default_factory=list)

    @property
    def png(self) -> Optional[Path]:
        return next((p for p in self.files if p.suffix == ".png"), None)


# ------------------------------------------------------------------------------- helpers
def _new(rows: int, height: float = 2.4, sharex: bool = True):
    fig, axes = plt.subplots(rows, 1, figsize=(8, 0.7 + height * rows), sharex=sharex,
                             squeeze=False, layout="constrained")
    return fig, list(axes[:, 0])


def _legend(fig, ax) -> None:
    """One legend for the figure, above every axes (constrained layout keeps it clear)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside upper center", ncol=min(len(handles), 4),
                   fontsize=8, frameon=False)


def _bounds(ax, run: Run, name: str, scale: float, label: str) -> None:
    if name not in run:
        return
    ax.plot(run["t"], scale * run[name], "k--", lw=0.8, label=label, zorder=1.5)
    ax.plot(run["t"], -scale * run[name], "k--", lw=0.8, zorder=1.5)


def _from(t, t0: float) -> np.ndarray:
    """Mask of the samples at or after ``t0`` (the metrics' rounding tolerance)."""
    return np.asarray(t, float) >= t0 - 1e-12


def _overlay(ax, runs: Mapping[str, Run], key: str, scale: float, top: Optional[str],
             label: str = "{label}", t0: Optional[float] = None) -> None:
    """Draw ``key`` of every run (from ``t0`` on) in the runs' order (the legend's), each in
    its colour and style (index in ``runs``); ``top`` gets the highest zorder, so it is drawn
    last, over the others."""
    for j, (lab, run) in enumerate(runs.items()):
        t, y = run["t"], run[key]
        if t0 is not None:
            keep = _from(t, t0)
            t, y = t[keep], y[keep]
        ax.plot(t, scale * y, _STYLES[j % 4], color=f"C{j}", lw=0.9,
                label=label.format(label=lab), zorder=Z_TOP if lab == top else Z_OTHERS)


def zoom_limits(runs: Mapping[str, Run], key: str = "z1", scale: float = 1e6,
                window: float = ZOOM_WINDOW_S, margin: float = ZOOM_MARGIN):
    """``((t0, t1), (lo, hi))`` of a zoom panel: the last ``window`` seconds of the longest run
    (``t1`` = its duration, last sample + one period; ``t0 = t1 - window``, as the metrics'
    window, or its first sample), and a symmetric range over the largest finite
    ``|scale * key|`` of every run in it, widened by ``margin``; ``None`` when no run has a
    sample in the window (``(lo, hi)`` is ``None`` when every value there is zero)."""
    timed = [np.asarray(r["t"], float) for r in runs.values() if len(r["t"])]
    if not timed:
        return None
    last = max(timed, key=lambda t: t[-1])
    t1 = float(last[-1]) + (float(last[-1] - last[-2]) if last.size > 1 else 0.0)  # duration
    t0 = max(min(float(t[0]) for t in timed), t1 - window)
    peaks = []
    for r in runs.values():
        v = np.abs(scale * np.asarray(r[key], float)[_from(r["t"], t0)])
        v = v[np.isfinite(v)]
        if v.size:
            peaks.append(float(v.max()))
    if not peaks:
        return None
    half = max(peaks) * (1.0 + margin)
    return (t0, t1), ((-half, half) if half > 0 else None)


def _zoom(ax, runs: Mapping[str, Run], top: Optional[str]) -> str:
    """The z1 zoom panel; returns the window as caption text."""
    limits = zoom_limits(runs)
    if limits is None:
        return "(empty)"
    (t0, t1), ylim = limits
    _overlay(ax, runs, "z1", 1e6, top, t0=t0)
    ax.set_xlim(t0, t1)
    if ylim:
        ax.set_ylim(*ylim)
    shown = f"[{t0:.4g}, {t1:.4g}]"
    ax.set_title(rf"zoom: steady-state window $t \in {shown}$ s", fontsize=8)
    ax.set_ylabel(_Z1)
    ax.set_xlabel(_TIME)
    return f"t ∈ {shown} s"


def _enumerate(labels: Sequence[str]) -> str:
    return " and ".join(labels) if len(labels) < 3 else f"{', '.join(labels[:-1])} and {labels[-1]}"


def _caption(number: int, case: str, text: str) -> str:
    return f"Fig. {number}. {case}: {text}"


# ------------------------------------------------------------------------------- one case
def _tracking(m: Run, main: str):
    fig, (ax,) = _new(1, 2.8)
    ax.plot(m["t"], 1e3 * m["r"], "k-", lw=1.2, label="reference $r$")
    ax.plot(m["t"], 1e3 * m["y"], "r--", lw=1.0, label=f"output $y$ ({main})")
    ax.set_ylabel("position [mm]")
    ax.set_xlabel(_TIME)
    _legend(fig, ax)
    return fig, {}


def _z1(runs: Mapping[str, Run], main: str, top: Optional[str]):
    fig, (ax, zoom) = _new(2, 2.6, sharex=False)
    _overlay(ax, runs, "z1", 1e6, top, label="$z_1$ {label}")
    _bounds(ax, runs[main], "Phi1", 1e6, rf"$\pm\Phi_1$ ({main})")
    ax.set_ylabel(_Z1)
    ax.set_xlabel(_TIME)
    window = _zoom(zoom, runs, top)
    _legend(fig, ax)
    return fig, {"window": window}


def _thetas(m: Run, idx: Sequence[int]):
    fig, axes = _new(3, 1.9)
    for ax, k in zip(axes, idx):
        ax.plot(m["t"], m[f"theta{k}"], "b-", lw=1.0, label=r"estimate $\theta_i$", zorder=Z_OTHERS)
        if f"true_theta{k}" in m:
            ax.plot(m["t"], m[f"true_theta{k}"], "k:", lw=1.2,
                    label="true value (sign of Eqs. 10-11)", zorder=Z_TOP)
        ax.set_ylabel(_THETA_LABELS[k - 1], fontsize=8)
    axes[-1].set_xlabel(_TIME)
    _legend(fig, axes[0])
    return fig, {}


def _error(m: Run, zi: str, phi: str, unit: str, scale: float):
    fig, (ax,) = _new(1, 2.8)
    i = zi[1]
    ax.plot(m["t"], scale * m[zi], "b-", lw=0.9, label=f"$z_{i}$", zorder=Z_TOP)
    _bounds(ax, m, phi, scale, rf"$\pm\Phi_{i}$")
    ax.set_ylabel(unit)
    ax.set_xlabel(_TIME)
    _legend(fig, ax)
    return fig, {}


def _input(m: Run):
    fig, (ax,) = _new(1, 2.8)
    ax.plot(m["t"], m["u"], "b-", lw=0.9)
    ax.set_ylabel("valve command $u$ [V]")
    ax.set_xlabel(_TIME)
    return fig, {}


def case_figures(runs: Mapping[str, Run], case: str, first_number: int,
                 main: Optional[str] = None, top: Optional[str] = TOP) -> list[PaperFigure]:
    """The figures of one case (up to seven: docs/OFFLINE.md, "Reports and figures"),
    drawn and open.

    Parameters
    ----------
    runs : mapping label -> run
        Every run is drawn in the z1 figure; the others show ``main`` (default: the first run).
    case : str
        Caption prefix, for example ``"Case 1 (step-like)"``.
    first_number : int
        Figure number of the tracking figure (3 for Case 1, 10 for Case 2).
    top : str, optional
        The run drawn on top where runs overlay (default :data:`TOP`, when present).
    """
    labels = list(runs)
    main = main or labels[0]
    m = runs[main]
    slug = case.split("(")[0].strip().lower().replace(" ", "")
    drawn = [(0, _tracking(m, main)), (1, _z1(runs, main, top))]
    for i, idx in ((2, (1, 2, 3)), (3, (4, 5, 6))):
        if all(f"theta{k}" in m for k in idx):
            drawn.append((i, _thetas(m, idx)))
    for i, zi, phi, unit, scale in ((4, "z2", "Phi2", "$z_2$ [mm/s]", 1e3),
                                    (5, "z3", "Phi3", "$z_3$ [m/s$^2$]", 1.0)):
        if zi in m:
            drawn.append((i, _error(m, zi, phi, unit, scale)))
    drawn.append((6, _input(m)))
    out = []
    for i, (fig, extra) in drawn:
        number = first_number + i
        text = FIGURES[i][1].format(main=main, runs=_enumerate(labels), **extra)
        out.append(PaperFigure(number, f"fig{number:02d}_{slug}_{FIGURES[i][0]}",
                               _caption(number, case, text), fig))
    return out


def law_comparison_figure(runs: Mapping[str, Run], case: str, number: int,
                          top: Optional[str] = TOP) -> PaperFigure:
    """Any number of laws on one case: z1 and u over the whole run, and z1 in the steady-state
    window on the scale of its peaks; no bound curves (not every law has them)."""
    fig, (ax, ua, zoom) = _new(3, 2.5, sharex=False)
    ax.sharex(ua)
    _overlay(ax, runs, "z1", 1e6, top)
    ax.set_ylabel(_Z1)
    _overlay(ua, runs, "u", 1.0, top)
    ua.set_ylabel("valve command $u$ [V]")
    ua.set_xlabel(_TIME)
    window = _zoom(zoom, runs, top)
    _legend(fig, ax)
    slug = case.split("(")[0].strip().lower().replace(" ", "")
    text = (f"every control law ({_enumerate(list(runs))}): tracking error z₁ (top) and valve "
            f"command u (middle) over the whole run; bottom: z₁ in the steady-state window "
            f"{window}, scaled to its largest |z₁|. No bound curves (not every law has them).")
    return PaperFigure(number, f"fig{number:02d}_{slug}_laws", _caption(number, case, text), fig)


# ------------------------------------------------------------------------------- files
def save_figure(fig: PaperFigure, out_dir: str | Path, formats: Sequence[str] = FORMATS
                ) -> PaperFigure:
    """Write ``<out_dir>/<name>.<format>`` for every format, close the figure; returns ``fig``
    with its ``files``. The SVG is reproducible (fixed ids, no date)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with matplotlib.rc_context({"svg.hashsalt": fig.name}):
        for fmt in formats:
            path = out / f"{fig.name}.{fmt}"
            metadata = {"Date": None} if fmt in ("svg", "pdf") else None
            fig.figure.savefig(path, dpi=DPI, metadata=metadata)
            fig.files.append(path)
    plt.close(fig.figure)
    fig.figure = None
    return fig


def paper_figures(runs: Mapping[str, Run], out_dir: str | Path, case: str, first_number: int,
                  main: Optional[str] = None, formats: Sequence[str] = FORMATS
                  ) -> list[PaperFigure]:
    """:func:`case_figures`, each saved by :func:`save_figure`."""
    return [save_figure(f, out_dir, formats)
            for f in case_figures(runs, case, first_number, main)]


def law_comparison(runs: Mapping[str, Run], out_dir: str | Path, case: str, number: int,
                   formats: Sequence[str] = FORMATS) -> PaperFigure:
    """:func:`law_comparison_figure`, saved by :func:`save_figure`."""
    return save_figure(law_comparison_figure(runs, case, number), out_dir, formats)


def markdown(figures: Sequence[PaperFigure], prefix: str = "") -> list[str]:
    """Markdown lines: each figure's PNG, its caption under it, links to the other formats;
    ``prefix`` is prepended to the file names (e.g. ``"figures/"``)."""
    lines: list[str] = []
    for f in figures:
        png = f.png
        others = " ".join(f"[{p.suffix[1:].upper()}]({prefix}{p.name})" for p in f.files
                          if p != png)
        if lines:
            lines.append("")
        if png is not None:
            lines += [f"![Fig. {f.number}]({prefix}{png.name})", ""]
        lines.append(f"*{f.caption}*" + (f" ({others})" if others else ""))
    return lines
