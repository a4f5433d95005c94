"""The paper's figures (Figs. 3-9 for Case 1, 10-16 for Case 2) from run tables.

A *run* is a mapping of column name -> array with at least ``t, r, y, u, z1``, as produced by
the in-process simulator or decoded from a recording; a law's other diagnostics are drawn when
present: ``theta1..6`` (``true_theta1..6`` optional), ``z2``, ``z3``, and the bounds ``Phi1..3``
around z1..z3. A law without them (the PID baseline) gets the tracking, z1 and input figures
(and z2 when it has one) without bound curves. Several runs overlay in the z1 figure (for
example AAPPC vs AAC). Axes are in SI or in mm / um where the paper's magnitudes need it; every
axis names its unit.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["paper_figures", "law_comparison", "FIGURES"]

Run = Mapping[str, np.ndarray]

#: (suffix, caption) of the seven figures of one case, in the paper's order
FIGURES = (
    ("tracking", "Tracking performance (r and y)"),
    ("z1", "Tracking errors z1 of the compared controllers with +-Phi_1"),
    ("theta1-3", "Estimates theta_1..theta_3"),
    ("theta4-6", "Estimates theta_4..theta_6"),
    ("z2", "Control error z2 with +-Phi_2"),
    ("z3", "Control error z3 with +-Phi_3"),
    ("input", "Control input u"),
)
_THETA_LABELS = ("theta1 = a1 [N s/m]", "theta2 = a2 [N]", "theta3 = a3 [N]",
                 "theta4 -> -f/m [m/s^2]", "theta5 = Ct [m^5/(N s)]", "theta6 -> -D2 [m/s^3]")
_STYLES = ("-", "--", ":", "-.")


def _bounds(ax, run: Run, name: str, scale: float) -> None:
    if name not in run:
        return
    ax.plot(run["t"], scale * run[name], "k--", lw=0.8, label=f"+-{name}")
    ax.plot(run["t"], -scale * run[name], "k--", lw=0.8)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def paper_figures(runs: Mapping[str, Run], out_dir: str | Path, case: str, first_number: int,
                  main: str | None = None) -> list[Path]:
    """Write the figures of one case (up to seven, see the module docstring); returns the PNG
    paths.

    Parameters
    ----------
    runs : mapping label -> run
        Every run is drawn in the z1 figure; the others show ``main`` (default: the first run).
    case : str
        Title prefix, for example ``"Case 1 (step-like)"``.
    first_number : int
        Figure number of the tracking figure (3 for Case 1, 10 for Case 2).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = list(runs)
    main = main or labels[0]
    m = runs[main]
    t = m["t"]
    paths = []
    slug = case.split("(")[0].strip().lower().replace(" ", "")

    def new(i: int, rows: int = 1):
        fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, squeeze=False)
        fig.suptitle(f"Fig. {first_number + i}: {case}: {FIGURES[i][1]} ({main if i != 1 else 'all'})",
                     fontsize=10)
        return fig, axes[:, 0]

    def name(i: int) -> Path:
        return out / f"fig{first_number + i:02d}_{slug}_{FIGURES[i][0]}.png"

    fig, (ax,) = new(0)
    ax.plot(t, 1e3 * m["r"], "k-", lw=1.2, label="reference r")
    ax.plot(t, 1e3 * m["y"], "r--", lw=1.0, label=f"output y ({main})")
    ax.set_ylabel("position [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right")
    paths.append(_save(fig, name(0)))

    fig, (ax, zoom) = new(1, 2)
    for j, (label, run) in enumerate(runs.items()):
        for a in (ax, zoom):
            a.plot(run["t"], 1e6 * run["z1"], _STYLES[j % 4], lw=0.9, label=f"z1 {label}")
    _bounds(ax, m, "Phi1", 1e6)
    ax.set_ylabel("z1 [um]")
    ax.legend(loc="upper right")
    zoom.set_ylabel("z1 [um] (zoom, no bounds)")
    zoom.set_xlabel("time [s]")
    late = np.concatenate([np.abs(r["z1"][r["t"] >= r["t"][-1] / 4]) for r in runs.values()]) if t.size else []
    if len(late):
        zoom.set_ylim(-1.2e6 * late.max(), 1.2e6 * late.max())
    paths.append(_save(fig, name(1)))

    for i, idx in ((2, (1, 2, 3)), (3, (4, 5, 6))):
        if not all(f"theta{k}" in m for k in idx):
            continue
        fig, axes = new(i, 3)
        for ax, k in zip(axes, idx):
            ax.plot(t, m[f"theta{k}"], "b-", lw=1.0, label="estimate")
            if f"true_theta{k}" in m:
                ax.plot(t, m[f"true_theta{k}"], "k:", lw=1.0, label="true value (Eq. 10/11 sign)")
            ax.set_ylabel(_THETA_LABELS[k - 1], fontsize=8)
            ax.legend(loc="upper right", fontsize=7)
        axes[-1].set_xlabel("time [s]")
        paths.append(_save(fig, name(i)))

    for i, zi, phi, unit, scale in ((4, "z2", "Phi2", "z2 [mm/s]", 1e3), (5, "z3", "Phi3", "z3 [m/s^2]", 1.0)):
        if zi not in m:
            continue
        fig, (ax,) = new(i)
        ax.plot(t, scale * m[zi], "b-", lw=0.9, label=zi)
        _bounds(ax, m, phi, scale)
        ax.set_ylabel(unit)
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right")
        paths.append(_save(fig, name(i)))

    fig, (ax,) = new(6)
    ax.plot(t, m["u"], "b-", lw=0.9, label="u")
    ax.set_ylabel("valve command u [V]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right")
    paths.append(_save(fig, name(6)))
    return paths


def law_comparison(runs: Mapping[str, Run], path: str | Path, case: str) -> Path:
    """One figure comparing any number of laws on one case: z1 (whole run, and the last
    three quarters on a common scale) and u, with no bound curves (not every law has them)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax, zoom, ua) = plt.subplots(3, 1, figsize=(8, 9.6), sharex=True)
    fig.suptitle(f"{case}: every control law ({', '.join(runs)})", fontsize=10)
    late = []
    for j, (label, run) in enumerate(runs.items()):
        style = _STYLES[j % 4]
        for a in (ax, zoom):
            a.plot(run["t"], 1e6 * run["z1"], style, lw=0.9, label=f"z1 {label}")
        ua.plot(run["t"], run["u"], style, lw=0.9, label=f"u {label}")
        if run["t"].size:
            late.append(np.abs(run["z1"][run["t"] >= run["t"][-1] / 4]).max())
    ax.set_ylabel("z1 [um]")
    ax.legend(loc="upper right", fontsize=8)
    zoom.set_ylabel("z1 [um] (scaled to the last 3/4)")
    if late:
        zoom.set_ylim(-1.2e6 * max(late), 1.2e6 * max(late))
    ua.set_ylabel("valve command u [V]")
    ua.set_xlabel("time [s]")
    ua.legend(loc="upper right", fontsize=8)
    return _save(fig, path)
