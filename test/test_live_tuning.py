"""Live tuning of the running graph, as ``ros2 param set /axis/ppc_controller k1 500`` does it.

The graph (plant, controller, reference generator; real processes, real DDS) runs a long
lockstep run; this process calls ``AsyncParameterClient.set_parameters`` on
``/axis/ppc_controller``
with values converted by ``yaml.safe_load`` (what the ros2 CLI does: ``500`` is an INTEGER) and
reads ``/axis/controller_diagnostics`` to see when a change took effect (``param_revision``).
"""
from __future__ import annotations

import time

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from axis_common.transport import lockstep_qos  # noqa: E402
from axis_runtime.param_cli import wait_until_answering  # noqa: E402
from ppc_controller.registry import diagnostics_contract  # noqa: E402
from test_nodes_lockstep import Graph  # noqa: E402

pytestmark = pytest.mark.graph

DIAGNOSTICS = diagnostics_contract("aappc")
I_K, I_REV = DIAGNOSTICS.index("k"), DIAGNOSTICS.index("param_revision")


class Client:
    """rclpy context of this test: parameter clients and the diagnostics stream."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node("live_tuning_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.rows: list[tuple[int, int]] = []  # (k, param_revision)
        width = DIAGNOSTICS.width
        self.node.create_subscription(
            Float64MultiArray, DIAGNOSTICS.topic(),
            lambda m: self.rows.extend((int(m.data[i + I_K]), int(m.data[i + I_REV]))
                                       for i in range(0, len(m.data), width)),
            lockstep_qos(1000))

    def client(self, name: str) -> AsyncParameterClient:
        client = AsyncParameterClient(self.node, name)
        assert wait_until_answering(client, self.executor, 20.0), f"{name} does not answer"
        return client

    def call(self, future, timeout_s: float = 10.0):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        assert future.done(), "parameter service did not answer"
        return future.result()

    def set(self, client, name: str, text: str):
        """``ros2 param set NODE name text``."""
        result = self.call(client.set_parameters([Parameter(name, value=yaml.safe_load(text))]))
        return result.results[0]

    def get(self, client, name: str):
        return self.call(client.get_parameters([name])).values[0]

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if predicate():
                return True
        return False

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_live_tuning_accepts_and_refuses_with_reasons(tmp_path, ros_domain_id):
    graph = Graph(tmp_path / "run", ros_domain_id, ["--duration", "120"],
                  nodes=("reference_gen", "ppc_controller", "hydraulic_plant"))
    ros = Client(ros_domain_id)
    try:
        graph.wait_log("hydraulic_plant", "present: starting", 30.0)
        ctl = ros.client("/axis/ppc_controller")
        assert ros.spin_until(lambda: len(ros.rows) > 100, 20.0), graph.logs()
        before = ros.get(ctl, "k1")
        assert before.type == ParameterType.PARAMETER_DOUBLE and before.double_value != 500.0

        # accepted: an INTEGER for a DOUBLE gain (users type 500), stored as DOUBLE
        result = ros.set(ctl, "k1", "500")
        assert result.successful, result.reason
        value = ros.get(ctl, "k1")
        assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 500.0
        assert ros.spin_until(lambda: ros.rows[-1][1] == 1, 10.0), "revision 1 never seen"
        revisions = [rev for _, rev in ros.rows]
        first = revisions.index(1)
        assert set(revisions[:first]) == {0} and set(revisions[first:]) == {1}
        ks = [k for k, _ in ros.rows]
        assert all(b > a for a, b in zip(ks, ks[1:])), "diagnostics rows out of order"
        graph.wait_log("ppc_controller", f"parameter k1: {before.double_value!r} -> 500.0 1/s",
                       5.0)
        graph.wait_log("ppc_controller", "parameter change (revision 1) applied from sample",
                       5.0)

        # refused, each with a reason naming it; the running value stays
        wide = repr(2 * ros.get(ctl, "phi1_initial").double_value)  # Phi_1inf > Phi_10
        refusals = {
            ("k1", "-1.0"): ["'k1'", "out of range"],
            ("k1", "fast"): ["'k1'", "expects a double"],
            ("phi1_final", wide): ["'phi1_final'", "'phi1_initial'"],
            ("sample_time", "0.001"): ["sample_time", "read-only"],
            ("controller_type", "aac"): ["controller_type", "read-only"],
            # switches a safety check off: chosen at start only
            ("bound_policy", "clamp"): ["bound_policy", "read-only"],
            # a final bound under the error the loop holds now (|z1| of some um)
            ("phi1_final", "1.0e-9"): ["refused: phi1_final", "below what this loop holds"],
        }
        for (name, text), words in refusals.items():
            old = ros.get(ctl, name)
            result = ros.set(ctl, name, text)
            assert not result.successful, (name, text)
            for word in words:
                assert word in result.reason, (name, text, result.reason)
            new = ros.get(ctl, name)
            assert (new.type, new.double_value, new.string_value) == \
                (old.type, old.double_value, old.string_value), name
        n = len(ros.rows)
        assert ros.spin_until(lambda: len(ros.rows) > n + 50, 10.0)
        assert ros.rows[-1][1] == 1, "a refused value changed the revision"
        assert ros.get(ctl, "k1").double_value == 500.0

        # the plant tunes live too (INTEGER for DOUBLE), between two steps
        plant = ros.client("/axis/hydraulic_plant")
        result = ros.set(plant, "load_force.offset", "310")
        assert result.successful, result.reason
        assert ros.get(plant, "load_force.offset").double_value == 310.0
        graph.wait_log("hydraulic_plant", "parameter load_force.offset: 300.0 -> 310.0", 5.0)
        assert not ros.set(plant, "run_mode", "realtime").successful
        # sensor noise and the controller's front end: out of range / read-only, with reasons
        for client, name, text, word in (
                (plant, "sensor.pressure_noise_std", "-1.0", "out of range"),
                (plant, "sensor.seed", "3", "read-only"),
                (ctl, "delay_compensation", "1", "read-only"),
                (ctl, "delay_compensation_gain", "0.0", "out of range"),
                (ctl, "delay_compensation_adaptation", "-0.1", "out of range"),
                (ctl, "velocity_observer.bandwidth", "-5.0", "out of range")):
            result = ros.set(client, name, text)
            assert not result.successful and name in result.reason and word in result.reason, \
                (name, result.reason)
        assert ros.set(plant, "sensor.pressure_noise_std", "20000.0").successful  # live noise
    finally:
        ros.close()
        codes = graph.stop()
    # interrupted (130), or ended a moment earlier because the peer had just left (3)
    assert set(codes) == {"reference_gen", "ppc_controller", "hydraulic_plant"}
    assert all(code in (130, 3) for code in codes.values()), (codes, graph.logs())
    assert "run interrupted: samples=" in graph.log("hydraulic_plant") or \
        "run stopped: samples=" in graph.log("hydraulic_plant")
    assert "Traceback" not in graph.logs()
