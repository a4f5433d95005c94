"""What an identification writes: ``plant.yaml`` (a ROS 2 parameter file: the plant section to
simulate the identified axis, the controller's nominal model), ``identification.json`` and
``.md`` (estimates, 95 % intervals, correlations, the held-out fit, warnings) and the residual
figure. Everything is written to a temporary directory first and moved in at the end, so a
failed run leaves nothing half written.

Main entries: :func:`write_outputs`, :func:`plant_sections`, :func:`summary`. No rclpy.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from .identify_fit import CORRELATION_LIMIT, INTERVAL_SHARE, FitResult
from .identify_model import FIT_PARAMETERS, KNOWN

__all__ = ["write_outputs", "plant_sections", "summary", "OUTPUTS"]

OUTPUTS = ("plant.yaml", "identification.json", "identification.md", "residuals.png")
_BY_NAME = {p.plant: p for p in FIT_PARAMETERS}


def plant_sections(result: FitResult) -> dict[str, dict[str, object]]:
    """``{node: {parameter: value}}`` of the identified axis: every estimate the data
    determine goes to the plant and to the controller parameters that hold the nominal model;
    an undetermined one keeps its nominal value (named in the warnings)."""
    plant, controller = {}, {}
    undetermined = set(result.undetermined)
    for name in result.free:
        value = float(result.plant[name]) if name not in undetermined else None
        if value is None:
            continue
        plant[name] = value
        for target in _BY_NAME[name].controller:
            controller[target] = value
    profile = result.load_profile
    if profile is not None and "load_force.offset" in plant:  # the load's periodic part
        for key in ("amplitude", "angular_frequency", "phase"):
            plant[f"load_force.{key}"] = float(profile[key])
    for name in KNOWN[:-2]:  # the geometry the fit assumed, stated with the estimates
        plant[name] = float(result.plant[name])  # type: ignore[arg-type]
        if name in ("piston_area", "chamber1_volume", "chamber2_volume", "return_pressure",
                    "friction_shape_c1", "friction_shape_c2", "friction_shape_c3"):
            controller[name] = plant[name]
    return {"hydraulic_plant": plant, "ppc_controller": controller}


def _nested(flat: Mapping[str, object]) -> dict:
    out: dict = {}
    for key, value in flat.items():
        node = out
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return out


def _plant_yaml(result: FitResult) -> str:
    lines = [f"# Identified from {result.source} by scripts/identify.sh fit "
             "(docs/IDENTIFICATION.md).",
             "# hydraulic_plant: the identified axis (to simulate it); ppc_controller: its "
             "nominal model.",
             "# Load with: --params-file plant.yaml (launch.sh, simulate.sh, tune.sh --plant)."]
    for w in result.warnings:
        lines.append(f"# not written (nominal kept): {w.split(':', 1)[0]}")
    body = {f"/**/{node}": {"ros__parameters": _nested(values)}
            for node, values in plant_sections(result).items()}
    return "\n".join(lines) + "\n" + yaml.safe_dump(body, sort_keys=False)


def summary(result: FitResult) -> dict:
    """The JSON record of a fit (estimates, standard errors, 95 % intervals, correlations,
    noise levels, validation fit %, warnings, samples)."""
    return {
        "source": result.source,
        "free": list(result.free),
        "estimates": {n: {"value": result.estimate[n], "std": result.std[n],
                          "interval_95": list(result.interval[n]),
                          "symbol": _BY_NAME[n].symbol, "unit": _BY_NAME[n].unit,
                          "determined": n not in result.undetermined,
                          "flagged": n in result.flagged}
                      for n in result.free},
        "correlation": [[float(x) for x in row] for row in np.nan_to_num(result.correlation)],
        "noise": result.noise,
        "validation_fit_percent": result.validation_fit,
        "warnings": result.warnings,
        "load_profile": result.load_profile,
        "samples": result.samples,
        "function_evaluations": result.iterations,
        "cost": result.cost,
        "seconds": result.seconds,
        "thresholds": {"interval_share": INTERVAL_SHARE, "correlation": CORRELATION_LIMIT},
    }


def _markdown(result: FitResult) -> str:
    s = result.samples
    lines = [f"# Identification of {result.source}", "",
             f"Grey-box multiple-shooting fit of {s['train']} samples ({s['segments']} "
             f"segments of {s['segment_samples']}); validated on the held-out {s['validation']} "
             "samples in free simulation (docs/IDENTIFICATION.md).", "",
             "| parameter | symbol | estimate | 95 % interval | unit | |",
             "|---|---|---|---|---|---|"]
    for n in result.free:
        lo, hi = result.interval[n]
        flag = "undetermined" if n in result.undetermined else \
            "correlated" if n in result.flagged else ""
        lines.append(f"| {n} | {_BY_NAME[n].symbol} | {result.estimate[n]:.5g} | "
                     f"[{lo:.5g}, {hi:.5g}] | {_BY_NAME[n].unit} | {flag} |")
    fit = result.validation_fit
    lines += ["", "Validation fit, 100 (1 - NRMSE), free simulation of the held-out part: "
              + ", ".join(f"{c} {fit[c]:.1f} %" for c in ("y", "P1", "P2")), "",
              "Noise levels of the residuals: " + ", ".join(
                  f"{c} {v:.3g} {'m' if c == 'y' else 'Pa'}" for c, v in result.noise.items()),
              "", "Correlations (|r| > 0.5):", ""]
    corr = result.correlation
    pairs = [(result.free[i], result.free[j], corr[i, j]) for i in range(len(result.free))
             for j in range(i + 1, len(result.free)) if abs(corr[i, j]) > 0.5]
    lines += [f"- {a} / {b}: {r:+.3f}" for a, b, r in pairs] or ["- none"]
    profile = result.load_profile
    lines += ["", "Load force: " + (
        f"f_0 plus a periodic part {profile['amplitude']:.4g} N sin({profile['angular_frequency']:.4g} "
        f"rad/s t + {profile['phase']:.3f}), {100 * profile['explained']:.0f} % of the segment "
        "loads' variance" if profile else "f_0 (no periodic part explains 80 % of the segment "
        "loads' variance)")]
    lines += ["", "Warnings:", ""] + ([f"- {w}" for w in result.warnings] or ["- none"])
    lines += ["", "![residuals](residuals.png)", ""]
    return "\n".join(lines)


def _figure(result: FitResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = result.validation
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for row, (c, unit, scale) in enumerate((("y", "mm", 1e3), ("P1", "MPa", 1e-6),
                                            ("P2", "MPa", 1e-6))):
        axes[row, 0].plot(v["t"], v[c] * scale, lw=0.6, label="measured")
        axes[row, 0].plot(v["t"], v[c + "_sim"] * scale, lw=0.6, label="model (free run)")
        axes[row, 0].set_ylabel(f"{c} [{unit}]")
        axes[row, 1].plot(v["t"], (v[c] - v[c + "_sim"]) * scale, lw=0.5)
        axes[row, 1].set_ylabel(f"{c} residual [{unit}]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(f"held-out part: fit y {result.validation_fit['y']:.1f} %, P1 "
                         f"{result.validation_fit['P1']:.1f} %, P2 "
                         f"{result.validation_fit['P2']:.1f} %", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time in the held-out part [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(result: FitResult, out: str | os.PathLike) -> list[Path]:
    """Write :data:`OUTPUTS` into ``out`` (created); returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".identify-", dir=out))
    try:
        (tmp / "plant.yaml").write_text(_plant_yaml(result))
        (tmp / "identification.json").write_text(json.dumps(summary(result), indent=2) + "\n")
        (tmp / "identification.md").write_text(_markdown(result))
        _figure(result, tmp / "residuals.png")
        paths = []
        for name in OUTPUTS:
            os.replace(tmp / name, out / name)
            paths.append(out / name)
        return paths
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
