"""The recorder node with real processes, real DDS and real files.

The recorder is started as ``ros2 run axis_runtime recorder_node`` would start it (the
installed executable, resolved through the ament index). ``test/nodes/contract_publisher.py``
publishes the graph's topics in contract shape (numbers of the in-process simulator, or a
synthetic pattern), paced at a few kHz, and a final ``/axis/plant_status`` with
``finished = 1``; the last test records the real node graph (``scripts/launch.sh``). Files are
decoded with mcap-ros2-support's reader (not the project's decoding) and with the project's
report.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402

from axis_common.contract import (COMMAND, PLANT_STATUS, REFERENCE,  # noqa: E402
                                  SAMPLE_CLOCK, STATE, qualify)
from axis_runtime import mcap_reader  # noqa: E402
from axis_offline import report
from axis_runtime.config import resolve  # noqa: E402
from axis_offline.metrics import METRIC_KEYS  # noqa: E402
from axis_runtime.recording import software_versions  # noqa: E402
from axis_offline.simulation import simulate, write_outputs  # noqa: E402
from ros_helpers import REPO_ROOT, resolve_executable  # noqa: E402

from nodes.contract_publisher import (ARRAYS, DIAGNOSTICS, SAMPLE_TIME,  # noqa: E402
                                      sample_rows, sim_config)
from nodes.node_process import dds_env  # noqa: E402
from nodes.script_process import ScriptProcess, script_argv  # noqa: E402

pytestmark = pytest.mark.graph

ARRAY_TOPICS = [c.topic() for c in ARRAYS]
LAUNCH = REPO_ROOT / "scripts" / "launch.sh"
CLOCK = qualify(SAMPLE_CLOCK)  # /axis/sample_clock
PUBLISHED = ARRAY_TOPICS + [CLOCK]


#: what contract_publisher.py publishes (the graph's topics as the nodes publish them)
PUBLISHED_TOPICS = "state,reference,valve_command,controller_diagnostics,plant_status,sample_clock"


def recorder(domain_id: int, output, *params: str) -> ScriptProcess:
    """A recorder of what contract_publisher.py publishes, every message as published."""
    argv = [resolve_executable("axis_runtime", "recorder_node"), "--ros-args",
            "-p", f"output_path:={output}",
            "-p", f"topics:={PUBLISHED_TOPICS},/rosout,/parameter_events",
            "-p", "split_rows:=false", *sum((["-p", p] for p in params), [])]
    return ScriptProcess(argv, domain_id, dds_env(domain_id))


def publisher(domain_id: int, *args: str) -> ScriptProcess:
    return ScriptProcess(script_argv("contract_publisher.py", *args), domain_id,
                         dds_env(domain_id))


def wait_subscribed(rec: ScriptProcess, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while "recording " not in rec.stderr_text:
        assert rec.proc.poll() is None, rec.stderr_text
        assert time.monotonic() < deadline, rec.stderr_text
        time.sleep(0.05)


def done_counts(pub: ScriptProcess, timeout_s: float = 60.0) -> dict:
    line = pub.wait_for(lambda s: s.startswith("DONE "), timeout_s)
    return json.loads(line[5:])


def ros2_messages(path) -> dict[str, list]:
    """topic -> [(log_time, publish_time, decoded message)] via mcap-ros2-support."""
    out: dict[str, list] = {}
    for m in read_ros2_messages(str(path)):
        out.setdefault(m.channel.topic, []).append(
            (m.log_time_ns, m.publish_time_ns, m.ros_msg))
    return out


def rows_of(msg) -> np.ndarray:
    width = msg.layout.dim[1].size
    return np.asarray(msg.data, dtype=float).reshape(-1, width)


# ----------------------------------------------------------------------------------- round trip
def test_round_trip_sim_run_counts_values_schema_metadata_and_report(ros_domain_id, tmp_path):
    samples = 3000
    result = simulate(sim_config(samples), samples * SAMPLE_TIME)
    write_outputs(result, tmp_path / "sim")
    out = tmp_path / "runs" / "run.mcap"  # the directory is created by the recorder
    out.parent.mkdir()
    out.write_bytes(b"old file")  # replaced because of overwrite:=true
    rec = recorder(ros_domain_id, out, "overwrite:=true",
                   f"run_config:={tmp_path / 'sim' / 'params.yaml'}", "drain_time:=0.3")
    wait_subscribed(rec)
    pub = publisher(ros_domain_id, "--source", "sim", "--samples", str(samples),
                    "--rate", "4000", "--depth", "1000")
    published = done_counts(pub)["counts"]
    assert pub.wait_exit(20) == 0
    assert rec.wait_exit(20) == 0, rec.stderr_text  # exits by itself on finished = 1
    assert "Traceback" not in rec.stderr_text

    # -- mcap-ros2-support's reader, not the project's decoding
    got = ros2_messages(out)
    for topic in PUBLISHED:
        assert len(got.get(topic, [])) == published[topic], topic
    expected = sample_rows("sim", samples)
    for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS):
        msgs = got[c.topic()]
        for log_t, pub_t, msg in msgs:
            assert [d.label for d in msg.layout.dim] == ["samples", c.label]
            assert log_t == pub_t == int(round(msg.data[1] * 1e9))  # t of row 0
        table = np.vstack([rows_of(m) for _, _, m in msgs])
        np.testing.assert_array_equal(table, expected[c.name])  # bit for bit
    clock = [(lt, m.clock.sec * 10**9 + m.clock.nanosec) for lt, _, m in got[CLOCK]]
    assert all(lt == value for lt, value in clock)
    status = got[PLANT_STATUS.topic()][-1][2]
    assert rows_of(status)[-1][PLANT_STATUS.index("finished")] == 1.0

    # -- file layout: profile, schemas that build decoders, QoS metadata
    with open(out, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    factory = DecoderFactory()
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "ros2msg" and ch.message_encoding == "cdr"
        assert factory.decoder_for("cdr", schema) is not None
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert qos and qos[0]["reliability"] in ("reliable", "best_effort")
    f64 = next(s for s in summary.schemas.values() if s.name == mcap_reader.FLOAT64_MULTIARRAY)
    assert ("=" * 80 + "\nMSG: std_msgs/MultiArrayLayout\n") in f64.data.decode()
    assert "MSG: std_msgs/MultiArrayDimension" in f64.data.decode()

    # -- metadata: run description and counts
    meta = mcap_reader.read_metadata(out)
    run = meta["run"]
    assert (run["scenario"], run["controller"], run["preset"]) == ("step", "aappc", "default")
    assert run["software_version"] == software_versions()["software_version"] != "unknown"
    assert float(run["hydraulic_plant/duration"]) == samples * SAMPLE_TIME
    assert float(run["ppc_controller/k1"]) == result.config.controller["k1"]
    assert yaml.safe_load(run["params_yaml"])["/**/ppc_controller"]["ros__parameters"]
    counts = meta["counts"]
    file_counts = mcap_reader.topic_counts(out)
    for topic in PUBLISHED:
        assert int(counts[topic]) == file_counts[topic] == published[topic]
    assert counts["lost_total"] == "0" and counts["stopped_by"] == "plant finished"
    assert set(file_counts) >= set(PUBLISHED) | {"/rosout", "/parameter_events"}

    # -- the project's report: same values and metrics as the in-process simulator
    run = report.load_run(str(out))
    assert run.warnings == []
    for name in ("t", "r", "y", "v", "P1", "P2", "u", "z1", "chi1", "Phi3", "theta6",
                 "true_theta1", "true_theta6"):
        np.testing.assert_array_equal(run.columns[name], result.columns[name], err_msg=name)
    assert {k: run.metrics[k] for k in METRIC_KEYS} == {k: result.metrics[k] for k in METRIC_KEYS}
    json_sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    report.write_report([run], tmp_path / "report", figures=False)  # the metrics only
    json_rec = json.loads((tmp_path / "report" / "metrics.json").read_text())["aappc/step"]
    assert {k: json_rec[k] for k in METRIC_KEYS} == {k: json_sim[k] for k in METRIC_KEYS}


# ----------------------------------------------------------------------------------- signals
def _run_until_signal(ros_domain_id, tmp_path, signum):
    out = tmp_path / "run.mcap"
    rec = recorder(ros_domain_id, out)
    wait_subscribed(rec)
    pub = publisher(ros_domain_id, "--samples", "100000", "--rate", "2000", "--depth", "1000")
    pub.wait_for(lambda s: s == "K 1000", 30)  # 0.5 s of data
    last_k = int(pub.wait_for(lambda s: s.startswith("K "), 10)[2:])
    rec.signal(signum)
    rc = rec.wait_exit(15)
    pub.signal(signal.SIGINT)
    pub.wait_exit(15)
    return out, rec, rc, last_k


def _contiguous_state(arrays) -> np.ndarray:
    k = arrays[STATE.topic()].data[:, 0]
    np.testing.assert_array_equal(k, np.arange(k.size))  # nothing lost, nothing reordered
    expected = sample_rows("synthetic", k.size)[STATE.name]
    np.testing.assert_array_equal(arrays[STATE.topic()].data, expected)
    return k


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sigterm_and_ctrl_c_finish_the_file(ros_domain_id, tmp_path, signum):
    out, rec, rc, last_k = _run_until_signal(ros_domain_id, tmp_path, signum)
    assert rc == 0, rec.stderr_text
    assert "Traceback" not in rec.stderr_text
    info = mcap_reader.recording_info(out)
    assert not info.truncated  # summary and footer written
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == info.messages
    got = ros2_messages(out)  # needs the summary: a finished file
    k = _contiguous_state(mcap_reader.read_arrays(out))
    assert len(got[STATE.topic()]) == k.size >= last_k  # everything up to the signal
    counts = mcap_reader.read_metadata(out)["counts"]
    assert counts["stopped_by"] == signal.Signals(signum).name
    assert int(counts[STATE.topic()]) == k.size


def test_sigkill_leaves_every_complete_chunk_readable(ros_domain_id, tmp_path):
    out, rec, rc, last_k = _run_until_signal(ros_domain_id, tmp_path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    arrays = mcap_reader.read_arrays(out)
    assert arrays.truncated and arrays.messages > 0
    k = _contiguous_state(arrays)
    # what a kill loses is the open chunk: max_chunk_age (0.25 s) + one read_period (0.05 s) of
    # data, plus scheduling delays of the shared machine; last_k was printed before the kill
    assert k.size >= last_k - int(0.75 / SAMPLE_TIME), (k.size, last_k)
    assert "run" in mcap_reader.read_metadata(out)  # written before the first message


# ----------------------------------------------------------------------------------- bad input
def test_bad_parameters_exit_2_with_a_message(ros_domain_id, tmp_path):
    (tmp_path / "exists.mcap").write_bytes(b"x")
    (tmp_path / "a_file").write_text("x")
    cases = {
        "output_path' is required": [],
        "is not a directory": ["output_path:=" + str(tmp_path / "a_file" / "run.mcap")],
        "exists; remove it or set overwrite": ["output_path:=" + str(tmp_path / "exists.mcap")],
        "missing.yaml' does not exist": ["output_path:=" + str(tmp_path / "r.mcap"),
                                         "run_config:=" + str(tmp_path / "missing.yaml")],
        "give its type": ["output_path:=" + str(tmp_path / "r2.mcap"), "topics:=/nope"],
        "out of range": ["output_path:=" + str(tmp_path / "r3.mcap"), "drain_time:=-1.0"],
    }
    procs = {}
    for expect, params in cases.items():
        argv = [resolve_executable("axis_runtime", "recorder_node"), "--ros-args",
                *sum((["-p", p] for p in params), [])]
        procs[expect] = ScriptProcess(argv, ros_domain_id)
    for expect, proc in procs.items():
        assert proc.wait_exit(30) == 2, (expect, proc.stderr_text)
        err = proc.stderr_text
        assert expect in err and "Traceback" not in err, err
    assert not (tmp_path / "r.mcap").exists()  # nothing written for a refused start


# ----------------------------------------------------------------------------------- node graph
def test_lockstep_graph_recording_equals_the_in_process_run(ros_domain_id, tmp_path):
    """The real graph (scripts/launch.sh, lockstep, 1 s): mcap-ros2-support decodes every
    message, nothing was lost, and the report's columns and metrics are the in-process
    simulator's for the run's own params.yaml, bit for bit."""
    if not LAUNCH.exists():
        pytest.skip("scripts/launch.sh not written yet")
    out = tmp_path / "run"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    proc = subprocess.run(["bash", str(LAUNCH), "--duration", "1", "--out", str(out),
                           "--domain-id", str(ros_domain_id)], env=env, capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    path = out / "run" / "run_0.mcap"  # the bag's file (launch.sh records a bag: out/run)
    got = ros2_messages(path)
    counts = mcap_reader.read_metadata(path)["counts"]
    assert counts["lost_total"] == "0", counts  # every message published reached the file
    # launch.sh's recorder: the blocks, one row per message, and the states from plant_log
    for topic in ("/axis/plant_log", STATE.topic(), REFERENCE.topic(), "/axis/sample_clock",
                  "/axis/controller_diagnostics", PLANT_STATUS.topic()):
        assert len(got[topic]) == int(counts[topic]) > 0, topic
    status = rows_of(got[PLANT_STATUS.topic()][-1][2])[-1]
    assert status[PLANT_STATUS.index("finished")] == 1.0
    assert len(got[STATE.topic()]) == status[PLANT_STATUS.index("states_published")]

    config = resolve("default", out / "params.yaml")
    result = simulate(config, config.plant["duration"])
    run = report.load_run(str(path))
    assert run.metrics["status"] == "ok" == result.status
    for name in result.columns:
        np.testing.assert_array_equal(run.columns[name], result.columns[name], err_msg=name)
    assert {k: run.metrics[k] for k in METRIC_KEYS} == {k: result.metrics[k] for k in METRIC_KEYS}


# ----------------------------------------------------------------------------------- losses
def test_gaps_and_restarts_of_the_sample_index_are_counted_and_logged(ros_domain_id, tmp_path):
    """A state stream with samples 10..19 missing, then a second run starting at k = 0: the
    recorder says the file is incomplete (``lost/axis/state``) and that two runs share it."""
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray
    from axis_common.node_support import status_qos
    from axis_common.transport import lockstep_qos
    from nodes.contract_publisher import status_row

    out = tmp_path / "gaps.mcap"
    rec = recorder(ros_domain_id, out, "drain_time:=0.3")
    wait_subscribed(rec)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        node = Node("gap_publisher", namespace="/axis", context=context)
        state = node.create_publisher(Float64MultiArray, STATE.name, lockstep_qos(100))
        status = node.create_publisher(Float64MultiArray, PLANT_STATUS.name, status_qos())
        deadline = time.monotonic() + 20.0
        while state.get_subscription_count() < 1 or status.get_subscription_count() < 1:
            assert time.monotonic() < deadline, rec.stderr_text
            time.sleep(0.05)
        time.sleep(0.2)
        codec = RawArray(STATE)
        ks = [*range(0, 10), *range(20, 30), *range(0, 5)]  # 10 lost, then a restart
        for k in ks:
            state.publish(codec.encode((k, k * SAMPLE_TIME, 0.0, 0.0, 5e6, 5e6, 1.0)))
            time.sleep(0.002)
        status.publish(RawArray(PLANT_STATUS).encode(status_row(4, True)))
        for pub in (state, status):
            pub.wait_for_all_acked(Duration(seconds=5.0))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert rec.wait_exit(20) == 5, rec.stderr_text  # EXIT_DATA_LOST: the file is incomplete
    assert "recording incomplete: lost_total=10" in rec.stderr_text
    counts = mcap_reader.read_metadata(out)["counts"]
    assert counts[STATE.topic()] == str(len(ks))
    assert counts[f"lost{STATE.topic()}"] == "10" and counts["lost_total"] == "10", counts
    assert counts["restarts"] == "1", counts
    assert "samples 10..19 never reached the recorder" in rec.stderr_text
    assert "another run is being recorded" in rec.stderr_text
