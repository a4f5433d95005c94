"""In-process closed loop: the same core objects the ROS nodes hold, in one Python loop.

Sample ``k`` (``t_k = k T``): the reference core gives ``r, r', r''`` at ``t_k``; the control
law maps the plant state of sample ``k`` and that reference to ``u_k``; the plant integrates
from ``t_k`` to ``t_{k+1}`` holding ``u_k``. The lockstep node graph performs exactly these
calls in this order, so both give the same numbers bit for bit.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydraulic_plant.model import HydraulicPlant, PlantFault
from hydraulic_plant.parameters import PLANT_CORE
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator
from ppc_controller.law import ControlLaw, ControllerFault
from ppc_controller.registry import law_class, make_law
from .config import RunConfig
from .metrics import bound_ratio_matrix, compute_metrics

__all__ = ["SimulationResult", "simulate", "csv_columns", "write_outputs", "result_bytes",
           "MEMORY_BUDGET", "RESULT_FILES"]

#: what a run writes into its output directory
RESULT_FILES = ("timeseries.csv", "params.yaml", "metrics.json")
#: peak memory allowed for a run's in-memory result (the whole time series is held until it is
#: written; streaming it to disk is the batch engine's later work)
MEMORY_BUDGET = 2 << 30
#: measured peak per sample and column (rows as tuples, the table, the CSV): 49 B, AAPPC
_BYTES_PER_VALUE = 50

_STATE = ("y", "v", "P1", "P2")
_REF = ("r", "r_dot", "r_ddot")
_TRUTH = tuple(f"true_theta{i}" for i in range(1, 7))


def csv_columns(controller_type: str) -> tuple[str, ...]:
    """Column order of the in-process result table and of ``timeseries.csv`` for a law:
    ``t, r, r_dot, r_ddot, y, v, P1, P2``, the law's ``DIAGNOSTICS`` fields, then the plant's
    ``true_theta1..6`` (Eq. 10/11 signs)."""
    law = law_class(controller_type)
    return ("t",) + _REF + _STATE + tuple(name for name, _ in law.DIAGNOSTICS) + _TRUTH


@dataclass
class SimulationResult:
    """Outcome of :func:`simulate`.

    ``columns`` maps every name of :func:`csv_columns` (of the run's ``controller_type``) to
    an array of one value per sample that was completed (a faulted run keeps what it had).
    """

    config: RunConfig
    duration: float
    columns: dict[str, np.ndarray]
    status: str = "ok"
    fault_time: float | None = None
    wall_time: float = 0.0
    metrics: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def controller_type(self) -> str:
        return str(self.config.controller["controller_type"])

    @property
    def bound_ratios(self) -> tuple[str, ...]:
        """The law's z_i/Phi_i columns (``()`` for a law without prescribed bounds)."""
        return tuple(law_class(self.controller_type).BOUND_RATIOS)


def result_bytes(controller_type: str, samples: int) -> int:
    """Estimated peak memory [B] of the in-memory result of ``samples`` samples."""
    return _BYTES_PER_VALUE * len(csv_columns(controller_type)) * samples


def run_loop(plant: HydraulicPlant, law: ControlLaw, reference: ReferenceGenerator,
             samples: int, sample_time: float, first: int = 0, rows: list | None = None):
    """The bare closed loop over samples ``first .. samples-1``. Returns (rows, fault) with one
    tuple per completed sample (appended to ``rows`` if given).

    Per sample exactly the node graph's calls: ``law.compute(t, y, v, p1, p2, r, r_dot,
    r_ddot)`` with ``t = k T``, then ``plant.step(u)``.
    """
    rows = [] if rows is None else rows
    append = rows.append
    evaluate, compute, step = reference.evaluate, law.compute, plant.step
    fault = None
    try:
        for k in range(first, samples):
            t = k * sample_time
            y, v, p1, p2 = plant.state
            r, r_dot, r_ddot = evaluate(t)
            u = compute(t, y, v, p1, p2, r, r_dot, r_ddot)
            append((t, r, r_dot, r_ddot, y, v, p1, p2) + law.diagnostics)
            step(u)
    except (PlantFault, ControllerFault) as exc:
        fault = exc
    return rows, fault


def simulate(config: RunConfig, duration: float, progress=None,
             progress_every: float = 5.0) -> SimulationResult:
    """Run the closed loop of ``config`` for ``duration`` seconds (``round(duration/T)`` samples).

    ``progress(t_simulated, duration, wall_seconds)`` is called about every ``progress_every``
    seconds of wall time (between blocks of samples; the numbers are the same either way)."""
    sample_time = config.controller["sample_time"]
    samples = int(round(duration / sample_time))
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    law = make_law(config.controller)
    reference = ReferenceGenerator(REFERENCE.select(config.reference))
    start = time.perf_counter()
    if progress is None:
        rows, fault = run_loop(plant, law, reference, samples, sample_time)
    else:
        rows, fault, k, last = [], None, 0, start
        while k < samples and fault is None:
            end = min(samples, k + 4000)
            rows, fault = run_loop(plant, law, reference, end, sample_time, k, rows)
            k, now = end, time.perf_counter()
            if now - last >= progress_every and k < samples and fault is None:
                progress(k * sample_time, duration, now - start)
                last = now
    wall = time.perf_counter() - start
    names = ("t",) + _REF + _STATE + tuple(name for name, _ in law.DIAGNOSTICS)
    table = np.array(rows, dtype=float).reshape(-1, len(names))
    cols = {name: table[:, i] for i, name in enumerate(names)}
    truth = np.array([plant.true_theta(t, y) for t, y in zip(cols["t"], cols["y"])],
                     dtype=float).reshape(-1, 6)
    for i in range(6):
        cols[f"true_theta{i + 1}"] = truth[:, i]
    columns = {name: cols[name] for name in csv_columns(law.controller_type)}
    status = "ok" if fault is None else str(fault)
    fault_time = None if fault is None else float(fault.time)
    result = SimulationResult(config, duration, columns, status, fault_time, wall)
    chi = bound_ratio_matrix(cols, law.BOUND_RATIOS)
    result.metrics = compute_metrics(cols["t"], cols["z1"], cols["u"], chi, duration, status, fault_time)
    return result


def write_outputs(result: SimulationResult, out_dir: str | Path) -> Path:
    """Write ``timeseries.csv``, ``params.yaml`` and ``metrics.json`` into ``out_dir``."""
    import yaml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = csv_columns(result.controller_type)
    table = np.column_stack([result.columns[c] for c in names]) if result.columns["t"].size \
        else np.zeros((0, len(names)))
    np.savetxt(out / "timeseries.csv", table, delimiter=",", header=",".join(names),
               comments="", fmt="%.17g")
    params = {f"/**/{node}": {"ros__parameters": dict(values)}
              for node, values in result.config.items()}
    (out / "params.yaml").write_text(
        f"# effective parameters ({', '.join(f'{k}={v}' for k, v in result.config.labels.items())})\n"
        + yaml.safe_dump(params, sort_keys=False))
    metrics = dict(result.metrics, **result.config.labels, wall_time=result.wall_time)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return out
