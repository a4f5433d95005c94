"""ROS parameters from the declarations: real node process, real DDS, the ``ros2 param`` path.

The node under test is ``test/nodes/param_node.py`` (the controller's ``CONTROLLER_CORE`` group
declared with ``declare_group`` + ``LiveParameters``, served from a ``LeanWaiter`` loop). This
process talks to it with ``rclpy.parameter_client.AsyncParameterClient`` exactly as
``ros2 param set /node name value`` does: the value text goes through ``yaml.safe_load``
(``500`` is an INTEGER, ``5.0e-4`` a DOUBLE, ``5e-4`` a string) and is sent to the
``SetParameters`` service.
"""
from __future__ import annotations

import json
import math
import sys

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from axis_common.ros_params import EXIT_BAD_PARAMETERS, descriptor_for  # noqa: E402
from axis_runtime.param_cli import wait_until_answering  # noqa: E402
from ppc_controller.parameters import CONTROLLER_CORE  # noqa: E402
from ros_helpers import allocate_domain_id  # noqa: E402

from nodes.node_process import NodeProcess  # noqa: E402

pytestmark = pytest.mark.graph

NODE = "ctrl_params_under_test"
TYPE_OF = {"double": ParameterType.PARAMETER_DOUBLE, "integer": ParameterType.PARAMETER_INTEGER,
           "string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL}


class Ros:
    """A private rclpy context in this test process plus helpers that wait on futures."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node("param_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def client(self, node_name: str) -> AsyncParameterClient:
        client = AsyncParameterClient(self.node, node_name)
        assert wait_until_answering(client, self.executor, 20.0), f"{node_name} does not answer"
        return client

    def call(self, future, timeout_s: float = 10.0):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        assert future.done(), "parameter service did not answer"
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def domain_id():
    lease = allocate_domain_id()
    yield lease.domain_id
    lease.release()


@pytest.fixture(scope="module")
def ros(domain_id):
    r = Ros(domain_id)
    yield r
    r.close()


@pytest.fixture(scope="module")
def node(domain_id):
    proc = NodeProcess("param_node.py", ["-r", f"__node:={NODE}"], domain_id)
    proc.wait_ready()
    yield proc
    assert proc.stop() == 0, proc.stderr_text


@pytest.fixture(scope="module")
def client(ros, node):
    return ros.client(f"/{NODE}")


def param_set(ros, client, name: str, text: str):
    """``ros2 param set /NODE name text``: yaml.safe_load of the text, then SetParameters."""
    value = yaml.safe_load(text)
    response = ros.call(client.set_parameters([Parameter(name, value=value)]))
    assert len(response.results) == 1
    return response.results[0]


def param_get(ros, client, name: str):
    response = ros.call(client.get_parameters([name]))
    return response.values[0]


# ----------------------------------------------------------------------------- live updates
def test_integer_for_a_double_is_accepted_and_stored_as_double(ros, client, node):
    before = param_get(ros, client, "k1").double_value
    assert before != 650.0
    result = param_set(ros, client, "k1", "650")  # yaml: INTEGER 650
    assert result.successful, result.reason
    value = param_get(ros, client, "k1")
    assert value.type == ParameterType.PARAMETER_DOUBLE
    assert value.double_value == 650.0
    # applied by the loop between two samples, via take_pending -> on_change
    line = node.wait_for(lambda s: s.startswith("{") and "revision" in s, 10.0)
    applied = json.loads(line)
    assert applied["changed"] == ["k1"] and applied["values"]["k1"] == 650.0
    assert applied["revision"] >= 1
    assert node.wait_for_stderr(f"parameter k1: {before!r} -> 650.0 1/s"), node.stderr  # logged


def test_out_of_range_is_refused_and_the_value_stays(ros, client):
    before = param_get(ros, client, "k1").double_value
    result = param_set(ros, client, "k1", "-5")
    assert not result.successful
    assert "'k1'" in result.reason and "range" in result.reason, result.reason
    assert param_get(ros, client, "k1").double_value == before


def test_zero_is_refused_for_an_exclusive_lower_bound(ros, client):
    result = param_set(ros, client, "k1", "0.0")
    assert not result.successful and "'k1'" in result.reason and "> 0.0" in result.reason


@pytest.mark.parametrize("text", ["abc", "true", "[1.0, 2.0]", ".nan", ".inf"])
def test_wrong_type_or_non_finite_is_refused(ros, client, text):
    before = param_get(ros, client, "k2")
    result = param_set(ros, client, "k2", text)
    assert not result.successful
    assert "'k2'" in result.reason, result.reason
    after = param_get(ros, client, "k2")
    assert after.type == ParameterType.PARAMETER_DOUBLE
    assert after.double_value == before.double_value


def test_yaml_exponent_without_dot_gets_a_hint(ros, client):
    result = param_set(ros, client, "phi1_initial", "5e-4")  # yaml 1.1: a string
    assert not result.successful
    assert "'phi1_initial'" in result.reason and "5.0e-4" in result.reason, result.reason


def test_inconsistent_value_is_refused_naming_both(ros, client):
    initial = param_get(ros, client, "phi1_initial").double_value
    before = param_get(ros, client, "phi1_final").double_value
    result = param_set(ros, client, "phi1_final", repr(initial * 1.5))
    assert not result.successful
    assert "phi1_final" in result.reason and "phi1_initial" in result.reason, result.reason
    assert param_get(ros, client, "phi1_final").double_value == before


def test_consistent_atomic_change_is_accepted_together(ros, client, node):
    future = client.set_parameters_atomically([Parameter("phi1_initial", value=1e-3),
                                               Parameter("phi1_final", value=6e-4)])
    result = ros.call(future).result
    assert result.successful, result.reason
    line = node.wait_for(lambda s: s.startswith("{") and "phi1_final" in s, 10.0)
    applied = json.loads(line)
    assert applied["changed"] == ["phi1_final", "phi1_initial"]  # one snapshot, both names
    assert param_get(ros, client, "phi1_initial").double_value == 1e-3


@pytest.mark.parametrize("name,text", [("sample_time", "0.001"), ("controller_type", "aac")])
def test_read_only_is_refused_by_rclpy(ros, client, name, text):
    before = param_get(ros, client, name)
    result = param_set(ros, client, name, text)
    assert not result.successful
    assert result.reason == f"Trying to set a read-only parameter: {name}."
    assert param_get(ros, client, name) == before


def test_undeclaring_is_refused(ros, client):
    response = ros.call(client.delete_parameters(["k3"]))
    assert not response.results[0].successful
    assert "'k3'" in response.results[0].reason
    assert param_get(ros, client, "k3").type == ParameterType.PARAMETER_DOUBLE


def test_unknown_parameter_is_refused(ros, client):
    result = param_set(ros, client, "k_1", "3.0")
    assert not result.successful
    assert "'k_1' is not declared" in result.reason and "'k1'" in result.reason, result.reason


# ----------------------------------------------------------------------------- descriptors
def test_descriptors_agree_with_the_declarations(ros, client):
    names = CONTROLLER_CORE.names()
    listed = ros.call(client.list_parameters()).result.names
    assert set(names) <= set(listed)
    descriptors = ros.call(client.describe_parameters(names)).descriptors
    assert [d.name for d in descriptors] == names
    for spec, d in zip(CONTROLLER_CORE.specs, descriptors):
        assert d.type == TYPE_OF[spec.type_name], spec.name
        assert d.read_only == spec.read_only, spec.name
        assert d.description == spec.full_description(), spec.name
        assert not d.dynamic_typing
        if spec.unit:
            assert f"[{spec.unit}]" in d.description
        if spec.type_name == "double" and spec.min is not None:
            (rng,) = d.floating_point_range
            assert (rng.from_value, rng.to_value, rng.step) == (spec.min, spec.max, 0.0)
        if spec.choices:
            assert all(c in d.additional_constraints for c in spec.choices)
        assert d.additional_constraints == descriptor_for(spec).additional_constraints


def test_descriptor_examples(ros, client):
    k1, ts, law = ros.call(client.describe_parameters(
        ["k1", "sample_time", "controller_type"])).descriptors
    assert k1.floating_point_range[0].from_value == 0.0
    assert k1.floating_point_range[0].to_value == 1e30
    assert "[1/s]" in k1.description and not k1.read_only
    assert "excluded" in k1.additional_constraints
    assert ts.read_only and "[s]" in ts.description
    assert (ts.floating_point_range[0].from_value, ts.floating_point_range[0].to_value) == \
        (1e-5, 1e-2)
    from ppc_controller.registry import LAWS
    assert law.read_only and law.additional_constraints == "one of: " + ", ".join(LAWS)


@pytest.mark.unit
def test_one_sided_and_infinite_bounds_are_valid_ros_ranges():
    from axis_common.paramspec import ParamSpec

    lower_only = descriptor_for(ParamSpec("x", 1.0, "m", "x", min=0.0))
    (rng,) = lower_only.floating_point_range
    assert rng.from_value == 0.0 and rng.to_value == sys.float_info.max
    counts = descriptor_for(ParamSpec("n", 2, "1", "n", min=1, max=1000))
    assert (counts.integer_range[0].from_value, counts.integer_range[0].to_value) == (1, 1000)
    assert counts.floating_point_range == []
    assert not math.isinf(rng.to_value)


# ----------------------------------------------------------------------------- parameter files
def _write_params(tmp_path, node_name: str, values: dict) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({node_name: {"ros__parameters": values}}))
    return str(path)


def test_params_file_is_loaded_and_validated(tmp_path, domain_id, ros):
    name = "ctrl_params_file_ok"
    path = _write_params(tmp_path, name, {"k1": 123, "controller_type": "aac",
                                          "phi1_initial": 5e-3})
    proc = NodeProcess("param_node.py", ["-r", f"__node:={name}", "--params-file", path],
                       domain_id)
    try:
        startup = json.loads(proc.wait_for(lambda s: s.startswith('{"startup"'), 30.0))["startup"]
        assert startup == {"k1": 123.0, "controller_type": "aac", "phi1_initial": 5e-3}
        proc.wait_ready()
        client = ros.client(f"/{name}")
        k1 = param_get(ros, client, "k1")
        assert k1.type == ParameterType.PARAMETER_DOUBLE and k1.double_value == 123.0
        assert param_get(ros, client, "controller_type").string_value == "aac"
    finally:
        assert proc.stop() == 0, proc.stderr_text


def test_exponent_without_dot_in_a_params_file_is_a_double(tmp_path, domain_id):
    # rcl's YAML parser, unlike yaml.safe_load, reads 5e-3 as a double (above the default
    # phi1_final, so the value is valid)
    name = "ctrl_params_file_exp"
    path = tmp_path / "params.yaml"
    path.write_text(f"{name}:\n  ros__parameters:\n    phi1_initial: 5e-3\n")
    proc = NodeProcess("param_node.py", ["-r", f"__node:={name}", "--params-file", str(path)],
                       domain_id)
    try:
        startup = json.loads(proc.wait_for(lambda s: s.startswith('{"startup"'), 30.0))["startup"]
        assert startup["phi1_initial"] == 5e-3
    finally:
        proc.stop()


@pytest.mark.parametrize("values,names", [
    ({"k1": -5.0}, ["k1"]),
    ({"k2": "fast"}, ["k2"]),
    ({"controller_type": "lqr"}, ["controller_type"]),
    ({"phi1_final": 1e-2}, ["phi1_final", "phi1_initial"]),  # above any sensible Phi_10
    ({"sample_time": 1.0}, ["sample_time"]),
])
def test_invalid_params_file_exits_with_status_2(tmp_path, domain_id, values, names):
    name = "ctrl_params_file_bad"
    path = _write_params(tmp_path, name, values)
    proc = NodeProcess("param_node.py", ["-r", f"__node:={name}", "--params-file", path],
                       domain_id)
    rc = proc.wait_exit(60.0)
    assert rc == EXIT_BAD_PARAMETERS, proc.stderr_text
    assert "Traceback" not in proc.stderr_text
    for n in names:
        assert f"'{n}'" in proc.stderr_text, proc.stderr_text
    assert "READY" not in proc.stdout
