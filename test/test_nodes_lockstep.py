"""The node graph over real DDS: ``ros2 run`` path and lockstep bit-identity with simulate.sh.

The executables are resolved through the ament index of the built workspace, as ``ros2 run``
does (:func:`ros_helpers.resolve_executable`), and started as processes with the run's
``params.yaml`` (written by ``axis_runtime.launch_config``, the launch script's helper). The
recorder writes the run to MCAP; ``mcap_reader.read_arrays`` reads it back.

:class:`Graph` (also used by test_live_tuning.py and test_realtime.py) starts the nodes as
``scripts/launch.sh`` does, including its Fast DDS profile (0.25 s participant announcements).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ros_helpers import REPO_ROOT, resolve_executable

pytest.importorskip("rclpy")

from axis_common.health import ERROR, OK  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from axis_runtime.health_log import read_statuses, worst  # noqa: E402
from ppc_controller.registry import LAWS  # noqa: E402
from axis_runtime.config import resolve  # noqa: E402
from axis_runtime.launch_config import build_parser, resolve_launch, write_params  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402
from axis_runtime.recording import DEFAULT_TOPICS  # noqa: E402
from axis_common.contract import COMMAND, PLANT_LOG, STATE  # noqa: E402
from hydraulic_plant import sensors  # noqa: E402
from hydraulic_plant.parameters import PLANT_CORE  # noqa: E402

pytestmark = pytest.mark.graph

NODES = {  # log name -> (package, executable)
    "recorder": ("axis_runtime", "recorder_node"),
    "reference_gen": ("reference_gen", "reference_node"),
    "ppc_controller": ("ppc_controller", "controller_node"),
    "hydraulic_plant": ("hydraulic_plant", "plant_node"),
}


def fastdds_profile() -> str:
    """The profile launch.sh writes (the launcher's own text, so both stay the same)."""
    from axis_runtime.launch_processes import FASTDDS_PROFILE

    return FASTDDS_PROFILE


#: what Graph's recorder records: launch.sh's default topics and valve_command
RECORDED = ",".join(list(DEFAULT_TOPICS) + [COMMAND.name])


class Graph:
    """The four processes of one run, started like launch.sh, logs in ``out/<node>.log``."""

    def __init__(self, out: Path, domain_id: int, launch_args: list[str],
                 nodes: tuple[str, ...] = tuple(NODES), extra: dict | None = None) -> None:
        self.out = Path(out)
        args = build_parser().parse_args(["--out", str(self.out), *launch_args]
                                         + ([] if "recorder" in nodes else ["--no-record"]))
        self.config = resolve_launch(args)
        self.out.mkdir(parents=True, exist_ok=True)
        self.params = self.out / "params.yaml"
        write_params(self.config, self.params, launch_args)
        (self.out / "fastdds.xml").write_text(fastdds_profile())
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1",
                        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                        FASTRTPS_DEFAULT_PROFILES_FILE=str(self.out / "fastdds.xml"))
        self.procs: dict[str, subprocess.Popen] = {}
        extra = extra or {}
        for name in NODES:
            if name not in nodes:
                continue
            argv = [resolve_executable(*NODES[name]), "--ros-args", "--params-file",
                    str(self.params), *extra.get(name, [])]
            if name == "recorder":
                # the default topics plus the controller's commands, which these tests check
                argv += ["-p", f"output_path:={self.out / 'run.mcap'}",
                         "-p", f"run_config:={self.params}", "-p", "queue_depth:=20000",
                         "-p", f"topics:={RECORDED}"]
            log = open(self.out / f"{name}.log", "w")
            self.procs[name] = subprocess.Popen(argv, env=self.env, stdout=log,
                                                stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL)
            log.close()
            if name == "recorder":
                self.wait_log("recorder", "recording ", 30.0)

    def log(self, name: str) -> str:
        return (self.out / f"{name}.log").read_text()

    def wait_log(self, name: str, text: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while text not in self.log(name):
            proc = self.procs[name]
            assert proc.poll() is None, f"{name} exited ({proc.returncode}):\n{self.log(name)}"
            assert time.monotonic() < deadline, f"no '{text}' from {name}:\n{self.log(name)}"
            time.sleep(0.05)

    def wait(self, timeout_s: float) -> dict[str, int]:
        """Exit status of every process (all must end by themselves within ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        codes = {}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.stop()
                raise AssertionError(f"{name} did not exit within {timeout_s} s:\n"
                                     + self.logs()) from None
        return codes

    def stop(self) -> dict[str, int]:
        """SIGINT the nodes (what launch.sh does), the recorder last; their exit status.

        A node may also end by itself meanwhile because its peer left (status 3).
        """
        codes = {}
        groups = [[n for n in self.procs if n != "recorder"],
                  [n for n in self.procs if n == "recorder"]]
        for group in groups:
            for name in group:
                if self.procs[name].poll() is None:
                    self.procs[name].send_signal(signal.SIGINT)
            for name in group:
                try:
                    codes[name] = self.procs[name].wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.procs[name].kill()
                    codes[name] = self.procs[name].wait()
        return codes

    def logs(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)}" for n in self.procs)


@pytest.fixture
def run_dir(tmp_path):
    return tmp_path / "run"


def unique_rows(data: np.ndarray) -> np.ndarray:
    """Rows in order of first appearance of ``k`` (column 0): the plant may send state 0 twice
    at start-up (if command 0 is slow to come), the controller ignores the repetition."""
    _, first = np.unique(data[:, 0], return_index=True)
    return data[np.sort(first)]


def check_measured_and_true(state, log, config, ref, n: int) -> None:
    """The recorded ``state`` (rebuilt from plant_log) is plant_log's first columns, what the
    plant published (measured); plant_log's ``*_true`` columns are simulate()'s states; with
    the sensors on the two differ (with noise and resolution only: measured = sensors.measure
    of the true state, a pure function of (seed, k, channel)), with them off they are equal."""
    logged = log.data
    np.testing.assert_array_equal(logged[:, 0], np.arange(n + 1))  # one row per state
    states = unique_rows(state.data)
    assert np.array_equal(states, logged[:, :STATE.width]), \
        "the recorded state is not plant_log's measured columns"
    names = ("y", "v", "P1", "P2")
    truth = np.column_stack([logged[:, log.fields.index(f"{f}_true")] for f in names])
    for j, f in enumerate(names):
        assert np.array_equal(truth[:n, j], ref[f]), f"{f}_true differs from simulate's {f}"
    measured = np.column_stack([logged[:, log.fields.index(f)] for f in names])
    # lockstep: every step took the command due (no stroke limit in these runs)
    assert (logged[:, log.fields.index("command_applied")] == 1.0).all()
    plant = PLANT_CORE.select(config.plant)
    if not (sensors.enabled(plant) or sensors.lagged(plant)):
        assert np.array_equal(measured, truth), "sensors off: measured != true state"
        return
    assert not np.array_equal(measured[:, 0], truth[:, 0]), \
        "sensors on, yet the recorded y is the true y"
    if not sensors.lagged(plant):
        sv = sensors.pack(plant)
        expected = [sensors.measure(sv, k, *row) for k, row in enumerate(truth.tolist())]
        assert np.array_equal(measured, np.array(expected)), \
            "the recorded state is not the sensors' measurement of the true state"


def valve_sent(u: np.ndarray, controller) -> np.ndarray:
    """The commands the controller sends for the law's commands ``u``: ``u`` itself, or with
    the valve-lag term on (docs/CONTROLLER.md, "The valve-lag term") its inverse of the
    valve, written here from the formula: u + (2 zeta / w) u' + u'' / w^2 with backward
    differences over the sample, the first command as if held, within valve_command_limit."""
    f_n = float(controller["valve_compensation.natural_frequency"])
    if f_n <= 0.0:
        return u
    w_T = 2.0 * np.pi * f_n * float(controller["sample_time"])
    first, second = 2.0 * float(controller["valve_compensation.damping"]) / w_T, 1.0 / (w_T * w_T)
    u1 = np.concatenate(([u[0]], u[:-1]))
    u2 = np.concatenate(([u[0], u[0]], u[:-2]))[:u.size]
    limit = float(controller["valve_command_limit"])
    return np.clip(u + first * (u - u1) + second * (u - 2.0 * u1 + u2), -limit, limit)


def check_identical(out: Path, config, duration: float) -> int:
    arrays = mcap_reader.read_arrays(out / "run.mcap")
    assert not arrays.truncated, arrays.problem
    ref = simulate(config, duration)
    assert ref.ok, ref.status
    n = len(ref["t"])
    assert n == int(round(duration / 5e-4))
    state = arrays["/axis/state"]
    diag = arrays["/axis/controller_diagnostics"]
    command = arrays["/axis/valve_command"]
    states = unique_rows(state.data)
    # plant: states 0..N (N = final state); controller: a row and a command for each of them
    for data in (states, diag.data, command.data):
        np.testing.assert_array_equal(data[:, 0], np.arange(n + 1))
    np.testing.assert_array_equal(states[:n, 1], ref["t"])
    # simulate()'s y is the true state: plant_log's y_true (state's y is what was measured)
    check_measured_and_true(state, arrays[PLANT_LOG.topic()], config, ref, n)
    assert np.array_equal(diag.data[:n, diag.fields.index("u")], ref["u"]), "u differs"
    assert np.array_equal(command.data[:n, 2], valve_sent(ref["u"], config.controller)), \
        "commanded u differs"
    for field in diag.fields[2:]:  # the law's fields (and the tail, not in ref)
        if field in ref.columns:
            assert np.array_equal(diag.data[:n, diag.fields.index(field)], ref[field]), field
    assert np.all(diag.data[:, diag.fields.index("param_revision")] == 0)
    status = arrays["/axis/plant_status"]
    last = dict(zip(status.fields, status.data[-1]))
    assert last["finished"] == 1.0 and last["fault"] == 0.0
    assert last["states_published"] == len(state.data) and last["late_commands"] == 0
    meta = mcap_reader.read_metadata(out / "run.mcap")["run"]
    assert meta["controller"] == config.controller["controller_type"]
    return n


def check_health(mcap: Path, config) -> None:
    """/diagnostics of a clean run: every status OK, the plant's last 'run finished', and each
    of the controller's holding the largest |chi_i| of the diagnostics rows since the one
    before (computed here from the recorded rows; printed to 6 digits)."""
    statuses = read_statuses(mcap)
    assert statuses and all(s.level == OK for s in statuses), statuses
    # one run id (the recorder and the reference generator may report before they learn it)
    assert len({s.values["run_id"] for s in statuses} - {""}) == 1, statuses
    assert all(s.values["run_id"] for s in statuses if "plant" in s.name or "ppc" in s.name)
    named: dict[str, list] = {}
    for s in statuses:
        named.setdefault(s.name, []).append(s)
    assert named["/axis/hydraulic_plant: axis"][-1].message == "run finished"
    assert set(named) == {"/axis/hydraulic_plant: axis", "/axis/ppc_controller: control",
                          "/axis/reference_gen: reference", "/axis/recorder: recording"}
    assert named["/axis/reference_gen: reference"][-1].values["plant_progress"] == \
        str(int(config.plant["duration"] / config.plant["sample_time"]))
    controller = named["/axis/ppc_controller: control"]
    diag = mcap_reader.read_arrays(mcap)["/axis/controller_diagnostics"]
    bounds = LAWS[config.controller["controller_type"]].BOUND_RATIOS
    k, before = diag.data[:, 0], -1.0
    for s in controller:
        rows = (k > before) & (k <= float(s.values["k"]))
        for name in bounds:
            peak = np.abs(diag.data[rows, diag.fields.index(name)]).max()
            assert float(s.values[f"max_abs_{name}"]) == pytest.approx(peak, rel=1e-5), s
        before = float(s.values["k"])
    assert before == float(k.max()), (before, k.max())


@pytest.mark.parametrize("controller,scenario,sim_time", [("aappc", "step", False),
                                                          ("aac", "sine", True),
                                                          ("pid", "step", False)])
def test_lockstep_over_ros_equals_simulate_bit_for_bit(run_dir, ros_domain_id, controller,
                                                       scenario, sim_time):
    """ros2-run executables + recorder, 2 s lockstep: y and u equal simulate() exactly.

    The AAC run also gives the controller and the reference generator ``use_sim_time``.
    """
    duration = 2.0
    sim = ["-p", "use_sim_time:=true"] if sim_time else []
    graph = Graph(run_dir, ros_domain_id, ["--controller", controller, "--scenario", scenario,
                                           "--duration", str(duration)],
                  extra={"ppc_controller": sim, "reference_gen": sim})
    codes = graph.wait(60.0)
    assert codes == {name: 0 for name in NODES}, graph.logs()
    config = resolve("default", run_dir / "params.yaml")  # the file reproduces the run
    assert config.controller["controller_type"] == controller
    n = check_identical(run_dir, config, duration)
    plant_log = graph.log("hydraulic_plant")
    assert f"run finished: samples={n} " in plant_log
    assert "answered 4001 states" in graph.log("ppc_controller")
    check_health(run_dir / "run.mcap", config)
    if sim_time:  # the node clock followed the plant's /clock
        clock = re.search(r"node clock \(use_sim_time\) (\S+) s", graph.log("ppc_controller"))
        assert clock and 1.9 <= float(clock.group(1)) <= duration, graph.log("ppc_controller")


def test_controller_fault_ends_the_run_without_a_nan_command(run_dir, ros_domain_id):
    """|chi_1| > 1 at sample 0 (the plant starts 2 Phi_1(0) off): the controller sends the safe
    command (0 V) for that sample, records the fault row, exits 1; the plant applies it and
    then notices the controller left (3)."""
    offset = 2 * resolve("default").controller["phi1_initial"]
    graph = Graph(run_dir, ros_domain_id,
                  ["--duration", "2", "--set", f"hydraulic_plant/initial_position={offset!r}"])
    codes = graph.wait(60.0)
    assert codes == {"recorder": 0, "reference_gen": 0, "ppc_controller": 1,
                     "hydraulic_plant": 3}, graph.logs()
    assert "controller fault at t = 0.000000 s (sample 0, chi_1): prescribed bound violated" \
        in graph.log("ppc_controller")
    assert "the controller left while the plant waited for the command of sample 1" in \
        graph.log("hydraulic_plant")
    arrays = mcap_reader.read_arrays(run_dir / "run.mcap")
    diag = arrays["/axis/controller_diagnostics"]
    row = dict(zip(diag.fields, diag.data[-1]))
    assert (row["k"], row["fault"]) == (0.0, 1.0) and np.isnan(row["u"])
    command = arrays["/axis/valve_command"].data
    assert command.shape[0] == 1 and tuple(command[0]) == (0.0, 0.0, 0.0)  # safe, never NaN
    status = arrays["/axis/plant_status"]
    assert dict(zip(status.fields, status.data[-1]))["fault"] == 2.0
    # and on /diagnostics: the controller's fault, then the plant's missing peer, both ERROR
    health = worst(read_statuses(run_dir / "run.mcap"))
    controller = health["/axis/ppc_controller: control"]
    plant = health["/axis/hydraulic_plant: axis"]
    assert (controller.level, plant.level) == (ERROR, ERROR), health
    assert "prescribed bound violated" in controller.message and controller.t == 0.0
    assert plant.message == "missing peer or command timeout" and plant.values["fault"] == "2"


def test_plant_alone_reports_the_missing_peers(run_dir, ros_domain_id):
    """Only the plant, peer_timeout 1 s: exit 3 and a message naming both missing nodes."""
    graph = Graph(run_dir, ros_domain_id, ["--duration", "1"], nodes=("hydraulic_plant",),
                  extra={"hydraulic_plant": ["-p", "peer_timeout:=1.0"]})
    codes = graph.wait(20.0)
    log = graph.log("hydraulic_plant")
    assert codes["hydraulic_plant"] == 3, log
    assert "missing peer(s) after 1 s (peer_timeout): a controller" in log, log
    # named by what they do on the graph's topics (in the plant's namespace), not by package
    assert "subscribing /axis/state and publishing /axis/valve_command" in log, log
    assert "a reference generator (a publisher of /axis/reference)" in log, log


def test_bad_startup_parameter_exits_2(run_dir, ros_domain_id):
    """An out-of-range value and a typo in --ros-args: exit 2 with the names, no traceback."""
    graph = Graph(run_dir, ros_domain_id, ["--duration", "1"],
                  nodes=("ppc_controller", "reference_gen"),
                  extra={"ppc_controller": ["-p", "k1:=-5.0"],
                         "reference_gen": ["-p", "lead_sample:=30"]})
    codes = graph.wait(20.0)
    assert codes == {"ppc_controller": 2, "reference_gen": 2}, graph.logs()
    assert "'k1' = -5.0 is out of range" in graph.log("ppc_controller")
    ref_log = graph.log("reference_gen")
    assert "lead_sample (did you mean lead_samples?)" in ref_log, ref_log
    assert "Traceback" not in graph.logs()


@pytest.mark.unit
def test_raw_codec_matches_rclpy_serialization():
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray, decode_rows, make_array_message
    from axis_common.contract import FIXED_ARRAYS
    from ppc_controller.registry import LAWS, diagnostics_contract

    # distinct layouts only (AAPPC and AAC share theirs)
    arrays = FIXED_ARRAYS + tuple(dict.fromkeys(diagnostics_contract(name) for name in LAWS))
    for contract in arrays:
        for rows in (1, 7):
            codec = RawArray(contract, rows)
            values = [0.5 * i for i in range(rows * contract.width)]
            data = codec.encode(values)
            msg = deserialize_message(data, Float64MultiArray)  # rclpy reads our bytes
            assert list(msg.data) == values and msg.layout.dim[1].label == contract.label
            ours = serialize_message(make_array_message(contract, rows, values))
            assert codec.decode(ours) == tuple(values)  # we read rclpy's bytes
            assert decode_rows(data, contract)[1] is None
            assert codec.decode(data[:-1]) is None
            other = RawArray(arrays[(arrays.index(contract) + 1) % len(arrays)], rows)
            assert codec.decode(other.encode([0.0] * (rows * other.contract.width))) is None


@pytest.mark.unit
def test_namespace_cli_parses_like_launch():
    args = build_parser().parse_args(["--mode", "realtime", "--duration", "3"])
    assert isinstance(args, argparse.Namespace) and args.mode == "realtime"
    config = resolve_launch(args)
    assert config.plant["run_mode"] == "realtime" and config.plant["duration"] == 3.0
    assert config.plant["wait_for_subscriber"] == "recorder"
    assert resolve_launch(build_parser().parse_args(["--no-record"])).plant[
        "wait_for_subscriber"] == ""
    ns = build_parser().parse_args(["--namespace", "axis2/"])
    assert ns.namespace == "/axis2"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--namespace", "2bad"])
