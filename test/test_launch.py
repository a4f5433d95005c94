"""scripts/launch.sh end to end: a short run, a node killed mid-run, bad arguments.

The script is run as a user would (bash, its own environment set-up through scripts/env.sh),
with ``--domain-id`` from the ``ros_domain_id`` fixture and localhost-only discovery.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from process_helpers import wait_text
from ros_helpers import REPO_ROOT

pytest.importorskip("rclpy")

from axis_common.contract import STATE  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from test_nodes_lockstep import unique_rows  # noqa: E402

pytestmark = pytest.mark.graph

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")


def _env() -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    return env


def _run(args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", LAUNCH, *args], env=_env(), capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("args,words", [
    (["--mode", "fast"], ["--mode", "invalid choice: 'fast'"]),
    (["--duration", "-1"], ["--duration", "must be > 0 s"]),
    (["--set", "k1=-5"], ["k1", "out of range"]),
    (["--set", "kk1=5"], ["unknown parameter 'kk1'"]),
    (["--set", "reference_gen/lead_samples=5"], ["lead_samples", "clock_divider"]),
    (["--params", "/nonexistent/run.yaml"], ["/nonexistent/run.yaml", "does not exist"]),
    (["--domain-id", "999"], ["--domain-id", "0..232"]),
    (["--bogus"], ["unrecognized arguments: --bogus"]),
    (["--live", "70000"], ["--live", "TCP port 0..65535"]),
    (["--run-id", "two words"], ["--run-id", "letters, digits"]),
])
def test_bad_arguments_exit_2_before_starting_anything(tmp_path, args, words):
    out = tmp_path / "run"
    result = _run([*args, "--out", str(out)])
    assert result.returncode == 2, (result.stdout, result.stderr)
    for word in words:
        assert word in result.stderr, (word, result.stderr)
    assert not out.exists(), "nothing may be written or started for bad arguments"
    assert "started" not in result.stdout


def test_help_exits_0():
    result = _run(["--help"])
    assert result.returncode == 0 and "--no-record" in result.stdout and "--mode" in result.stdout


def test_short_run_leaves_recording_parameters_and_logs(tmp_path, ros_domain_id):
    out = tmp_path / "run"
    result = _run(["--duration", "1", "--out", str(out), "--domain-id", str(ros_domain_id)])
    assert result.returncode == 0, result.stdout + result.stderr
    for name in ("run/run_0.mcap", "run/metadata.yaml", "params.yaml", "hydraulic_plant.log",
                 "ppc_controller.log", "reference_gen.log", "recorder.log"):
        assert (out / name).is_file(), name
    summary = [line for line in result.stdout.splitlines() if "launch.sh: done:" in line]
    assert summary and "2000 samples in" in summary[0] and "x real time" in summary[0], \
        result.stdout
    arrays = mcap_reader.read_arrays(out / "run")
    assert not arrays.truncated
    assert unique_rows(arrays["/axis/state"].data).shape == (2001, STATE.width)
    meta = mcap_reader.read_metadata(out / "run")["run"]
    assert (meta["scenario"], meta["controller"], meta["preset"]) == ("step", "aappc", "default")
    assert meta["hydraulic_plant/run_mode"] == "lockstep"
    assert "# launch.sh run: scenario=step controller=aappc preset=default mode=lockstep" in \
        (out / "params.yaml").read_text()
    # an existing run directory is refused
    again = _run(["--duration", "1", "--out", str(out)])
    assert again.returncode == 2 and "already holds a run" in again.stderr


class _Reader(threading.Thread):
    def __init__(self, stream) -> None:
        super().__init__(daemon=True)
        self.stream, self.lines = stream, []
        self.start()

    def run(self) -> None:
        for line in self.stream:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                match = re.search(pattern, line)
                if match:
                    return match
            time.sleep(0.05)
        raise AssertionError(f"no '{pattern}' in {self.lines}")


def test_killed_controller_stops_the_rest_and_leaves_a_readable_recording(tmp_path,
                                                                          ros_domain_id):
    out = tmp_path / "run"
    proc = subprocess.Popen(["bash", LAUNCH, "--duration", "60", "--out", str(out),
                             "--domain-id", str(ros_domain_id)], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    reader = _Reader(proc.stdout)
    try:
        pid = int(reader.wait_for(r"started ppc_controller \(pid (\d+)\)", 30.0).group(1))
        plants = {int(m) for m in re.findall(r"started \S+ \(pid (\d+)\)",
                                             "\n".join(reader.lines))}
        wait_text(out / "hydraulic_plant.log", "present: starting", 30.0)
        time.sleep(1.0)  # a second of the run
        os.kill(pid, signal.SIGKILL)
        code = proc.wait(timeout=40.0)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
    reader.join(timeout=5)
    text = "\n".join(reader.lines)
    assert code != 0, text
    assert "ERROR: node ppc_controller was killed by signal KILL" in text, text
    assert "stopping the others" in text
    for other in plants - {pid}:  # every process the script started is gone
        assert not Path(f"/proc/{other}").exists() or \
            "Z" in Path(f"/proc/{other}/stat").read_text().split()[2], other
    arrays = mcap_reader.read_arrays(out / "run")  # finished or truncated: readable
    states = unique_rows(arrays["/axis/state"].data)
    # the plant, stopped while it waited for the dead controller's command, says where: the
    # recording holds the states it published up to there (as many as the machine's load
    # allowed in that second: 467 once on a loaded machine)
    plant_log = (out / "hydraulic_plant.log").read_text()
    stopped = re.search(r"run interrupted: samples=(\d+)", plant_log)
    assert stopped and int(stopped.group(1)) > 0, plant_log
    # up to its last whole log batch (log_batch 50): an interrupted plant's context is down
    # before it could publish the partial one
    assert len(states) > int(stopped.group(1)) - 50, (len(states), stopped.group(0))
    assert (states[:, 0] == range(len(states))).all()


def test_ctrl_c_stops_every_node_and_the_recording_is_finished(tmp_path, ros_domain_id):
    """SIGINT to launch.sh (Ctrl-C): the nodes stop, the recorder last and cleanly; 130."""
    out = tmp_path / "run"
    proc = subprocess.Popen(["bash", LAUNCH, "--duration", "60", "--out", str(out),
                             "--domain-id", str(ros_domain_id)], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    reader = _Reader(proc.stdout)
    try:
        wait_text(out / "hydraulic_plant.log", "present: starting", 30.0)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=40.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5)
    text = "\n".join(reader.lines)
    assert code == 130, text
    assert "INT received: stopping every node (recorder last)" in text
    pids = {int(m) for m in re.findall(r"started \S+ \(pid (\d+)\)", text)}
    assert len(pids) == 4 and not any(Path(f"/proc/{pid}").exists() for pid in pids), text
    arrays = mcap_reader.read_arrays(out / "run")
    assert not arrays.truncated, arrays.problem  # the recorder finished the file
    assert "closed" in (out / "recorder.log").read_text()


def test_a_ctrl_c_while_the_launcher_ends_leaves_its_status(tmp_path, ros_domain_id):
    """SIGINT after the run, while the launcher prints its last lines and ends: its status
    stays the run's (0), never death by the signal (-2: a clean-clone run, when Python's
    finalization had given SIGINT its default action back)."""
    out = tmp_path / "run"
    proc = subprocess.Popen(["bash", LAUNCH, "--duration", "0.5", "--no-record", "--out",
                             str(out), "--domain-id", str(ros_domain_id)], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    lines = []
    try:
        for line in proc.stdout:  # up to its last line, then Ctrl-C until it has ended
            lines.append(line)
            if "parameters: " in line:
                break
        sent = 0
        while proc.poll() is None and sent < 2000:
            proc.send_signal(signal.SIGINT)
            sent += 1
            time.sleep(0.001)
        code = proc.wait(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert sent > 0 and code == 0, (sent, code, "".join(lines) + proc.stdout.read())


def test_live_view_starts_serves_and_ends_with_the_run(tmp_path, ros_domain_id):
    """``--live 0``: the bridge starts first, on a free localhost port, and ends with the run."""
    out = tmp_path / "run"
    result = _run(["--duration", "1", "--out", str(out), "--domain-id", str(ros_domain_id),
                   "--live", "0"], timeout_s=120)
    assert result.returncode == 0, result.stdout + result.stderr
    url = [ln for ln in result.stdout.splitlines() if "live view on ws://127.0.0.1:" in ln]
    assert url and "open it in Foxglove" in url[0], result.stdout
    started = [ln.split("started ")[1].split()[0] for ln in result.stdout.splitlines()
               if "launch.sh: started " in ln]
    assert started[0] == "live_bridge", started
    log = (out / "live_bridge.log").read_text()
    assert "stopped (SIGINT)" in log and "Traceback" not in log


# ------------------------------------------------------------------------- --keep-cpus-awake
_AWAKE = r"SCHED_IDLE busy loops ([\d ]+)$"


def _running(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _gone(pids, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while any(_running(p) for p in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.mark.serial  # a realtime run
def test_keep_cpus_awake_runs_one_idle_loop_per_cpu_that_ends_with_the_run(tmp_path,
                                                                           ros_domain_id):
    args = ["--mode", "realtime", "--compose", "--no-record", "--keep-cpus-awake",
            "--domain-id", str(ros_domain_id)]
    done = _run([*args, "--duration", "2", "--out", str(tmp_path / "a")])
    assert done.returncode == 0, done.stdout + done.stderr
    pids = [int(p) for p in re.search(_AWAKE, done.stdout, re.M).group(1).split()]
    assert len(pids) == os.cpu_count()
    assert not any(_running(p) for p in pids)  # launch.sh waited for them
    # launch.sh SIGKILLed (no trap runs): the loops see it gone and end by themselves
    proc = subprocess.Popen(["bash", LAUNCH, *args, "--duration", "60", "--out",
                             str(tmp_path / "b")], env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL)
    reader = _Reader(proc.stdout)
    try:
        pids = [int(p) for p in reader.wait_for(_AWAKE, 30.0).group(1).split()]
        assert all(os.sched_getscheduler(p) == os.SCHED_IDLE for p in pids)
        node = int(reader.wait_for(r"started composed_node \(pid (\d+)\)", 30.0).group(1))
        wait_text(tmp_path / "b" / "composed_node.log", "present: starting", 30.0)
    finally:
        proc.kill()
        proc.wait()
    assert _gone(pids, 20.0), [p for p in pids if _running(p)]
    assert _gone([node], 20.0)  # the node's parent-death signal


def test_a_graph_stopped_while_its_recorder_starts_still_leaves_its_recording(
        tmp_path, ros_domain_id):
    """SIGINT to launch.sh right after it started the recorder, which is then still in its
    imports: the recorder gets its SIGINT only once it has opened the recording (before: a
    KeyboardInterrupt traceback in its imports and no recording, test_run_identity's two
    graphs in a clean-clone run)."""
    out = tmp_path / "run"
    env = dict(_env(), ROS_DOMAIN_ID=str(ros_domain_id))
    log = tmp_path / "launch.out"
    with open(log, "w") as stream:
        proc = subprocess.Popen(["bash", LAUNCH, "--duration", "5", "--out", str(out)],
                                env=env, stdout=stream, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    try:
        wait_text(log, "started recorder", 60.0)
        assert "recording " not in (out / "recorder.log").read_text(errors="replace")
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    recorder = (out / "recorder.log").read_text(errors="replace")
    assert code == 130, log.read_text()
    assert "Traceback" not in recorder and "recording " in recorder, recorder
    assert (out / "run" / "metadata.yaml").exists(), sorted(p.name for p in out.iterdir())
