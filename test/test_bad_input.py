"""Bad input to the user-facing scripts: honest exit codes, one-line errors, no traceback.

Real files and real processes of scripts/simulate.sh, report.sh, play.sh and param.sh. Every
process runs in its own session under an address-space limit and a timeout, so that the
failure modes these tests guard against (a read of /dev/zero, a FIFO that never opens, a run
whose result outgrows memory) end as a failed test, not as a stuck or exhausted machine.
"""
from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy.serialization")
from axis_runtime import mcap_reader  # noqa: E402

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"
MEMORY_LIMIT = 3 << 30  # address space of every process started here


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run(argv, timeout: float = 60, env=None, preexec=_limit, cwd=None):
    """Run ``argv``; a process still running after ``timeout`` s is killed and fails the test."""
    env = dict(os.environ if env is None else env, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([str(a) for a in argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, preexec_fn=preexec,
                            start_new_session=True, cwd=cwd)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"{argv[0]} still running after {timeout} s (killed):\n{out[-2000:]}\n"
                    f"{err[-2000:]}")
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


def script(name: str, *args, **kw):
    return run([SCRIPTS / name, *args], **kw)


def error_lines(proc) -> list[str]:
    """stderr without env.sh's own set-up lines."""
    return [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("env.sh:")]


def assert_one_line_failure(proc, *needles: str, rc: int = 2) -> str:
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text[-3000:]
    assert proc.returncode == rc, (proc.returncode, text[-3000:])
    lines = error_lines(proc)
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def sim(out, *args, **kw):
    return script("simulate.sh", "--duration", "0.05", "--out", out, *args, **kw)


# ------------------------------------------------------------------ 1: --out checked first
def test_out_that_is_a_file_is_refused_before_the_run(tmp_path):
    f = tmp_path / "results.txt"
    f.write_text("keep me\n")
    start = time.monotonic()
    proc = script("simulate.sh", "--duration", "20", "--out", f)
    assert_one_line_failure(proc, str(f), "exists and is not a directory")
    assert proc.stdout == "" and f.read_text() == "keep me\n"
    assert time.monotonic() - start < 15  # a 20 s run takes about a second per 20 s; no run


def test_out_under_a_regular_file_is_refused(tmp_path):
    f = tmp_path / "results.txt"
    f.write_text("x\n")
    assert_one_line_failure(sim(f / "sub" / "run"), "cannot write there", "Not a directory")


def test_out_on_a_read_only_directory_is_refused(tmp_path):
    ro = Path(tempfile.mkdtemp(prefix="bad_input_ro_", dir="/tmp"))
    try:
        os.chmod(ro, 0o755)
        (ro / "locked").mkdir()
        os.chmod(ro / "locked", 0o555)
        out = ro / "locked" / "run"
        try:  # the write probe: root is not stopped by the mode bits
            (ro / "locked" / ".probe").write_text("x")
            (ro / "locked" / ".probe").unlink()
            writable = True
        except PermissionError:
            writable = False
        if not writable:
            proc = sim(out)
        else:  # as root: the same process that simulate.sh execs, as user nobody via setpriv
            # (env.sh itself locks the checkout's log/, which nobody may not write)
            setpriv = shutil.which("setpriv")
            if setpriv is None:
                pytest.skip("running as root (mode bits do not stop it) and no setpriv to "
                            "drop to user nobody")
            proc = run([setpriv, "--reuid=65534", "--regid=65534", "--clear-groups",
                        sys.executable, "-m", "axis_offline.simulate_cli", "--duration", "0.05",
                        "--out", out], cwd="/tmp", env=dict(os.environ, HOME="/tmp"))
            if proc.stderr.startswith(("setpriv:", "Failed to bootstrap")):
                pytest.skip(f"running as root; user nobody cannot run Python: {proc.stderr}")
        assert_one_line_failure(proc, str(out), "cannot write there", "Permission denied")
        assert proc.stdout == ""
    finally:
        os.chmod(ro / "locked", 0o755)
        shutil.rmtree(ro)


# ------------------------------------------------------------------ 2: no silent overwrite
def test_a_directory_holding_a_run_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "run"
    first = sim(out, "--scenario", "step")
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(before) == {"timeseries.npy", "params.yaml", "metrics.json"}
    proc = sim(out, "--scenario", "sine")
    assert_one_line_failure(proc, str(out), "already holds a run", "timeseries.npy", "--overwrite")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    only = tmp_path / "only_metrics"
    only.mkdir()
    (only / "metrics.json").write_text("{}\n")
    assert_one_line_failure(sim(only), "already holds a run (metrics.json)")
    again = sim(out, "--scenario", "sine", "--overwrite")
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "sine"


# ------------------------------------------------------------------ 3: size-checked inputs
def test_parameter_files_are_checked_before_reading(tmp_path):
    fifo = tmp_path / "params.yaml"
    os.mkfifo(fifo)
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(2 << 20)
    for path, needles in (("/dev/zero", ["'/dev/zero'", "not a regular file"]),
                          (fifo, [str(fifo), "not a regular file"]),
                          (big, [str(big), "over the limit", "1 MiB"])):
        proc = sim(tmp_path / "out", "--params", path, timeout=30)
        assert_one_line_failure(proc, *needles)
    assert not (tmp_path / "out").exists()


def test_report_and_play_refuse_non_regular_files(tmp_path, ros_env):
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    for path, kind in (("/dev/zero", "a character device"), (fifo, "a FIFO")):
        proc = script("report.sh", path, "--out", tmp_path / "report", timeout=30)
        assert_one_line_failure(proc, str(path), f"not a regular file ({kind})")
        proc = script("play.sh", path, "--no-clock", timeout=30, env=ros_env)
        assert_one_line_failure(proc, str(path), f"not a regular file ({kind})")
    assert not (tmp_path / "report").exists()


# ------------------------------------------------------------------ 4: node names
def test_param_sh_refuses_an_invalid_node_name(ros_env):
    for verb in ("get", "describe"):
        proc = script("param.sh", verb, "/1bad name", "k1", "--timeout", "1", env=ros_env,
                      timeout=30)
        assert_one_line_failure(proc, "'/1bad name'", "not a valid node name")
    proc = script("param.sh", "set", "/axis/bad-ns/ppc", "k1", "1", "--timeout", "1",
                  env=ros_env, timeout=30)
    assert_one_line_failure(proc, "not a valid node name", "namespace")


# ------------------------------------------------------------------ 5: one corrupt chunk
def _corrupt_one_chunk(src: Path, dst: Path, index: int = 1) -> int:
    """Copy ``src`` with bytes flipped inside the compressed data of its chunk ``index``;
    returns the chunk's byte position."""
    data = bytearray(src.read_bytes())
    pos, chunks = 8, []
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append((pos, ln))
        if op == 0x02:
            break
        pos += 9 + ln
    assert len(chunks) > index + 2, len(chunks)
    pos, ln = chunks[index]
    for i in range(pos + ln - 60, pos + ln - 20):
        data[i] ^= 0x5A
    dst.write_bytes(bytes(data))
    return pos


def test_report_reads_every_intact_chunk_of_a_corrupt_recording(tmp_path):
    from test_report import SAMPLES, sim_run, write_recording
    result, _ = sim_run(tmp_path, "run", "step", "aappc")
    good = tmp_path / "small_chunks.mcap"
    write_recording(good, result, tmp_path / "run" / "params.yaml", chunk_size=16 * 1024)
    bad = tmp_path / "corrupt.mcap"
    pos = _corrupt_one_chunk(good, bad)
    full, part = mcap_reader.read_arrays(good), mcap_reader.read_arrays(bad)
    assert part.corrupt_chunks == 1 and part.lost_messages > 0
    assert part.messages + part.lost_messages == full.messages
    for topic, table in full.items():  # every row of every other chunk comes back
        got = {tuple(r) for r in part[topic].data.tolist()}
        want = [tuple(r) for r in table.data.tolist()]
        assert got <= set(want) and len(want) - len(got) <= part.lost_messages * 10
    proc = script("report.sh", bad, "--out", tmp_path / "report", "--no-figures", timeout=120)
    assert "Traceback" not in proc.stdout + proc.stderr
    assert proc.returncode == 2, proc.stderr
    assert "corrupt chunk" in proc.stderr and f"at byte {pos}" in proc.stderr
    assert f"{part.lost_messages} messages lost" in proc.stderr
    entry = json.loads((tmp_path / "report" / "metrics.json").read_text())["aappc/step"]
    assert entry["corrupt_chunks"] == 1 and entry["status"].startswith("incomplete")
    assert 0 < entry["samples"] < SAMPLES


def test_play_plays_every_intact_chunk_of_a_corrupt_recording(tmp_path, ros_env):
    from test_playback import write_recording
    good = tmp_path / "run.mcap"
    write_recording(good, chunk_size=8 * 1024)
    bad = tmp_path / "corrupt.mcap"
    _corrupt_one_chunk(good, bad)
    part = mcap_reader.read_arrays(bad)
    full = mcap_reader.read_arrays(good)
    assert part.corrupt_chunks == 1 and part.messages + part.lost_messages == full.messages
    proc = script("play.sh", bad, "--rate", "20", "--no-clock", env=ros_env, timeout=120)
    assert "Traceback" not in proc.stdout + proc.stderr
    assert proc.returncode == 2, proc.stderr
    assert "corrupt" in proc.stderr and f"{part.lost_messages} messages lost" in proc.stderr
    played = sum(t.data.shape[0] for t in part.values())
    assert f"published {played} messages" in proc.stdout, proc.stdout


# ------------------------------------------------------------------ 6: long runs
def test_a_timeseries_larger_than_the_free_disk_is_refused_at_once(tmp_path):
    start = time.monotonic()
    proc = script("simulate.sh", "--duration", "1e6", "--out", tmp_path / "out", timeout=30)
    line = assert_one_line_failure(proc, "--duration 1e+06 s", "timeseries.npy", "GB free",
                                   "--no-timeseries")
    assert "would take about" in line
    assert time.monotonic() - start < 25 and not (tmp_path / "out").exists()


def test_a_long_run_prints_progress(tmp_path):
    # progress is by wall time: 80,000 samples take about 0.1 s here, ten intervals
    proc = script("simulate.sh", "--duration", "40", "--progress-every", "0.01",
                  "--out", tmp_path / "out", timeout=120)
    assert proc.returncode == 0, proc.stderr
    progress = [ln for ln in error_lines(proc) if "s simulated" in ln]
    assert progress and all(ln.startswith("simulate.sh: ") for ln in progress), proc.stderr
    assert (tmp_path / "out" / "timeseries.npy").exists()
