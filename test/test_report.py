"""report.py / scripts/report.sh on real MCAP files, without the project's nodes.

The recordings are written the way the recorder writes a lockstep run: the in-process
simulator's samples encoded as contract messages by ``axis_common.codec.RawArray`` (the bytes a
node publishes), batched as the nodes batch them, stamped with the sample time, in the graph's
namespace, with the ``run`` metadata the recorder builds from the run's ``params.yaml``. So
"metrics from a recording equal those of the in-process run" is checked on exactly the data
path the report reads. The run's topics are found by namespace (metadata or detection).
"""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from axis_common.codec import FLOAT64_MULTIARRAY, RawArray  # noqa: E402
from axis_common.contract import (COMMAND, DEFAULT_NAMESPACE, PLANT_STATUS,  # noqa: E402
                                  REFERENCE, STATE)
from axis_runtime import mcap_reader  # noqa: E402
from axis_offline import report
from axis_runtime.mcap_writer import DEFAULT_CHUNK_SIZE, RunWriter  # noqa: E402
from axis_runtime.config import resolve  # noqa: E402
from axis_offline.metrics import METRIC_KEYS  # noqa: E402
from axis_runtime.recording import run_metadata  # noqa: E402
from axis_offline.simulation import simulate, write_outputs  # noqa: E402
from ros_helpers import REPO_ROOT  # noqa: E402

from nodes.contract_publisher import diagnostics_contract, status_row  # noqa: E402

pytestmark = pytest.mark.graph

T = 5e-4
SAMPLES = 2000  # 1 s: the steady window is then the whole run
REPORT_SH = str(REPO_ROOT / "scripts" / "report.sh")


DIAGNOSTICS = diagnostics_contract("aappc")


def write_tables(path: Path, tables: dict, run_meta: dict, namespace: str = DEFAULT_NAMESPACE,
                 batch: int = 10, chunk_size: int = DEFAULT_CHUNK_SIZE) -> None:
    """``{contract: rows}`` as the recorder writes a lockstep run of a graph in ``namespace``:
    reference and diagnostics in batches of ``batch`` rows, graph order, sample-time stamps,
    a final plant status with ``finished = 1``, the ``run`` and ``counts`` metadata."""
    n = next(rows.shape[0] for c, rows in tables.items() if c.name == STATE.name)
    contracts = list(tables) + [PLANT_STATUS]
    with RunWriter(path, chunk_size=chunk_size) as w:
        for c in contracts:
            w.add_topic(c.topic(namespace), FLOAT64_MULTIARRAY)
        w.add_metadata("run", run_meta)
        messages = []  # (sample of the last row, topic, ns, cdr): graph order
        for c, rows in tables.items():
            b = batch if c.name in (REFERENCE.name, DIAGNOSTICS.name) else 1
            for k0 in range(0, rows.shape[0], b):
                block = rows[k0:k0 + b]
                ns = int(round(block[0, 1] * 1e9))
                last = block[0, 0] if c is REFERENCE else block[-1, 0]  # reference runs ahead
                messages.append((last, c.topic(namespace), ns,
                                 RawArray(c, len(block)).encode(block.ravel().tolist())))
        messages.append((n, PLANT_STATUS.topic(namespace), int(round((n - 1) * T * 1e9)),
                         RawArray(PLANT_STATUS).encode(status_row(n - 1, True))))
        for _, topic, ns, cdr in sorted(messages, key=lambda m: m[0]):
            w.write(topic, cdr, ns, ns)
        w.add_metadata("counts", {"lost_total": "0", "stopped_by": "plant finished"})


def write_recording(path: Path, result, params_yaml: Path, batch: int = 10,
                    extra_diag_row=None, chunk_size: int = DEFAULT_CHUNK_SIZE,
                    namespace: str = DEFAULT_NAMESPACE, controller: str = "aappc") -> None:
    """``result`` (SimulationResult of ``controller``) as the recorder would have written its
    lockstep run."""
    n = result.columns["t"].size
    diag = diagnostics_contract(controller)
    cols = dict(result.columns, k=np.arange(n, dtype=float), fault=np.zeros(n),
                compute_time=np.zeros(n), param_revision=np.zeros(n),
                command_applied=np.ones(n))
    tables = {c: np.column_stack([cols[f] for f in c.fields])
              for c in (STATE, REFERENCE, COMMAND, diag)}
    if extra_diag_row is not None:
        tables[diag] = np.vstack([tables[diag], extra_diag_row])
    write_tables(path, tables, run_metadata(str(params_yaml), namespace=namespace), namespace,
                 batch, chunk_size)


def sim_run(tmp: Path, name: str, scenario: str, controller: str, sets=()):
    cfg = resolve("default", None, [f"duration={SAMPLES * T!r}", *sets], scenario, controller)
    result = simulate(cfg, SAMPLES * T)
    write_outputs(result, tmp / name)
    path = tmp / f"{name}.mcap"
    write_recording(path, result, tmp / name / "params.yaml", controller=controller)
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
    svgs = sorted(p.name for p in (tmp_path / "out").glob("fig*.svg"))
    assert [f[:-4] for f in svgs] == [f[:-4] for f in figures]
    assert all((tmp_path / "out" / f).stat().st_size > 0 for f in figures + svgs)
    figure_part = table.split("## Figures", 1)[1]  # every figure with its caption
    for name in figures:
        number = int(name[3:5])
        assert f"![Fig. {number}]({name})" in figure_part
        assert f"*Fig. {number}. Case {1 if number < 10 else 2} (" in figure_part
    assert "recordings:" not in proc.stderr and "figures:" not in proc.stderr  # not a terminal


def test_progress_bar_on_stderr_when_forced_and_stdout_unchanged(runs, tmp_path):
    files = [runs[k][1] for k in (("step", "aappc"), ("step", "aac"))]
    proc = report_sh(*files, "--out", tmp_path / "out", "--progress")
    assert proc.returncode == 0, proc.stderr
    refreshes = proc.stderr.replace("\r", "\n").splitlines()
    assert any(ln.startswith("recordings: 100%") and "2/2 [" in ln for ln in refreshes), proc.stderr
    assert any(ln.startswith("figures: 100%") and "7/7 [" in ln for ln in refreshes), proc.stderr
    lines = proc.stdout.splitlines()
    assert "\r" not in proc.stdout and len(lines) == 3, proc.stdout
    assert lines[0].startswith("aappc/step: ok;") and lines[1].startswith("aac/step: ok;")
    assert lines[2].startswith("report written to ") and "7 figures" in lines[2]


@pytest.mark.unit
def test_columns_are_the_simulators_bit_for_bit(runs):
    result, path = runs[("step", "aac")]
    run = report.load_run(str(path))
    for name in result.columns:  # every column of timeseries.csv, true_theta included
        np.testing.assert_array_equal(run.columns[name], result.columns[name], err_msg=name)


def test_csv_export_has_the_layout_labels(runs, tmp_path):
    result, path = runs[("step", "aappc")]
    # an absolute name and a relative one (in the run's namespace)
    proc = report_sh(path, "--out", tmp_path, "--csv", STATE.topic(), DIAGNOSTICS.name,
                     "--no-figures")
    assert proc.returncode == 0, proc.stderr
    for c, name in ((STATE, "axis_state"), (DIAGNOSTICS, DIAGNOSTICS.name)):
        lines = (tmp_path / f"{name}.csv").read_text().splitlines()
        assert lines[0] == c.label
        assert len(lines) == SAMPLES + 1
        table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
        np.testing.assert_array_equal(table[:, c.index("t")], result.columns["t"])
        name = c.fields[2]
        np.testing.assert_array_equal(table[:, 2], result.columns[name])


@pytest.mark.unit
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
    proc = report_sh(cut, "--out", tmp_path / "out", "--no-figures")
    assert_clean_failure(proc, "truncated", "messages of its complete chunks")
    entry = json.loads((tmp_path / "out" / "metrics.json").read_text())["aappc/step"]
    assert entry["truncated"] is True
    assert entry["status"].startswith("incomplete: ")
    assert 0 < entry["samples"] < SAMPLES
    recovered = mcap_reader.read_arrays(cut)
    assert f"the {recovered.messages} messages" in proc.stderr


# ------------------------------------------------------------------------------- namespaces
def synthetic_tables(samples: int = 400) -> dict:
    """Contract rows of a quiet run without the simulator: z1 = 1 um, u = 0.1 V, chi = 0.1."""
    k = np.arange(samples, dtype=float)
    out = {}
    for c in (STATE, REFERENCE, DIAGNOSTICS):
        rows = np.zeros((samples, c.width))
        rows[:, 0], rows[:, 1] = k, k * T
        for name, value in (("z1", 1e-6), ("u", 0.1), ("chi1", 0.1), ("chi2", 0.1),
                            ("chi3", 0.1), ("y", 0.01)):
            if name in c.fields:
                rows[:, c.index(name)] = value
        out[c] = rows
    return out


@pytest.mark.parametrize("namespace,meta", [("/bench", None), ("", None), ("/bench", "/bench"),
                                            ("/axis", "axis/")])
def test_the_runs_topics_are_found_by_namespace(tmp_path, namespace, meta):
    path = tmp_path / "ns.mcap"
    run_meta = {} if meta is None else {"namespace": meta}
    write_tables(path, synthetic_tables(), run_meta, namespace)
    run = report.load_run(str(path))
    assert run.namespace == namespace
    assert run.columns["k"].tolist() == list(range(400))
    assert run.metrics["status"] == "ok"
    proc = report_sh(path, "--out", tmp_path / "out", "--csv", "state", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    lines = (tmp_path / "out" / "state.csv").read_text().splitlines()
    assert lines[0] == STATE.label and len(lines) == 401
    # --no-figures: the metrics and the table, no figure and no figure section
    assert "0 figures, 1 CSV tables" in proc.stdout, proc.stdout
    assert not list((tmp_path / "out").glob("fig*"))
    assert "## Figures" not in (tmp_path / "out" / "metrics.md").read_text()


def test_two_graphs_need_the_namespace_metadata(tmp_path):
    path = tmp_path / "two.mcap"
    tables = synthetic_tables()
    with RunWriter(path) as w:
        for ns in ("/a", "/b"):
            for c, rows in tables.items():
                w.add_topic(c.topic(ns), FLOAT64_MULTIARRAY)
                for row in rows:
                    w.write(c.topic(ns), RawArray(c).encode(row.tolist()),
                            int(round(row[1] * 1e9)))
        w.add_metadata("run", {"scenario": "step"})
    with pytest.raises(report.ReportError, match=r"several runs in the recording \(/a/state, "
                       r"/b/state\) and no 'namespace'"):
        report.load_run(str(path))
    arrays = mcap_reader.read_arrays(path)
    assert report.run_namespace(arrays, {"namespace": "/b"}) == "/b"
    assert_clean_failure(report_sh(path, "--out", tmp_path / "o"), "several runs")
    empty = tmp_path / "empty.mcap"
    with RunWriter(empty) as w:
        w.add_topic("/axis/other", FLOAT64_MULTIARRAY)
    assert_clean_failure(report_sh(empty, "--out", tmp_path / "o2"),
                         "no Float64MultiArray topic .../state", "/axis/other")



# ------------------------------------------------------------------------------- realtime skips
def skipped_run(tmp_path, mode: str, drop) -> report.RecordedRun:
    """A synthetic run whose diagnostics lack the rows ``drop``: at those samples the state
    is 5 um off the reference and the (dropped) rows would say u = 9 V, chi1 = 2."""
    tables = synthetic_tables()
    state, diag = tables[STATE], tables[DIAGNOSTICS]
    state[:, STATE.index("y")] = 1e-6 * (1.0 + 0.5 * np.sin(state[:, 0] / 7.0))
    diag[:, DIAGNOSTICS.index("u")] = 0.1 + 0.01 * np.cos(diag[:, 0] / 5.0)
    state[drop, STATE.index("y")] = 5e-6
    diag[drop, DIAGNOSTICS.index("u")] = 9.0
    diag[drop, DIAGNOSTICS.index("chi1")] = 2.0
    tables[DIAGNOSTICS] = np.delete(diag, drop, axis=0)
    path = tmp_path / f"{mode}.mcap"
    write_tables(path, tables, {"hydraulic_plant/run_mode": mode, "controller": "aappc"})
    return report.load_run(str(path))


def test_a_realtime_run_with_skipped_states_is_reported_on_every_sample(tmp_path):
    drop = [17, 18, 250]
    run = skipped_run(tmp_path, "realtime", drop)
    m = run.metrics
    assert m["status"] == "ok" and run.samples_not_computed == 3
    assert run.columns["computed"].sum() == 400 - 3
    assert np.isnan(run.columns["u"][drop]).all()
    assert m["max_abs_z1"] == pytest.approx(5e-6)  # y - r of the skipped samples counts
    kept = np.delete(np.arange(400), drop)
    u = 0.1 + 0.01 * np.cos(kept / 5.0)
    assert m["max_abs_u"] == pytest.approx(u.max())
    assert m["max_abs_du_steady"] == pytest.approx(np.abs(np.diff(u)).max())
    assert m["bounds_held"] is True and m["max_abs_chi"][0] == pytest.approx(0.1)
    assert any("3 of 400 samples have no controller row" in w for w in run.warnings)
    proc = report_sh(tmp_path / "realtime.mcap", "--out", tmp_path / "out", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    entry = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert next(iter(entry.values()))["samples_not_computed"] == 3


@pytest.mark.unit
def test_missing_controller_rows_are_incomplete_in_lockstep_or_at_the_end(tmp_path):
    run = skipped_run(tmp_path, "lockstep", [40])
    assert run.metrics["status"] == ("incomplete: 1 of 400 samples have no controller "
                                     "diagnostics row (a lockstep controller answers every "
                                     "state)")
    assert run.metrics["max_abs_z1"] is None
    run = skipped_run(tmp_path, "realtime", list(range(390, 400)))
    assert run.metrics["status"] == ("incomplete: the controller diagnostics end at sample "
                                     "389, the state goes on to 399")
