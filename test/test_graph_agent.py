"""The graph agent (axis_runtime.graph_agent): param.sh and lifecycle.sh run inside its
participant when it serves the domain, with the output and status of a direct call.

Why it exists (a tool that joins a running realtime graph stalls a node for up to 1/3 s):
docs/NODES.md, "Tools beside a running graph"; the launcher starts it (test_lifecycle's
realtime case runs its calls through it).
"""
import signal
import subprocess
import sys
import time

import pytest

from nodes.node_process import NodeProcess, child_env
from ros_helpers import allocate_domain_id

pytestmark = pytest.mark.graph

NODE = "agent_target"
READY = "graph agent ready"


def _agent(domain_id: int, log_path) -> subprocess.Popen:
    log = open(log_path, "w")
    proc = subprocess.Popen([sys.executable, "-m", "axis_runtime.graph_agent"],
                            env=child_env(domain_id), stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    while READY not in log_path.read_text() and proc.poll() is None:
        assert time.monotonic() < deadline, log_path.read_text()
        time.sleep(0.05)
    return proc


def _tool(domain_id: int, module: str, *args: str, direct: bool = False):
    env = child_env(domain_id)
    if direct:
        env["AXIS_GRAPH_AGENT"] = "off"
    return subprocess.run([sys.executable, "-m", f"axis_runtime.{module}", *args], env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A parameter node and an agent on one domain: (domain id, the agent's log path)."""
    lease = allocate_domain_id()
    target = NodeProcess("param_node.py", ["-r", f"__node:={NODE}"], lease.domain_id)
    target.wait_ready()
    log_path = tmp_path_factory.mktemp("agent") / "graph_agent.log"
    agent = _agent(lease.domain_id, log_path)
    yield lease.domain_id, log_path, agent
    if agent.poll() is None:
        agent.kill()
    target.stop()
    lease.release()


CALLS = [("param_cli", "set", f"/{NODE}", "k1", "500"),
         ("param_cli", "get", f"/{NODE}", "k1"),
         ("param_cli", "set", f"/{NODE}", "k1", "-3"),          # refused by the node: 1
         ("param_cli", "get", f"/{NODE}", "k1", "--timeout", "bad"),  # bad flag: 2
         ("param_cli", "describe", f"/{NODE}", "sample_time"),
         ("lifecycle_cli", "set", f"/{NODE}", "fly"),            # unknown transition: 2
         ("lifecycle_cli", "get", f"/{NODE}", "--timeout", "1")]  # not a managed node: 2


@pytest.mark.parametrize("call", CALLS, ids=lambda c: "-".join(c[:2] + c[3:4]))
def test_a_call_through_the_agent_prints_and_ends_as_a_direct_one(served, call):
    domain_id, log_path, _ = served
    module, *args = call
    before = log_path.read_text().count("graph agent: served")
    via = _tool(domain_id, module, *args)
    direct = _tool(domain_id, module, *args, direct=True)
    assert (via.returncode, via.stdout, via.stderr) == \
        (direct.returncode, direct.stdout, direct.stderr)
    assert "Traceback" not in via.stderr
    # it went through the agent (the direct call did not): one more line in its log
    assert log_path.read_text().count("graph agent: served") == before + 1
    assert f"-> {via.returncode} " in log_path.read_text().splitlines()[-1]


def test_a_second_agent_on_the_domain_says_so_and_the_agent_ends_on_sigterm(served, tmp_path):
    domain_id, log_path, agent = served
    second = subprocess.run([sys.executable, "-m", "axis_runtime.graph_agent"],
                            env=child_env(domain_id), capture_output=True, text=True, timeout=60)
    assert second.returncode == 0 and "another agent serves" in second.stdout, second
    agent.send_signal(signal.SIGTERM)
    assert agent.wait(timeout=10) == 0
    assert "call(s) served; stopping" in log_path.read_text()
    # with no agent left, a tool joins by itself again: same answer, nothing new in the log
    lines = log_path.read_text()
    proc = _tool(domain_id, "param_cli", "get", f"/{NODE}", "k1")
    assert proc.returncode == 0 and "value is:" in proc.stdout, proc.stderr
    assert log_path.read_text() == lines
