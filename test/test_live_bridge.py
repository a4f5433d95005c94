"""The live bridge (axis_runtime.live_bridge) with a real WebSocket client and a real graph.

The bridge runs as its own process (``python -m axis_runtime.live_bridge``) on a free port of
127.0.0.1 (``port:=0``, the port taken is read from its log), with the Fast DDS profile
launch.sh gives the nodes; the client is the ``websockets`` library speaking the Foxglove
SDK's subprotocol. Every test has its own ROS_DOMAIN_ID (``ros_env`` / ``ros_domain_id``).
"""
from __future__ import annotations

import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("foxglove")
websockets_sync = pytest.importorskip("websockets.sync.client")

from axis_common.codec import FLOAT64_MULTIARRAY, decode_clock_ns, decode_rows  # noqa: E402
from axis_common.contract import STATE, sample_time_of  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from axis_runtime.live_bridge import READY_TEXT, SUBPROTOCOL  # noqa: E402
from axis_runtime.mcap_schema import ros2msg_schema  # noqa: E402
from axis_runtime.recording import graph_topics  # noqa: E402
from process_helpers import own_lines  # noqa: E402
from test_nodes_lockstep import Graph, fastdds_profile  # noqa: E402

pytestmark = pytest.mark.graph

class Bridge:
    """The bridge process; its output collected line by line."""

    def __init__(self, env: dict, tmp: Path, *ros_args: str) -> None:
        profile = tmp / "fastdds.xml"
        profile.write_text(fastdds_profile())
        env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "axis_runtime.live_bridge", "--ros-args", "-p", "port:=0",
             *ros_args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            stdin=subprocess.DEVNULL)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        ready = self.wait_for(re.escape(READY_TEXT) + r"127\.0\.0\.1:(\d+)")
        self.port = int(ready.group(1))

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout_s: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = re.search(pattern, self.text())
            if match:
                return match
            assert self.proc.poll() is None, f"bridge exited {self.proc.returncode}:\n{self.text()}"
            time.sleep(0.05)
        raise AssertionError(f"no '{pattern}' from the bridge:\n{self.text()}")

    def connect(self):
        return websockets_sync.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL],
                                       max_size=None)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            code = self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        self._reader.join(timeout=5)
        return code


def _advertised(ws, expected: set[str]) -> tuple[dict, dict[str, dict]]:
    """serverInfo, then the advertised channels by topic (until every expected one is seen)."""
    info = json.loads(ws.recv(timeout=20))
    assert info["op"] == "serverInfo", info
    channels: dict[str, dict] = {}
    while not expected <= set(channels):
        msg = json.loads(ws.recv(timeout=20))
        if msg["op"] == "advertise":
            channels.update({c["topic"]: c for c in msg["channels"]})
    return info, channels


def _subscribe(ws, channels) -> None:
    subscriptions = [{"id": c["id"], "channelId": c["id"]} for c in channels]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))


def _frame(data: bytes) -> tuple[int, int, bytes]:
    """(subscription id, log time ns, payload) of a Foxglove binary message-data frame."""
    assert data[0] == 1, f"opcode {data[0]}"
    sub_id, log_time = struct.unpack_from("<IQ", data, 1)
    return sub_id, log_time, data[13:]


class Collector(threading.Thread):
    """Reads binary frames off the socket until stopped."""

    def __init__(self, ws) -> None:
        super().__init__(daemon=True)
        self.ws, self.frames = ws, []
        self.done = threading.Event()
        self.start()

    def run(self) -> None:
        while not self.done.is_set():
            try:
                msg = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - connection closed
                return
            if isinstance(msg, bytes) and msg[0] == 1:
                self.frames.append(_frame(msg))


def test_bad_input_is_one_line_and_status_2(ros_env):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    cases = [(["-p", "port:=70000"], "port"), (["-p", "port:=-1"], "port"),
             (["-p", "port:=abc"], "port"), (["-p", "topics:=nosuchtopic"], "nosuchtopic"),
             (["-p", "prot:=5"], "prot"), (["--bogus"], "--bogus"),
             (["-p", f"port:={busy.getsockname()[1]}"],
              f"cannot listen on ws://127.0.0.1:{busy.getsockname()[1]}")]
    try:
        for args, word in cases:
            argv = args if args[0].startswith("--") else ["--ros-args", *args]
            result = subprocess.run([sys.executable, "-m", "axis_runtime.live_bridge", *argv],
                                    env=ros_env, capture_output=True, text=True, timeout=60,
                                    stdin=subprocess.DEVNULL)
            # ours: one line (Fast DDS may add a line of its own about /dev/shm: a clean-clone
            # run had its "Failed init_port" beside the FATAL line)
            lines = own_lines(result.stdout + result.stderr)
            assert result.returncode == 2, (args, result.stdout, result.stderr)
            assert len(lines) == 1 and lines[0].startswith("[FATAL] [live_bridge]: "), \
                (args, lines)
            assert word in lines[0] and "Traceback" not in lines[0], (args, lines)
    finally:
        busy.close()


def test_help_lists_the_parameters(ros_env):
    result = subprocess.run([sys.executable, "-m", "axis_runtime.live_bridge", "--help"],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and result.stdout.startswith("usage:"), result
    for name in ("port", "topics", "queue_depth", "read_period", "nice", "message_backlog"):
        assert f"  {name} (default " in result.stdout, name


def test_advertises_the_namespace_topics_and_subscribes_only_while_viewed(ros_env, tmp_path):
    bridge = Bridge(ros_env, tmp_path, "-r", "__ns:=/cell2")
    try:
        # the graph's topics and the 3D view's: /tf from the joint states, the URDF
        expected = {**graph_topics("/cell2"), "/tf": "tf2_msgs/msg/TFMessage",
                    "/robot_description": "std_msgs/msg/String"}
        with bridge.connect() as ws:
            assert ws.subprotocol == SUBPROTOCOL
            info, channels = _advertised(ws, set(expected))
            assert "time" in info["capabilities"]
            assert set(channels) == set(expected), channels
            for topic, type_name in expected.items():
                c = channels[topic]
                assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == \
                    ("cdr", "ros2msg", type_name), c
                assert c["schema"] == ros2msg_schema(type_name), topic
            assert sum(t == FLOAT64_MULTIARRAY for t in expected.values()) == 6
            assert "subscribed to" not in bridge.text()  # no viewer yet: no reader
            _subscribe(ws, [channels["/cell2/state"]])
            bridge.wait_for(r"viewed: subscribed to /cell2/state")
        bridge.wait_for(r"no viewer: unsubscribed from /cell2/state")
        assert "subscribed to /cell2/reference" not in bridge.text()
    finally:
        code = bridge.stop()
    assert code == 0, bridge.text()
    assert "stopped (SIGINT)" in bridge.text()


def test_messages_arrive_while_a_run_goes_on(ros_env, ros_domain_id, tmp_path):
    """A lockstep run (with its recorder) and a viewer on every channel: messages arrive on
    every graph topic while the run goes on, the state byte for byte as recorded, stamped with
    its sample time, in order, with finite values; the run itself completes normally."""
    bridge = Bridge(ros_env, tmp_path)
    expected = graph_topics("/axis")
    graph = None
    try:
        with bridge.connect() as ws:
            _info, channels = _advertised(ws, set(expected))
            _subscribe(ws, channels.values())
            bridge.wait_for(r"viewed: subscribed to /axis/state")
            collector = Collector(ws)
            graph = Graph(tmp_path / "run", ros_domain_id, ["--duration", "1.5"])
            codes = graph.wait(120.0)
            time.sleep(0.5)  # let the last frames in flight reach the client
            collector.done.set()
            collector.join(timeout=5)
    finally:
        code = bridge.stop()
    assert set(codes.values()) == {0}, graph.logs()
    assert code == 0, bridge.text()
    assert re.search(r"stopped \(SIGINT\): forwarded \d+ messages", bridge.text())
    topic_of = {c["id"]: t for t, c in channels.items()}
    by_topic: dict[str, list] = {}
    for sub_id, log_time, payload in collector.frames:
        by_topic.setdefault(topic_of[sub_id], []).append((log_time, payload))
    for name in ("state", "reference", "valve_command", "controller_diagnostics",
                 "sample_clock"):
        assert by_topic.get(f"/axis/{name}"), (name, {t: len(v) for t, v in by_topic.items()})
    recorded = {(m.log_time, bytes(m.data))
                for m in mcap_reader.iter_messages(graph.out / "run.mcap", ["/axis/state"])}
    sample_time = float(graph.config["hydraulic_plant"]["sample_time"])
    ks = []
    for log_time, payload in by_topic["/axis/state"]:
        assert (log_time, payload) in recorded, "a state the plant did not publish"
        rows, problem = decode_rows(payload, STATE)
        assert problem is None and len(rows) == 1, problem
        k, t, *values = rows[0]
        assert all(math.isfinite(v) for v in values), rows
        assert k == int(k) and t == sample_time_of(int(k), sample_time)
        assert log_time == round(t * 1e9)
        ks.append(k)
    # the plant sends state 0 once more when command 0 is slow to come (docs/NODES.md): then,
    # and only then, the viewer sees it twice
    if ks[:2] == [0.0, 0.0]:
        assert "sending state 0 again" in graph.log("hydraulic_plant"), ks[:5]
        ks = ks[1:]
    bad = [i for i in range(1, len(ks)) if ks[i] <= ks[i - 1]]
    assert not bad, ("state sample times not increasing", [ks[i - 1:i + 2] for i in bad[:5]])
    clock = by_topic["/axis/sample_clock"]
    assert all(log_time == decode_clock_ns(payload) for log_time, payload in clock)
    # the 3D view: the URDF once, and per joint state the rod's transform, decoded by rosbags
    from rosbags.typesys import Stores, get_typestore
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    store = get_typestore(Stores.ROS2_JAZZY)
    (description,) = [deserialize_message(p, String).data
                      for _, p in by_topic["/robot_description"]]
    assert '<joint name="piston" type="prismatic">' in description
    joints = {}  # header stamp -> (log time, position)
    seen: dict[tuple, list] = {}
    for log_time, payload in by_topic["/axis/joint_states"]:
        joint = deserialize_message(payload, JointState)
        stamp = (joint.header.stamp.sec, joint.header.stamp.nanosec)
        joints[stamp] = (log_time, joint.position[0])
        seen.setdefault(stamp, []).append((log_time, payload))
    # one stamp, one state: a stamp forwarded twice is the same message twice (once in a
    # clean-clone run: 61 joint states of 60 stamps, the states all distinct; not reproduced
    # in 24 runs of this test, with and without load)
    conflicting = {stamp: len(v) for stamp, v in seen.items() if len({p for _, p in v}) > 1}
    assert not conflicting, ("two joint states with one stamp", conflicting)
    messages = len(by_topic["/axis/joint_states"])
    tfs = by_topic["/tf"]  # each sent with the joint state message it is made of
    # the viewer's two subscriptions start at slightly different moments: a joint state
    # forwarded before /tf had its viewer has no transform
    assert 0 < len(tfs) and messages - 3 <= len(tfs) <= messages, (len(tfs), messages)
    for log_time, payload in tfs:
        (t,) = store.deserialize_cdr(payload, "tf2_msgs/msg/TFMessage").transforms
        assert (t.header.frame_id, t.child_frame_id) == ("cylinder", "rod")
        assert joints[(t.header.stamp.sec, t.header.stamp.nanosec)] == \
            (log_time, t.transform.translation.x)
