"""The figures as a reader of the paper needs them, checked on the matplotlib objects and files.

Synthetic runs (no simulation): 12 s at 1 ms, so the zoom window is [2, 12] s; AAC has the
largest peak of that window early in it (t = 2.5 s, before a quarter of the run), both runs
have a larger transient before the window. Checked: the legends lie outside every axes, AAPPC
is above the other runs wherever runs overlay, the zoom panel shows the window and every peak
in it (computed here from the data), symbols are mathtext, the caption is not in the image,
and every figure is written as a non-empty PNG and SVG; the shipped figures are the ones the
docs reference.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.lines import Line2D  # noqa: E402

from axis_offline import figures  # noqa: E402
from ros_helpers import REPO_ROOT  # noqa: E402

pytestmark = pytest.mark.unit

T, DURATION = 1e-3, 12.0
WINDOW = (DURATION - figures.ZOOM_WINDOW_S, DURATION)


def _run(peak_in_window: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(DURATION / T))) * T
    z1 = 0.2e-6 * np.sin(2 * np.pi * t) + 0.02e-6 * rng.standard_normal(t.size)
    z1[(t > 0.1) & (t < 0.12)] = 30e-6  # start-up transient, before the zoom window
    z1[np.argmin(np.abs(t - 2.5))] = -peak_in_window  # early in the window
    phi = 100e-6 + 50e-6 * np.exp(-t)
    run = {"t": t, "r": 0.01 * np.sin(t), "y": 0.01 * np.sin(t) - z1, "u": 0.1 * np.cos(t),
           "z1": z1, "Phi1": phi, "z2": 10 * z1, "Phi2": 10 * phi, "z3": 1e4 * z1,
           "Phi3": 1e4 * phi}
    for k in range(1, 7):
        run[f"theta{k}"] = np.full(t.size, float(k))
        run[f"true_theta{k}"] = np.full(t.size, k + 0.5)
    return run


RUNS = {"AAPPC": _run(1.5e-6, 1), "AAC": _run(4.25e-6, 2)}  # AAPPC first, as reproduce.sh


@pytest.fixture(scope="module")
def case():
    drawn = figures.case_figures(RUNS, "Case 1 (step-like)", 3, main="AAPPC")
    for f in drawn:
        f.figure.canvas.draw()
    yield {f.name.split("_", 2)[2]: f for f in drawn}
    for f in drawn:
        matplotlib.pyplot.close(f.figure)


@pytest.fixture(scope="module")
def laws():
    runs = {"AAPPC": RUNS["AAPPC"], "AAC": RUNS["AAC"], "PID": _run(3.0e-6, 3)}
    f = figures.law_comparison_figure(runs, "Case 1 (step-like)", 17)
    f.figure.canvas.draw()
    yield f
    matplotlib.pyplot.close(f.figure)


def _all(case, laws):
    return list(case.values()) + [laws]


def _data_lines(ax) -> list[Line2D]:
    """The runs' curves (bound curves and unlabelled helpers left out)."""
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith(("_", r"$\pm"))]


def _zoom_axes(f):
    return next(ax for ax in f.figure.axes if "zoom" in ax.get_title())


def test_the_seven_figures_of_a_case_are_drawn(case):
    assert sorted(case) == sorted(s for s, _ in figures.FIGURES)
    assert [f.number for f in sorted(case.values(), key=lambda f: f.number)] == list(range(3, 10))


def test_legends_lie_outside_every_axes(case, laws):
    for f in _all(case, laws):
        renderer = f.figure.canvas.get_renderer()
        legends = list(f.figure.legends) + [ax.get_legend() for ax in f.figure.axes
                                            if ax.get_legend() is not None]
        for legend in legends:
            box = legend.get_window_extent(renderer)
            for ax in f.figure.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), (f.name, ax.get_ylabel())


def test_aappc_is_on_top_wherever_runs_overlay(case, laws):
    checked = 0
    for f in (case["z1"], laws):
        for ax in f.figure.axes:
            lines = _data_lines(ax)
            top = [ln for ln in lines if "AAPPC" in ln.get_label()]
            others = [ln for ln in lines if "AAPPC" not in ln.get_label()]
            assert len(top) == 1 and others, (f.name, [ln.get_label() for ln in lines])
            assert top[0].get_zorder() > max(ln.get_zorder() for ln in others), f.name
            checked += 1
    assert checked == 2 + 3  # z1 figure: whole run and zoom; law comparison: z1, u, zoom


@pytest.mark.parametrize("which", ["z1", "laws"])
def test_zoom_shows_the_steady_window_and_every_peak_in_it(case, laws, which):
    f = case["z1"] if which == "z1" else laws
    ax = _zoom_axes(f)
    runs = RUNS if which == "z1" else {**RUNS, "PID": _run(3.0e-6, 3)}
    peak = max(np.abs(1e6 * r["z1"][r["t"] >= WINDOW[0] - 1e-9]).max() for r in runs.values())
    assert peak == pytest.approx(4.25)  # AAC's peak at t = 2.5 s, early in the window
    lo, hi = ax.get_ylim()
    assert lo <= -peak and hi >= peak
    assert hi <= 1.2 * peak  # a zoom: the transient before the window (30 um) is not in scale
    assert ax.get_xlim() == pytest.approx(WINDOW)
    assert "[2, 12]" in ax.get_title() and "[2, 12]" in f.caption


def test_zoom_limits_widen_the_largest_peak_by_the_margin():
    (t0, t1), (lo, hi) = figures.zoom_limits(RUNS)
    assert (t0, t1) == pytest.approx(WINDOW)
    assert hi == -lo == pytest.approx(4.25 * (1 + figures.ZOOM_MARGIN))
    assert figures.zoom_limits({"x": {"t": np.zeros(0), "z1": np.zeros(0)}}) is None


def test_symbols_are_mathtext(case, laws):
    z1 = case["z1"].figure.axes[0]
    assert z1.get_ylabel().startswith("$z_1$") and r"\mu" in z1.get_ylabel()
    legend = [t.get_text() for t in case["z1"].figure.legends[0].get_texts()]
    assert r"$\pm\Phi_1$ (AAPPC)" in legend and "$z_1$ AAC" in legend
    theta = [ax.get_ylabel() for ax in case["theta4-6"].figure.axes]
    assert theta[0] == r"$\theta_4 \to -f/m$ [m/s$^2$]"
    assert all(label.startswith(r"$\theta_") for label in theta)
    for f in _all(case, laws):
        for ax in f.figure.axes:
            label = ax.get_ylabel()
            assert not re.search(r"\bum\b|\+-|theta\d", label), (f.name, label)
            assert "[" in label, (f.name, label)  # every axis names its unit


def test_captions_are_outside_the_image(case, laws):
    for f in _all(case, laws):
        assert f.figure.get_suptitle() == ""
        assert not f.figure.texts
        assert f.caption.startswith(f"Fig. {f.number}. Case 1 (step-like): ")


def test_every_figure_is_written_as_png_and_svg(tmp_path):
    saved = figures.paper_figures(RUNS, tmp_path, "Case 2 (sine-like)", 10, main="AAPPC")
    saved.append(figures.law_comparison(RUNS, tmp_path, "Case 2 (sine-like)", 18))
    assert len(saved) == 8
    for f in saved:
        assert f.figure is None  # closed
        assert [p.suffix for p in f.files] == [".png", ".svg"]
        png, svg = f.files
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert ET.parse(svg).getroot().tag.endswith("svg")
        assert "<dc:date>" not in svg.read_text()  # reproducible
    text = "\n".join(figures.markdown(saved, "figures/"))
    for f in saved:
        assert f"![Fig. {f.number}](figures/{f.name}.png)" in text
        assert f"[SVG](figures/{f.name}.svg)" in text and f.caption in text


def test_docs_reference_the_shipped_figures():
    docs = REPO_ROOT / "docs"
    linked = set()
    for md in docs.glob("*.md"):
        for ref in re.findall(r"\]\((figures/[^)\s]+)\)", md.read_text(encoding="utf-8")):
            assert (docs / ref).is_file(), f"{md.name} links {ref}, which does not exist"
            linked.add(ref[len("figures/"):])
    shipped = {str(p.relative_to(docs / "figures")) for p in (docs / "figures").rglob("*")
               if p.is_file()}
    assert shipped == linked, f"not linked: {sorted(shipped - linked)}"
    pngs = {str(p.with_suffix("")) for p in (docs / "figures").rglob("*.png")}
    assert pngs == {str(p.with_suffix("")) for p in (docs / "figures").rglob("*.svg")}
    studies = ("/envelope/", "/envelope_corners/", "/envelope_realtime/", "/envelope_real/",
               "/envelope_real_realtime/",
               "/sensors/", "/phi1_envelope/")  # study.sh figures
    assert len([p for p in pngs if not any(d in p for d in studies)]) == 16  # Figs. 3-18
    assert len([p for p in pngs if "/envelope/" in p]) == 2  # docs/ROBUSTNESS.md
