"""Recordings are rosbag2 bags: checked with the rosbags library as an independent reader.

One short lockstep run of ``scripts/launch.sh`` leaves ``DIR/run/`` (``metadata.yaml`` and
``run_0.mcap``) with the run's own files next to it. rosbags' ``AnyReader`` opens the
directory; every message it reads equals, byte for byte and decoded, what this project's reader
reads, the states equal the in-process simulation of the same parameters bit for bit, and the
counts of ``metadata.yaml`` and of the MCAP ``rosbag2`` metadata record are what is in the file.
report.sh and play.sh take the bag directory; a directory without metadata, or with metadata
naming a missing file, gets a warning or a one-line error.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ros_helpers import REPO_ROOT

pytest.importorskip("rclpy")
rosbags_highlevel = pytest.importorskip("rosbags.highlevel")

from axis_common.codec import decode_rows  # noqa: E402
from axis_common.contract import JOINT_STATES, STATE, qualify  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from axis_runtime.config import resolve  # noqa: E402
from axis_offline.simulation import simulate  # noqa: E402

pytestmark = pytest.mark.graph

SCRIPTS = REPO_ROOT / "scripts"
JOINT_STATES_TOPIC = qualify(JOINT_STATES)
DURATION = 1.0


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    from ros_helpers import allocate_domain_id

    lease = allocate_domain_id()
    out = tmp_path_factory.mktemp("bag") / "out"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(lease.domain_id))
    env.pop("AXIS_PARENT_PID", None)
    try:
        proc = subprocess.run(["bash", str(SCRIPTS / "launch.sh"), "--duration", str(DURATION),
                               "--out", str(out)], env=env, capture_output=True, text=True,
                              timeout=180)
    finally:
        lease.release()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def _rosbags_messages(bag: Path) -> dict[str, list]:
    from rosbags.typesys import Stores, get_typestore

    got: dict[str, list] = {}
    with rosbags_highlevel.AnyReader([bag], default_typestore=get_typestore(
            Stores.ROS2_JAZZY)) as reader:
        for conn, stamp, raw in reader.messages():
            got.setdefault(conn.topic, []).append((stamp, bytes(raw),
                                                   reader.deserialize(raw, conn.msgtype)))
    return got


def test_the_run_directory_holds_a_bag_and_the_runs_own_files_beside_it(bag_run):
    assert sorted(p.name for p in (bag_run / "run").iterdir()) == ["metadata.yaml",
                                                                    "run_0.mcap"]
    for name in ("params.yaml", "recorder.log", "hydraulic_plant.log"):
        assert (bag_run / name).is_file()
    info = yaml.safe_load((bag_run / "run" / "metadata.yaml").read_text())
    meta = info["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["run_0.mcap"] and meta["ros_distro"] == "jazzy"


def test_rosbags_reads_every_message_as_our_reader_does(bag_run):
    bag = bag_run / "run"
    theirs = _rosbags_messages(bag)
    ours: dict[str, list] = {}
    for m in mcap_reader.iter_messages(bag):
        ours.setdefault(m.topic, []).append((m.log_time, bytes(m.data)))
    assert set(theirs) == set(ours)
    for topic, messages in ours.items():
        # rosbags merges by log time, ours is file order: the same messages and times (on
        # /diagnostics several nodes' statuses, each stamped with its own sample time, can
        # arrive out of that order)
        assert sorted((t, raw) for t, raw, _ in theirs[topic]) == sorted(messages), topic
        if topic != "/diagnostics":
            assert [(t, raw) for t, raw, _ in theirs[topic]] == messages, topic
    # decoded by rosbags' own CDR code: the state rows, every field
    rows = [tuple(msg.data) for _, _, msg in theirs[STATE.topic()]]
    assert rows == [tuple(decode_rows(raw, STATE)[0][0]) for _, raw in ours[STATE.topic()]]


def test_recorded_states_equal_the_in_process_run_bit_for_bit(bag_run):
    theirs = _rosbags_messages(bag_run / "run")[STATE.topic()]
    by_k = {}
    for _, _, msg in theirs:
        by_k.setdefault(int(msg.data[0]), np.asarray(msg.data))
    sim = simulate(resolve(params_file=str(bag_run / "params.yaml")), DURATION)
    ks = sorted(by_k)
    assert ks == list(range(len(ks))) and len(ks) == int(DURATION / 5e-4) + 1
    y = np.array([by_k[k][STATE.index("y")] for k in ks[:-1]])
    assert np.array_equal(y, sim["y"])


def test_the_axis_is_a_joint_every_twentieth_sample(bag_run):
    """joint_states (sensor_msgs/JointState, joint_state.rate 100 Hz at 2 kHz), read back by
    rosbags: one message per 20 states, stamped with the sample time, position and velocity
    the measured y and v of that state row, effort A (P1 - P2) with the run's piston area."""
    got = _rosbags_messages(bag_run / "run")
    states = {int(msg.data[0]): np.asarray(msg.data) for _, _, msg in got[STATE.topic()]}
    joints = [msg for _, _, msg in got[JOINT_STATES_TOPIC]]
    # the recorder stamps each with its header's stamp, not the newest sample time it saw
    assert [stamp for stamp, _, _ in got[JOINT_STATES_TOPIC]] == [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints]
    area = resolve(params_file=str(bag_run / "params.yaml")).plant["piston_area"]
    assert [k for k in sorted(states) if k % 20 == 0] == \
        [round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / 5e-4) for m in joints]
    for m in joints:
        k = round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / 5e-4)
        row = states[k]
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == round(row[1] * 1e9)
        assert list(m.name) == ["piston"]
        assert m.position[0] == row[STATE.index("y")] and m.velocity[0] == row[STATE.index("v")]
        assert m.effort[0] == area * (row[STATE.index("P1")] - row[STATE.index("P2")])
    assert len(joints) == int(DURATION / 5e-4) // 20 + 1


def test_the_axis_moves_in_3d_by_tf_from_its_joint_states(bag_run):
    """/robot_description (std_msgs/String, once, latched) holds the run's URDF and /tf
    (tf2_msgs/TFMessage, which rosbags decodes with its own typestore) one transform per joint
    state, parent -> child the URDF's joint, translation along its axis the joint position,
    stamped alike; the shipped layout's 3D panel draws that URDF following its base link."""
    import xml.etree.ElementTree as ET

    got = _rosbags_messages(bag_run / "run")
    (description,) = [msg.data for _, _, msg in got["/robot_description"]]
    joint = ET.fromstring(description).find("joint")
    assert joint.get("type") == "prismatic" and joint.find("axis").get("xyz") == "1 0 0"
    parent, child = joint.find("parent").get("link"), joint.find("child").get("link")
    limit = joint.find("limit")
    plant = resolve(params_file=str(bag_run / "params.yaml")).plant
    assert float(limit.get("upper")) == plant["stroke.position_max"]
    joints, tfs = got[JOINT_STATES_TOPIC], got["/tf"]
    assert len(tfs) == len(joints) > 0
    for (stamp, _, state), (tf_stamp, _, tf) in zip(joints, tfs):
        (t,) = tf.transforms
        assert tf_stamp == stamp and (t.header.stamp.sec, t.header.stamp.nanosec) == \
            (state.header.stamp.sec, state.header.stamp.nanosec)
        assert (t.header.frame_id, t.child_frame_id) == (parent, child)
        assert (t.transform.translation.x, t.transform.translation.y,
                t.transform.translation.z) == (state.position[0], 0.0, 0.0)
        assert (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                t.transform.rotation.w) == (0.0, 0.0, 0.0, 1.0)
    panel = yaml.safe_load((REPO_ROOT / "config" / "foxglove_layout.json").read_text())[
        "configById"]["3D!axis"]
    assert panel["followTf"] == parent
    assert [(layer["layerId"], layer["sourceType"], layer["topic"])
            for layer in panel["layers"].values()] == [("foxglove.Urdf", "topic",
                                                        "/robot_description")]


def test_metadata_counts_are_the_files_and_the_mcap_carries_them_too(bag_run):
    bag = bag_run / "run"
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    theirs = _rosbags_messages(bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert {t: n for t, n in counts.items() if n} == {t: len(m) for t, m in theirs.items()}
    assert info["message_count"] == sum(len(m) for m in theirs.values())
    record = mcap_reader.read_metadata(bag)["rosbag2"]
    assert yaml.safe_load(record["serialized_metadata"]) == info
    for t in info["topics_with_message_count"]:
        assert t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        assert t["topic_metadata"]["offered_qos_profiles"], t


def test_report_and_play_take_the_bag_directory(bag_run, tmp_path, ros_env):
    rep = subprocess.run([SCRIPTS / "report.sh", bag_run / "run", "--out", tmp_path / "rep",
                          "--no-figures"],
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stderr
    # the report's diagnostics: every node of the clean run OK, the plant's last says finished
    (run,) = json.loads((tmp_path / "rep" / "metrics.json").read_text()).values()
    assert {n: d["level"] for n, d in run["diagnostics"].items()} == {
        f"/axis/{node}: {task}": "OK" for node, task in (
            ("hydraulic_plant", "axis"), ("ppc_controller", "control"),
            ("reference_gen", "reference"), ("recorder", "recording"))}
    assert run["diagnostics"]["/axis/hydraulic_plant: axis"]["message"] == "run finished"
    assert "| /axis/hydraulic_plant: axis | OK | 1 | run finished |" in \
        (tmp_path / "rep" / "metrics.md").read_text()
    play = subprocess.run([SCRIPTS / "play.sh", bag_run / "run", "--rate", "20", "--no-clock",
                           "--wait-subscribers", "0", "--topics", STATE.topic()],
                          capture_output=True, text=True, timeout=300, env=ros_env)
    assert play.returncode == 0, play.stderr
    assert f"published {int(DURATION / 5e-4) + 1}" in play.stdout, play.stdout
    # every topic: /tf's type (tf2_msgs) is not installed here, so it is said and left out
    every = subprocess.run([SCRIPTS / "play.sh", bag_run / "run", "--rate", "50", "--no-clock",
                            "--wait-subscribers", "0"], capture_output=True, text=True,
                           timeout=300, env=ros_env)
    assert every.returncode == 0, every.stderr
    assert "play.sh: warning: /tf is not played: message type 'tf2_msgs/msg/TFMessage'" in \
        every.stderr and "/robot_description" in every.stdout, every.stdout + every.stderr


def _one_line(proc) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("env.sh")]
    assert "Traceback" not in proc.stdout + proc.stderr
    assert len(lines) == 1, lines
    return lines[0]


def test_a_bag_without_metadata_is_read_with_a_warning(bag_run, tmp_path):
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(bag_run / "run" / "run_0.mcap", copy / "run_0.mcap")
    rep = subprocess.run([SCRIPTS / "report.sh", copy, "--out", tmp_path / "rep", "--no-figures"],
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stderr
    assert "has no metadata.yaml (not a complete bag): reading run_0.mcap" in rep.stderr


@pytest.mark.parametrize("damage", ["empty", "missing_file", "not_yaml"])
def test_a_directory_that_is_not_a_bag_is_one_line(bag_run, tmp_path, damage):
    bad = tmp_path / "bad"
    bad.mkdir()
    if damage == "missing_file":
        shutil.copy(bag_run / "run" / "metadata.yaml", bad / "metadata.yaml")
    elif damage == "not_yaml":
        (bad / "metadata.yaml").write_text("{{{ not yaml")
    rep = subprocess.run([SCRIPTS / "report.sh", bad, "--out", tmp_path / "rep"],
                         capture_output=True, text=True, timeout=300)
    line = _one_line(rep)
    assert rep.returncode == 2, rep.stderr
    assert {"empty": "not a bag", "missing_file": "which is missing",
            "not_yaml": "not a rosbag2 metadata file"}[damage] in line, line


# ------------------------------------------------------------------------------- layouts
def test_every_sample_is_a_message_so_plots_by_name_see_every_sample(bag_run):
    arrays = mcap_reader.read_arrays(bag_run / "run")
    n = int(DURATION / 5e-4) + 1
    for topic in ("/axis/state", "/axis/plant_log", "/axis/controller_diagnostics"):
        assert arrays[topic].data.shape[0] == n, topic  # one row per message, every sample
    counts = mcap_reader.topic_counts(bag_run / "run")
    assert counts["/axis/state"] == n and "/axis/valve_command" not in counts


def test_the_shipped_foxglove_layout_resolves_against_a_recording(bag_run):
    from axis_runtime.layouts import check_layout, foxglove_layout

    shipped = yaml.safe_load((REPO_ROOT / "config" / "foxglove_layout.json").read_text())
    assert shipped == foxglove_layout("aappc")  # generated, in sync with the contracts
    assert check_layout(shipped, bag_run / "run") == []
    labels = {p["label"] for c in shipped["configById"].values() for p in c.get("paths", [])}
    assert {"y [m]", "r [m]", "z1 [m]", "Phi1 [m]", "-Phi1 [m]", "u [V]"} <= labels


def test_a_layout_for_a_topic_that_is_not_there_is_reported(bag_run, tmp_path):
    layout = {"configById": {"Plot!x": {"paths": [
        {"value": "/axis/nothing.data[2]", "label": "y [m]"},
        {"value": "/axis/state.data[3]", "label": "y [m]"},
        {"value": "/axis/state.data[99]", "label": "z [m]"}]}}}
    path = tmp_path / "layout.json"
    path.write_text(json.dumps(layout))
    proc = subprocess.run([sys.executable, "-m", "axis_runtime.layouts",
                           str(path), str(bag_run / "run")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert any("no messages on /axis/nothing" in ln for ln in lines), lines
    assert any("labelled 'y', the recording's field 3 is 'v'" in ln for ln in lines), lines
    assert any("index 99 past the 7 fields" in ln for ln in lines), lines


def test_the_plotjuggler_layout_names_the_same_fields(bag_run):
    import xml.etree.ElementTree as ET

    from axis_runtime.layouts import series

    root = ET.parse(REPO_ROOT / "config" / "plotjuggler_layout.xml").getroot()
    curves = {c.get("name") for c in root.iter("curve")}
    assert curves == {f"{s.topic}/data[{s.index}]" for s in series() if not s.negate}


def test_a_bag_of_another_tool_with_foreign_topics_is_one_line(tmp_path):
    """A bag rosbags wrote (its own metadata, a /chatter String topic): opened as a bag, and
    report.sh says in one line that it holds no closed-loop run."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types["std_msgs/msg/String"]
    bag = tmp_path / "foreign"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/chatter", string.__msgtype__, typestore=store)
        for i in range(5):
            writer.write(conn, i * 1000, store.serialize_cdr(string(data=f"hi {i}"),
                                                             string.__msgtype__))
    assert [m.topic for m in mcap_reader.iter_messages(bag)] == ["/chatter"] * 5
    rep = subprocess.run([SCRIPTS / "report.sh", bag, "--out", tmp_path / "rep"],
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 2 and "holds no closed-loop run" in _one_line(rep)
