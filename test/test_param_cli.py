"""scripts/param.sh (ros2 param get/set/describe/list without ros2cli) against a live node."""
import subprocess
import sys

import pytest

from nodes.node_process import NodeProcess, child_env
from ros_helpers import allocate_domain_id

pytestmark = pytest.mark.graph

NODE = "param_cli_target"


@pytest.fixture(scope="module")
def target():
    lease = allocate_domain_id()
    proc = NodeProcess("param_node.py", ["-r", f"__node:={NODE}"], lease.domain_id)
    proc.wait_ready()
    yield lease.domain_id
    proc.stop()
    lease.release()


def cli(domain_id, *args):
    return subprocess.run([sys.executable, "-m", "axis_runtime.param_cli", *args], env=child_env(domain_id),
                          capture_output=True, text=True, timeout=60)


def test_set_integer_for_double_then_get(target):
    proc = cli(target, "set", f"/{NODE}", "k1", "500")
    assert proc.returncode == 0 and "successful" in proc.stdout, proc.stdout + proc.stderr
    proc = cli(target, "get", f"/{NODE}", "k1")
    assert proc.returncode == 0 and proc.stdout.strip() == "double value is: 500.0"


def test_refused_value_prints_the_reason_and_exits_1(target):
    proc = cli(target, "set", f"/{NODE}", "k1", "-3")
    assert proc.returncode == 1 and "k1" in proc.stdout and "out of range" in proc.stdout


def test_describe_shows_unit_range_and_read_only(target):
    proc = cli(target, "describe", f"/{NODE}", "sample_time")
    assert proc.returncode == 0
    assert "[s]" in proc.stdout and "Read only: True" in proc.stdout and "Min value" in proc.stdout


def test_list_names_every_declared_parameter(target):
    proc = cli(target, "list", f"/{NODE}")
    assert proc.returncode == 0 and "  phi1_final" in proc.stdout.splitlines()


def test_absent_node_is_a_clear_error(target):
    proc = cli(target, "get", "/no_such_node", "k1", "--timeout", "1")
    assert proc.returncode == 2 and "no_such_node" in proc.stderr


def test_a_hint_fed_back_ends_the_circle(target):
    """The text ros2 param set sends for 1e31 is refused with a suggestion; fed back as
    typed, the suggestion is read as the double (a range refusal, no further suggestion).
    Accepted suggestions: test_hostile_input."""
    proc = cli(target, "set", f"/{NODE}", "theta_max_1", "'1e31'")  # a text, as ros2cli sends
    assert proc.returncode == 1 and "write 1.0e+31)" in proc.stdout, proc.stdout
    suggestion = proc.stdout.rsplit("write ", 1)[1].split(")")[0]
    proc = cli(target, "set", f"/{NODE}", "theta_max_1", suggestion)
    assert proc.returncode == 1 and "= 1e+31 is out of range: must be <= 1e+30" in proc.stdout
    assert "write" not in proc.stdout, proc.stdout


def test_a_value_that_is_no_parameter_is_one_line_before_any_call(target):
    proc = cli(target, "set", f"/{NODE}", "k1", "[1, a]")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "not a ROS parameter value" in proc.stderr
