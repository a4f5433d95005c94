"""In-process closed loop: the same core objects the ROS nodes hold, in one Python loop.

Main entries: :func:`simulate` (one run of a :class:`~axis_runtime.config.RunConfig`),
:func:`loop_run` / :class:`LoopRun` (the compiled loop advanced block by block),
:func:`write_outputs`. The calls per sample are the lockstep graph's, so both give the same
numbers bit for bit (docs/OFFLINE.md, "Offline runs").
"""
from __future__ import annotations

import io
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from hydraulic_plant.delay import CommandDelay
from hydraulic_plant.sensors import new_lag_state
from axis_common.physics import true_theta_rows
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from reference_gen.parameters import REFERENCE
from reference_gen.signals import ReferenceGenerator
from ppc_controller.law import FAULT_SIZE, fault_from_record
from ppc_controller.registry import law_class, make_law
from ppc_controller.valve_compensation import VALVE_COMPENSATION_VECTOR
from ppc_controller.valve_compensation import pack as pack_valve
from ppc_controller.velocity import pack_source
from .closed_loop import (CONTROLLER_FAULT, PLANT_FAULT, ROW_HEAD, closed_loop, lane_layout,
                          new_accumulator, new_ring, steady_start)
from axis_runtime.config import RunConfig
from ppc_controller.law_dispatch import kernel_code
from .metrics import RunningMetrics

__all__ = ["SimulationResult", "simulate", "LoopRun", "loop_run", "csv_columns", "write_outputs", "write_run_files",
           "CsvSink", "NpySink", "result_bytes", "csv_bytes", "npy_bytes", "BLOCK", "RESULT_FILES"]

#: what a run writes into its output directory (one of the two timeseries files)
RESULT_FILES = ("timeseries.npy", "timeseries.csv", "params.yaml", "metrics.json")
#: samples per block of the loop (and per write of a streamed run)
BLOCK = 4000
#: peak bytes per sample and column of an in-memory result (rows, table, columns), the
#: measurement rounded up (docs/PERFORMANCE.md, "Figures behind constants in the code")
_BYTES_PER_VALUE = 50
#: bytes per value in timeseries.csv (%.17g and a separator: 20-25 characters)
_CSV_BYTES_PER_VALUE = 24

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
    """Estimated peak memory [B] of the in-memory result (``keep=True``) of ``samples``."""
    return _BYTES_PER_VALUE * len(csv_columns(controller_type)) * samples


def npy_bytes(controller_type: str, samples: int) -> int:
    """Size [B] of the ``timeseries.npy`` of ``samples`` samples (8 bytes per value)."""
    return 8 * len(csv_columns(controller_type)) * samples + 4096


def csv_bytes(controller_type: str, samples: int) -> int:
    """Estimated size [B] of the ``timeseries.csv`` of ``samples`` samples."""
    return _CSV_BYTES_PER_VALUE * len(csv_columns(controller_type)) * samples


class LoopRun:
    """One run's compiled closed loop (:func:`axis_offline.closed_loop.closed_loop`) with its
    state, advanced block by block: the core objects give the packed vectors and the fault
    messages, the kernels do the arithmetic.

    Parameters
    ----------
    plant, law, reference
        The configured core objects (their vectors and initial states are used).
    delay : int
        Command delay [samples], as the plant node's ``command_delay``.
    duration, steady_window : float
        [s]: the metrics' steady window starts at ``max(0, duration - steady_window)``.
    velocity_values : Mapping, optional
        The controller values holding the velocity source (``velocity_*``, the nominal model)
        and the valve-lag term (``valve_compensation.*``); none: the measured velocity, no
        valve-lag term.
    """

    def __init__(self, plant: HydraulicPlant, law, reference: ReferenceGenerator, delay: int,
                 duration: float, steady_window: float = 10.0,
                 velocity_values: Mapping[str, object] | None = None) -> None:
        self.plant, self.law, self.reference = plant, law, reference
        self.sample_time = plant.sample_time
        self.x = plant.axis_state  # axis_common.physics.AXIS_STATE
        self.lag = new_lag_state(plant.sensor_vector)  # the sensors' lag, before sample 0
        self.ring = new_ring([CommandDelay(delay).samples])[0]
        self.predictor = law.predictor_vector()
        self.velocity = pack_source(velocity_values or {})
        self.valve = (pack_valve(velocity_values) if velocity_values else  # its valve-lag term
                      np.zeros(len(VALVE_COMPENSATION_VECTOR)))
        self.acc = new_accumulator()[0]
        self.diag = np.zeros(len(law.DIAGNOSTICS))
        self.fault_record = np.zeros(FAULT_SIZE)
        self.layout = lane_layout(type(law))
        self.steady_k0 = steady_start(duration, steady_window, self.sample_time)
        self.k = 0
        self.names = ROW_HEAD + tuple(name for name, _ in law.DIAGNOSTICS)

    def advance(self, k_end: int, record: bool = True):
        """Samples ``k .. k_end-1``: ``(rows, fault)``, rows ``(n, len(names))`` of the
        samples whose command was computed, fault a PlantFault, ControllerFault or None."""
        n = k_end - self.k
        rows = np.empty((n if record else 0, len(self.names)))
        chi_index, viol_index = self.layout
        done, status, code, t_fault = closed_loop(
            kernel_code(type(self.law)), self.plant.vector, self.plant.sensor_vector,
            self.reference.vector, self.law.vector, self.law.state_vector, self.x, self.lag,
            self.ring,
            self.predictor, self.velocity, self.valve, self.k, k_end,
            self.sample_time, rows, self.diag, self.fault_record, self.acc, chi_index, viol_index,
            self.steady_k0)
        self.k += done
        fault = None
        if status == PLANT_FAULT:
            fault = self.plant.fault_of(code, t_fault, tuple(self.x), float(rows[done - 1, 8])
                                        if record and done else math.nan)
        elif status == CONTROLLER_FAULT:
            fault = fault_from_record(type(self.law), t_fault, self.fault_record)
        return rows[:done], fault


class CsvSink:
    """``timeseries.csv`` written block by block (same bytes as one ``np.savetxt`` of the
    whole table). Each block is formatted in memory and written unbuffered, so after an
    ``OSError`` (a full disk) nothing is left in a buffer: the file is cut back to the last
    whole block and stays a readable table; ``rows`` says how many."""

    def __init__(self, path: str | Path, names: tuple[str, ...]) -> None:
        self.path, self.names, self.rows = Path(path), names, 0
        self.file = open(self.path, "wb", buffering=0)
        try:
            self._write((",".join(names) + "\n").encode())
        except OSError:
            self.close()
            raise

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:  # an unbuffered write may take part of the bytes
            view = view[self.file.write(view):]

    def __call__(self, columns: dict) -> None:
        table = np.column_stack([columns[c] for c in self.names])
        text = io.StringIO()
        np.savetxt(text, table, delimiter=",", fmt="%.17g")
        good = self.file.tell()
        try:
            self._write(text.getvalue().encode())
        except OSError:
            self.file.truncate(good)
            self.file.seek(good)
            raise
        self.rows += len(table)

    def close(self) -> None:
        try:
            self.file.close()
        except OSError:
            pass


class NpySink:
    """``timeseries.npy`` written block by block: a NumPy structured array, one record per
    sample and one float64 field per column of :func:`csv_columns` (``np.load(path)["y"]``).

    The header is written for ``capacity`` records and rewritten with the number actually
    written when the file is closed (its length is kept: padded with spaces, as the .npy
    format allows), so a run that stops early or meets a full disk leaves a loadable file
    of its whole rows. Writing costs 8 bytes per value and no text formatting, far cheaper than
    a CSV."""

    def __init__(self, path: str | Path, names: tuple[str, ...], capacity: int) -> None:
        self.path, self.names, self.rows = Path(path), names, 0
        self.dtype = np.dtype([(name, "<f8") for name in names])
        self._size = len(self._header(capacity))
        self.file = open(self.path, "wb")
        try:
            self.file.write(self._header(0))
            self.file.flush()
        except OSError:
            self.close()
            raise

    def _header(self, rows: int) -> bytes:
        text = repr({"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
                     "shape": (rows,)})
        size = getattr(self, "_size", None)
        if size is None:  # the length for the capacity: magic (8) + length (2) + text, 64-aligned
            size = -(-(10 + len(text) + 1) // 64) * 64
        body = text.ljust(size - 10 - 1) + "\n"
        return np.lib.format.magic(1, 0) + len(body).to_bytes(2, "little") + body.encode("latin1")

    def __call__(self, columns: dict) -> None:
        n = len(columns[self.names[0]])
        table = np.empty(n, dtype=self.dtype)
        for name in self.names:
            table[name] = columns[name]
        good = self.file.tell()
        try:
            self.file.write(table.tobytes())
            self.file.flush()
        except OSError:
            self.file.truncate(good)
            raise
        self.rows += n

    def close(self) -> None:
        try:
            self.file.seek(0)
            self.file.write(self._header(self.rows))
            self.file.close()
        except (OSError, ValueError):
            pass


def _block_columns(rows: np.ndarray, names: tuple, plant: HydraulicPlant, law) -> dict:
    """Columns (csv order) of a block of :class:`LoopRun` rows, with the plant's true theta."""
    cols = {name: rows[:, i] for i, name in enumerate(names)}
    truth = true_theta_rows(plant.vector, np.ascontiguousarray(cols["t"]),
                            np.ascontiguousarray(cols["y"]))
    for i in range(6):
        cols[f"true_theta{i + 1}"] = truth[:, i]
    return {name: cols[name] for name in csv_columns(law.controller_type)}


def loop_run(config: RunConfig, duration: float, steady_window: float = 10.0) -> LoopRun:
    """The compiled closed loop of ``config`` with its core objects, before its first sample
    (what :func:`simulate` advances)."""
    plant = HydraulicPlant(PLANT_CORE.select(config.plant))
    reference = ReferenceGenerator(REFERENCE.select(config.reference))
    return LoopRun(plant, make_law(config.controller), reference,
                   int(config.plant.get("command_delay", 0)), duration, steady_window,
                   config.controller)


def simulate(config: RunConfig, duration: float, progress=None,
             progress_every: float = 5.0, sink=None, keep: bool = True,
             steady_window: float = 10.0) -> SimulationResult:
    """Run the closed loop of ``config`` for ``duration`` seconds (``round(duration/T)`` samples).

    The loop runs in blocks of :data:`BLOCK` samples (the numbers are the same either way).
    ``sink(columns)`` gets each block's columns (e.g. a :class:`CsvSink`); with ``keep=False``
    the result holds only the steady-state window's samples, so memory does not grow with the
    duration (the metrics are those of every sample, :class:`~axis_offline.metrics
    .RunningMetrics`). ``progress(t_simulated, duration, wall_seconds)`` is called about every
    ``progress_every`` seconds of wall time; the metrics' steady window is the last
    ``steady_window`` seconds."""
    sample_time = config.controller["sample_time"]
    samples = int(round(duration / sample_time))
    loop = loop_run(config, duration, steady_window)
    plant, law = loop.plant, loop.law
    running = RunningMetrics(duration, law.BOUND_RATIOS, steady_window)
    kept: list[dict] = []
    start = last = time.perf_counter()
    k, fault = 0, None
    while k < samples and fault is None:
        rows, fault = loop.advance(min(samples, k + BLOCK))
        k += len(rows)
        block = _block_columns(rows, loop.names, plant, law)
        running.add(block)
        if sink is not None:
            sink(block)
        if keep:
            kept.append(block)
        now = time.perf_counter()
        if progress is not None and now - last >= progress_every and k < samples \
                and fault is None:
            progress(k * sample_time, duration, now - start)
            last = now
    wall = time.perf_counter() - start
    if keep:
        columns = {n: np.concatenate([b[n] for b in kept]) for n in csv_columns(
            law.controller_type)}
    else:
        columns = {n: running.tail_column(n) for n in csv_columns(law.controller_type)
                   if n in running.kept_names}
    status = "ok" if fault is None else str(fault)
    fault_time = None if fault is None else float(fault.time)
    result = SimulationResult(config, duration, columns, status, fault_time, wall)
    result.metrics = running.metrics(status, fault_time)
    return result


def write_outputs(result: SimulationResult, out_dir: str | Path) -> Path:
    """Write ``timeseries.csv``, ``params.yaml`` and ``metrics.json`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sink = CsvSink(out / "timeseries.csv", csv_columns(result.controller_type))
    try:
        if result.columns["t"].size:
            sink(result.columns)
    finally:
        sink.close()
    write_run_files(result, out)
    return out


def write_run_files(result: SimulationResult, out: Path) -> None:
    """``params.yaml`` and ``metrics.json`` of a run (``timeseries.csv`` is written apart)."""
    import yaml

    params = {f"/**/{node}": {"ros__parameters": dict(values)}
              for node, values in result.config.items()}
    (out / "params.yaml").write_text(
        f"# effective parameters ({', '.join(f'{k}={v}' for k, v in result.config.labels.items())})\n"
        + yaml.safe_dump(params, sort_keys=False))
    metrics = dict(result.metrics, **result.config.labels, wall_time=result.wall_time)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
