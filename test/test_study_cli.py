"""scripts/study.sh as a user runs it: real processes, real files, a real two-worker Dask cluster.

* The per-run table is the same bytes in process, on a local two-worker cluster and with
  another chunking (same spec, same seed).
* Its rows equal the single-run simulator's metrics for the same configuration.
* Bad input is one line and status 2 before any run; an unreachable scheduler fails fast.
* Ctrl-C keeps the finished rows, says how to resume, and the resumed study gives the table
  of an uninterrupted one.
"""
import csv
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from axis_offline.simulation import simulate
from axis_offline.study_spec import load_spec
from process_helpers import free_port

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parent.parent
STUDY = str(ROOT / "scripts" / "study.sh")

SPEC = """\
name: tiny
duration: {duration}
steady_window: 0.5
seed: 11
draws: {draws}
corners: 2
controllers:
  aappc: {{controller_type: aappc}}
  pid: {{controller_type: pid}}
scenarios:
  step: {{set: {{scenario: step}}}}
uncertain:
  load_force: {{params: hydraulic_plant/load_force.offset, value: {{uniform: [0.0, 1500.0]}}}}
  load_mass: {{params: hydraulic_plant/load_mass, value: {{uniform: [24.0, 45.0]}}}}
figures: {{success_grid: [load_force, load_mass], bins: 3}}
"""


def _spec(tmp_path, duration=1.0, draws=4, name="spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(SPEC.format(duration=duration, draws=draws))
    return path


def _study(*args, timeout=600):
    return subprocess.run([STUDY, "--no-progress", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def _errors(proc) -> list[str]:
    return [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("env.sh:")]


def test_same_table_in_process_on_a_cluster_and_chunked(tmp_path):
    spec = _spec(tmp_path)
    first = _study("--spec", spec, "--out", tmp_path / "a")
    assert first.returncode == 0, first.stderr
    clustered = _study("--spec", spec, "--out", tmp_path / "b", "--workers", 2, "--chunk", 3,
                       "--no-figures")
    assert clustered.returncode == 0, clustered.stderr
    chunked = _study("--spec", spec, "--out", tmp_path / "c", "--chunk", 1, "--threads", 1,
                     "--no-figures")
    assert chunked.returncode == 0, chunked.stderr
    table = (tmp_path / "a" / "runs.csv").read_bytes()
    assert table == (tmp_path / "b" / "runs.csv").read_bytes()
    assert table == (tmp_path / "c" / "runs.csv").read_bytes()
    rows = list(csv.DictReader((tmp_path / "a" / "runs.csv").open()))
    assert len(rows) == len(load_spec(spec).runs()) == 14
    summary = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert summary["runs"] == 14 and summary["worst_cases"]
    assert (tmp_path / "a" / "REPORT.md").read_text().count("scripts/simulate.sh") >= 1
    figures = list((tmp_path / "a" / "figures").iterdir())
    assert any(f.suffix == ".png" for f in figures) and any(f.suffix == ".svg" for f in figures)
    # --no-figures: the same table and page, no figure, and the page's command says so
    assert not (tmp_path / "b" / "figures").exists()
    page = (tmp_path / "b" / "REPORT.md").read_text()
    assert "None drawn (`--no-figures`)" in page and "![" not in page
    assert "--no-figures" in page.split("```sh", 1)[1].split("```", 1)[0]


def test_rows_equal_the_single_run_simulator(tmp_path):
    spec_path = _spec(tmp_path, draws=2)
    proc = _study("--spec", spec_path, "--out", tmp_path / "o", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    spec = load_spec(spec_path)
    rows = list(csv.DictReader((tmp_path / "o" / "runs.csv").open()))
    runs = spec.runs()
    assert len(rows) == len(runs) > 0
    for run, row in zip(runs, rows):
        single = simulate(run.config(spec.preset), spec.duration, steady_window=spec.steady_window)
        assert (row["status"] == "ok") == single.ok, (row["status"], single.status)
        if single.ok:
            assert float(row["M_e"]) == single.metrics["max_abs_z1"]
            assert float(row["max_abs_u"]) == single.metrics["max_abs_u"]
            assert float(row["rms"]) == pytest.approx(single.metrics["rms_z1"], rel=1e-12)
        else:
            assert float(row["fault_time"]) == single.fault_time


@pytest.mark.parametrize("mutate, words", [
    (lambda s: s.replace("load_mass, value", "load_masss, value"), ["load_masss"]),
    (lambda s: s.replace("draws: 4", "draws: 0"), ["draws"]),
    (lambda s: s.replace("[24.0, 45.0]", "[-5.0, 45.0]"), ["load_mass", "-5"]),
    (lambda s: s.replace("name: tiny", "name: tiny\n  bad: [1"), ["YAML"]),
    (lambda s: s.replace("controller_type: pid", "controller_type: lqr"), ["lqr"]),
])
def test_bad_specs_fail_in_one_line_before_any_run(tmp_path, mutate, words):
    path = tmp_path / "bad.yaml"
    path.write_text(mutate(SPEC.format(duration=1.0, draws=4)))
    proc = _study("--spec", path, "--out", tmp_path / "o")
    lines = _errors(proc)
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and lines[0].startswith("study.sh: error:")
    for word in words:
        assert word in lines[0], lines[0]
    assert not (tmp_path / "o" / "runs.jsonl").exists()


def test_bad_flags_and_an_unreachable_scheduler(tmp_path):
    spec = _spec(tmp_path)
    proc = _study("--spec", spec, "--out", tmp_path / "o", "--chunk", 0)
    assert proc.returncode == 2 and "--chunk" in _errors(proc)[0]
    start = time.monotonic()
    proc = _study("--spec", spec, "--out", tmp_path / "s", "--scheduler",
                  f"tcp://127.0.0.1:{free_port()}")
    lines = _errors(proc)
    assert proc.returncode == 2 and len(lines) == 1 and "scheduler" in lines[0], proc.stderr
    assert time.monotonic() - start < 30
    done = _study("--spec", spec, "--out", tmp_path / "d", "--no-figures")
    assert done.returncode == 0
    again = _study("--spec", spec, "--out", tmp_path / "d", "--no-figures")
    assert again.returncode == 2 and "--resume" in _errors(again)[0]


def test_ctrl_c_keeps_the_rows_and_resume_gives_the_uninterrupted_table(tmp_path):
    spec = _spec(tmp_path, duration=4.0, draws=20)
    out = tmp_path / "i"
    proc = subprocess.Popen([STUDY, "--no-progress", "--spec", str(spec), "--out", str(out),
                             "--chunk", "2", "--threads", "1", "--no-figures"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / "runs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
            not journal.exists() or len(journal.read_text().splitlines()) < 4):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "resume with" in err and "--resume" in err and "Traceback" not in err
    kept = len(journal.read_text().splitlines()) - 1
    assert 3 <= kept < 2 * 23
    resumed = _study("--spec", spec, "--out", out, "--resume", "--no-figures")
    assert resumed.returncode == 0, resumed.stderr
    whole = _study("--spec", spec, "--out", tmp_path / "w", "--no-figures")
    assert whole.returncode == 0
    assert (out / "runs.csv").read_bytes() == (tmp_path / "w" / "runs.csv").read_bytes()


def test_report_page_links_its_figures(tmp_path):
    spec = _spec(tmp_path, draws=2)
    page = tmp_path / "docs" / "ROBUST.md"
    proc = _study("--spec", spec, "--out", tmp_path / "o", "--report", page)
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    assert "scripts/study.sh --spec" in text and "--report" in text
    links = [ln.split("](")[1].split(")")[0] for ln in text.splitlines() if "](" in ln]
    assert links and all((page.parent / link).exists() for link in links)
