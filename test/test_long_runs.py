"""Bounded resources and full disks: long runs stream, a failed write costs only what it must.

* The streamed in-process run (what simulate.sh does) writes the same ``timeseries.csv``
  bytes and the same metrics as the in-memory run of the same configuration; its metrics equal
  :func:`compute_metrics` over every sample.
* ``simulate.sh --duration 1e6 --no-timeseries`` runs at flat memory with progress lines;
  Ctrl-C ends it with one line and status 130.
* A full disk (a file-size limit, ``RLIMIT_FSIZE``, with SIGXFSZ ignored: writes fail with
  EFBIG as they would with ENOSPC): simulate.sh ends with one line and status 2, the CSV holds
  whole rows only; the recorder of a launch.sh run ends with one line (status 1), launch.sh
  names it, and the recording up to the failure is readable.
"""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from axis_runtime.config import resolve
from reliability_table import Case, record_case
from axis_offline.metrics import bound_ratio_matrix, compute_metrics
from axis_offline.simulation import CsvSink, csv_columns, simulate, write_outputs

pytestmark = pytest.mark.faults

REPO = Path(__file__).resolve().parents[1]
SIMULATE = str(REPO / "scripts" / "simulate.sh")
LAUNCH = str(REPO / "scripts" / "launch.sh")


def _rss_kib(pid: int) -> int:
    """Resident memory of ``pid`` and its children (the Python under the script) [KiB]."""
    total = 0
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            if int(entry) == pid or ppid == pid:
                for line in Path(f"/proc/{entry}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1])
        except (OSError, ValueError):
            continue
    return total


def _file_limit(nbytes: int):
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of death by signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return limit


# ------------------------------------------------------------------------------- streaming
@pytest.mark.parametrize("controller", ["aappc", "pid"])
@pytest.mark.unit
def test_streamed_run_equals_the_in_memory_run(tmp_path, controller):
    config = resolve(controller=controller, scenario="step")
    duration = 12.5  # blocks of 4000 samples: 6.25 of them, and a steady window of 10 s
    full = simulate(config, duration)
    write_outputs(full, tmp_path / "memory")
    sink = CsvSink(tmp_path / "streamed.csv", csv_columns(controller))
    streamed = simulate(config, duration, sink=sink, keep=False)
    sink.close()
    assert (tmp_path / "streamed.csv").read_bytes() == \
        (tmp_path / "memory" / "timeseries.csv").read_bytes()
    chi = bound_ratio_matrix(full.columns, full.bound_ratios)
    everything = compute_metrics(full["t"], full["z1"], full["u"], chi, duration)
    assert streamed.metrics == full.metrics == everything
    assert streamed["t"].size == 20000 and streamed["t"][0] == pytest.approx(2.5)


@pytest.mark.unit
def test_a_faulted_streamed_run_keeps_the_metrics_of_its_samples():
    config = resolve(controller="aappc", scenario="step", sets=["ppc_controller/phi1_final=1e-9"])
    full = simulate(config, 3.0)
    streamed = simulate(config, 3.0, keep=False)
    assert not full.ok and streamed.status == full.status
    assert streamed.metrics == full.metrics and streamed.metrics["samples"] == full["t"].size


@pytest.mark.slow
def test_a_long_run_streams_at_flat_memory_and_stops_cleanly_on_ctrl_c(tmp_path):
    proc = subprocess.Popen([SIMULATE, "--duration", "1e6", "--no-timeseries",
                             "--progress-every", "0.5", "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "out").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(4.0)  # past start-up: imports, first blocks
        early = _rss_kib(proc.pid)
        time.sleep(6.0)
        late = _rss_kib(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert early > 0 and late - early < 8 * 1024, (early, late)  # KiB: no growth with time
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("env.sh:")]
    assert sum("s simulated" in ln for ln in lines) >= 3, err
    assert "Traceback" not in out + err and proc.returncode == 130, (proc.returncode, err)
    assert "interrupted" in lines[-1]
    record_case(Case("simulate.sh --duration 1e6 --no-timeseries, then Ctrl-C", "in process",
                     "flat memory with progress lines; Ctrl-C: one line, status 130",
                     f"RSS {early // 1024} MiB -> {late // 1024} MiB over 6 s; status "
                     f"{proc.returncode}", ok=True))


# ------------------------------------------------------------------------------- full disk
@pytest.mark.parametrize("fmt", ["npy", "csv"])
def test_simulate_on_a_full_disk_fails_in_one_line_with_whole_rows_written(tmp_path, fmt):
    proc = subprocess.run([SIMULATE, "--duration", "5", "--format", fmt,
                           "--out", str(tmp_path / "out")],
                          capture_output=True, text=True,
                          preexec_fn=_file_limit((3 if fmt == "csv" else 2) << 20),
                          timeout=300)
    text = proc.stdout + proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("env.sh:")
             and "s simulated" not in ln]
    assert "Traceback" not in text and proc.returncode == 2, text
    assert len(lines) == 1 and "File too large" in lines[0] and "holds those" in lines[0], lines
    rows = int(lines[0].split("holds those ")[1].split()[0])
    if fmt == "csv":
        table = np.loadtxt(tmp_path / "out" / "timeseries.csv", delimiter=",", skiprows=1,
                           ndmin=2)
        assert table.shape == (rows, len(csv_columns("aappc")))
        t = table[:, 0]
    else:
        table = np.load(tmp_path / "out" / "timeseries.npy")
        assert table.shape == (rows,) and table.dtype.names == csv_columns("aappc")
        t = table["t"]
    assert 0 < rows < 10000
    assert np.allclose(np.diff(t), 5e-4)  # whole, consecutive samples
    record_case(Case(f"simulate.sh on a full disk ({fmt})", "in process",
                     "one line naming the error and the rows kept, status 2; the CSV holds "
                     "whole rows", f"status 2; {rows} whole rows readable", ok=True))


def test_recorder_on_a_full_disk_ends_in_one_line_and_keeps_what_it_wrote(tmp_path, ros_env):
    from axis_runtime import mcap_reader

    wrapper = tmp_path / "limit.sh"  # launch.sh's PPC_NODE_WRAPPER: NAME EXECUTABLE ARGS...
    wrapper.write_text("#!/bin/bash\nname=$1; shift\n"
                       "if [ \"$name\" = recorder ]; then trap '' XFSZ; ulimit -f 256; fi\n"
                       "exec \"$@\"\n")
    wrapper.chmod(0o755)
    env = dict(ros_env, PPC_NODE_WRAPPER=str(wrapper))
    env.pop("AXIS_PARENT_PID", None)
    out = tmp_path / "run"
    proc = subprocess.run(["bash", LAUNCH, "--duration", "20", "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=300)
    recorder_log = (out / "recorder.log").read_text()
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "node recorder exited with status 1" in proc.stdout + proc.stderr
    assert "Traceback" not in recorder_log, recorder_log
    fatal = [ln for ln in recorder_log.splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and "File too large" in fatal[0], recorder_log
    states = [m for m in mcap_reader.iter_messages(out / "run")
              if m.topic == "/axis/state"]
    assert len(states) > 100  # 256 KiB of chunks, readable up to the failure
    record_case(Case("recorder on a full disk", "lockstep",
                     "one line (status 1), launch.sh names the recorder; what was written "
                     "stays readable", f"status {proc.returncode}; {len(states)} state messages "
                     f"readable", ok=True))
