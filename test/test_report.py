"""report.py / scripts/report.sh on real MCAP files, without the project's nodes.

The recordings are written the way the recorder writes a lockstep run: the in-process
simulator's samples packed into contract messages (``transport.make_array_message``/``pack``),
serialized by rclpy (``serialize_message``, the bytes a node publishes), batched as the nodes
batch them, stamped with the sample time, with the ``run`` metadata the recorder builds from
the run's ``params.yaml``. So "metrics from a recording equal those of the in-process run" is
checked on exactly the data path the report reads.
"""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.serialization import serialize_message  # noqa: E402

from axis_common.contract import (COMMAND, DIAGNOSTICS, PLANT_STATUS, REFERENCE,  # noqa: E402
                                      STATE)
from axis_common.transport import make_array_message, pack  # noqa: E402
from axis_tools import mcap_io, report  # noqa: E402
from axis_tools.config import resolve  # noqa: E402
from axis_tools.metrics import METRIC_KEYS  # noqa: E402
from axis_tools.recording import run_metadata  # noqa: E402
from axis_tools.simulation import simulate, write_outputs  # noqa: E402
from ros_helpers import REPO_ROOT  # noqa: E402

from nodes.contract_publisher import status_row  # noqa: E402

T = 5e-4
SAMPLES = 2000  # 1 s: the steady window is then the whole run
REPORT_SH = str(REPO_ROOT / "scripts" / "report.sh")


def write_recording(path: Path, result, params_yaml: Path, batch: int = 10,
                    extra_diag_row=None, chunk_size: int = mcap_io.DEFAULT_CHUNK_SIZE) -> None:
    """``result`` (SimulationResult) as the recorder would have written its lockstep run."""
    n = result.columns["t"].size
    cols = dict(result.columns, k=np.arange(n, dtype=float), fault=np.zeros(n),
                compute_time=np.zeros(n), param_revision=np.zeros(n))
    tables = {c.topic: np.column_stack([cols[f] for f in c.fields])
              for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS)}
    if extra_diag_row is not None:
        tables[DIAGNOSTICS.topic] = np.vstack([tables[DIAGNOSTICS.topic], extra_diag_row])
    with mcap_io.RunWriter(path, chunk_size=chunk_size) as w:
        for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS, PLANT_STATUS):
            w.add_topic(c.topic, mcap_io.FLOAT64_MULTIARRAY)
        w.add_metadata("run", run_metadata(str(params_yaml)))
        messages = []  # (sample time of the last row, topic, ns, cdr): graph order
        for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS):
            rows = tables[c.topic]
            b = batch if c in (REFERENCE, DIAGNOSTICS) else 1
            for k0 in range(0, rows.shape[0], b):
                block = rows[k0:k0 + b]
                msg = pack(make_array_message(c, len(block)), block.ravel().tolist())
                ns = int(round(block[0, 1] * 1e9))
                last = block[0, 0] if c is REFERENCE else block[-1, 0]  # reference runs ahead
                messages.append((last, c.topic, ns, serialize_message(msg)))
        msg = pack(make_array_message(PLANT_STATUS), status_row(n - 1, True))
        messages.append((n, PLANT_STATUS.topic, int(round((n - 1) * T * 1e9)),
                         serialize_message(msg)))
        for _, topic, ns, cdr in sorted(messages, key=lambda m: m[0]):
            w.write(topic, cdr, ns, ns)
        w.add_metadata("counts", {"lost_total": "0", "stopped_by": "plant finished"})


def sim_run(tmp: Path, name: str, scenario: str, controller: str, sets=()):
    cfg = resolve("default", None, [f"duration={SAMPLES * T!r}", *sets], scenario, controller)
    result = simulate(cfg, SAMPLES * T)
    write_outputs(result, tmp / name)
    path = tmp / f"{name}.mcap"
    write_recording(path, result, tmp / name / "params.yaml")
    return result, path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report_runs")
    return {(s, c): sim_run(tmp, f"{s}_{c}", s, c)
            for s, c in (("step", "aappc"), ("step", "aac"), ("sine", "aappc"))}


def report_sh(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([REPORT_SH, *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=120)


def assert_clean_failure(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


def test_report_equals_in_process_metrics_and_draws_both_cases(runs, tmp_path):
    files = [runs[k][1] for k in (("step", "aappc"), ("step", "aac"), ("sine", "aappc"))]
    proc = report_sh(*files, "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert set(doc) == {"aappc/step", "aac/step", "aappc/sine"}
    for (scenario, controller), (result, path) in runs.items():
        entry = doc[f"{controller}/{scenario}"]
        sim = json.loads((path.parent / f"{scenario}_{controller}" / "metrics.json").read_text())
        assert {k: entry[k] for k in METRIC_KEYS} == {k: sim[k] for k in METRIC_KEYS}
        assert (entry["scenario"], entry["controller"], entry["preset"]) == (
            scenario, controller, "default")
        assert entry["truncated"] is False and entry["messages_lost"] == 0
    table = (tmp_path / "out" / "metrics.md").read_text()
    for label in doc:
        assert f"| {label} |" in table
    m = doc["aappc/step"]
    assert f"| {m['max_abs_z1'] * 1e6:.3f} |" in table
    figures = sorted(p.name for p in (tmp_path / "out").glob("fig*.png"))
    assert [f[:5] for f in figures] == [f"fig{i:02d}" for i in range(3, 17)]  # Case 1 + Case 2


def test_columns_are_the_simulators_bit_for_bit(runs):
    result, path = runs[("step", "aac")]
    run = report.load_run(str(path))
    for name in result.columns:  # every column of timeseries.csv, true_theta included
        np.testing.assert_array_equal(run.columns[name], result.columns[name], err_msg=name)


def test_csv_export_has_the_layout_labels(runs, tmp_path):
    result, path = runs[("step", "aappc")]
    proc = report_sh(path, "--out", tmp_path, "--csv", STATE.topic, DIAGNOSTICS.topic)
    assert proc.returncode == 0, proc.stderr
    for c in (STATE, DIAGNOSTICS):
        lines = (tmp_path / f"{c.topic.strip('/').replace('/', '_')}.csv").read_text().splitlines()
        assert lines[0] == c.label
        assert len(lines) == SAMPLES + 1
        table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
        np.testing.assert_array_equal(table[:, c.index("t")], result.columns["t"])
        name = c.fields[2]
        np.testing.assert_array_equal(table[:, 2], result.columns[name])


def test_a_controller_fault_is_reported_like_the_simulator(tmp_path):
    sets = ["ppc_controller/phi1_initial=3e-6", "ppc_controller/phi1_final=2e-6"]
    cfg = resolve("default", None, [f"duration={SAMPLES * T!r}", *sets])
    result = simulate(cfg, SAMPLES * T)
    assert not result.ok
    write_outputs(result, tmp_path / "sim")
    n = result.columns["t"].size
    fault_row = np.zeros(DIAGNOSTICS.width)  # the sample the controller refused
    fault_row[:2] = n, n * T
    fault_row[DIAGNOSTICS.index("chi1")] = 1.5
    fault_row[DIAGNOSTICS.index("fault")] = 1.0
    path = tmp_path / "fault.mcap"
    write_recording(path, result, tmp_path / "sim" / "params.yaml", extra_diag_row=fault_row)
    run = report.load_run(str(path))
    assert run.metrics["status"].startswith(f"controller fault at t={result.fault_time:.6f} s "
                                            "(chi_1)")
    keys = [k for k in METRIC_KEYS if k != "status"]
    assert {k: run.metrics[k] for k in keys} == {k: result.metrics[k] for k in keys}


def test_bad_input_exits_2_with_a_message(runs, tmp_path):
    _, good = runs[("step", "aappc")]
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    assert_clean_failure(report_sh(tmp_path / "missing.mcap", "--out", tmp_path / "o1"),
                         "does not exist")
    assert_clean_failure(report_sh(text, "--out", tmp_path / "o2"), "not an MCAP file")
    assert_clean_failure(report_sh(good, "--out", tmp_path / "o3", "--csv", "/axis/nope"),
                         "/axis/nope", "/axis/state")
    assert not (tmp_path / "o3").exists()  # refused before writing anything


def test_truncated_recording_is_reported_as_far_as_readable(runs, tmp_path):
    result, _ = runs[("step", "aappc")]
    full = tmp_path / "full.mcap"
    write_recording(full, result, Path(runs[("step", "aappc")][1]).parent / "step_aappc" /
                    "params.yaml", chunk_size=16 * 1024)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    proc = report_sh(cut, "--out", tmp_path / "out")
    assert_clean_failure(proc, "truncated", "messages of its complete chunks")
    entry = json.loads((tmp_path / "out" / "metrics.json").read_text())["aappc/step"]
    assert entry["truncated"] is True
    assert entry["status"].startswith("incomplete: ")
    assert 0 < entry["samples"] < SAMPLES
    recovered = mcap_io.read_arrays(cut)
    assert f"the {recovered.messages} messages" in proc.stderr
