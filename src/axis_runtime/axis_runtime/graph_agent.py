"""The graph agent: one DDS participant, there from a run's start, that serves lifecycle.sh and
param.sh while the run goes on, so that they join no new participant into a running graph.

Why. rmw_fastrtps gives every participant under LOCALHOST discovery a shared-memory and a UDP
transport. The first message a participant sends to a newly discovered one opens that one's
shared-memory port, and the opening checks the port's health: it passes once every listener
of the port has woken since the last check (a listener wakes on data, or every
``healthy_check_timeout / 3`` = 333 ms), else the opener sleeps 333 ms and checks again,
holding its participant's send lock meanwhile (Fast DDS ``SharedMemGlobal::Port::healthy_check``,
``RTPSParticipantImpl::sendSync``; upstream issue eProsima/Fast-DDS#6535). So a tool that joins a
realtime graph stalls any node of it, the plant's loop or a controller's reception, for up to a
third of a second: docs/NODES.md, "Tools beside a running graph". The agent joins before the
first sample; a tool call is a new node inside its participant (new endpoints over ports long
open), not a new participant.

Main entries: :func:`forward` (the tools' side: run a call through the agent of this
``ROS_DOMAIN_ID`` if one serves it, else ``None``) and :func:`main` (the agent's process,
``ros2 run axis_runtime graph_agent``; the launcher starts it first). The socket: an abstract
Unix socket named after the domain (:func:`address`), only this user's processes served.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import struct
import sys
import time

__all__ = ["address", "forward", "serve", "main", "READY", "TOOLS", "OFF_ENV"]

#: the agent's line once it serves (the launcher waits for it)
READY = "graph agent ready"
#: ``AXIS_GRAPH_AGENT=off``: the tools never use an agent (each joins with its own participant)
OFF_ENV = "AXIS_GRAPH_AGENT"
#: the tools an agent runs: name -> (module, function, program name)
TOOLS = {"lifecycle": ("axis_runtime.lifecycle_cli", "run", "lifecycle.sh"),
         "param": ("axis_runtime.param_cli", "run", "param.sh")}
_CONNECT_S = 1.0  # a tool's wait for the agent to accept
_REPLY_S = 600.0  # ... and for its answer (a tool's own --timeout bounds the call)


def address(domain: str | None = None) -> bytes:
    """The abstract socket name of the agent of ``domain`` (default: ``ROS_DOMAIN_ID``, 0)."""
    domain = domain if domain is not None else (os.environ.get("ROS_DOMAIN_ID") or "0")
    return b"\0axis-graph-agent-" + domain.strip().encode()


def forward(tool: str, argv: list[str]) -> int | None:
    """Run ``tool`` (a key of :data:`TOOLS`) with ``argv`` in this domain's agent: its output
    written here, its exit status returned. ``None``: no agent serves this domain (or
    :data:`OFF_ENV` is ``off``); the caller runs the tool itself."""
    if os.environ.get(OFF_ENV, "").lower() == "off":
        return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.settimeout(_CONNECT_S)
        try:
            sock.connect(address())
        except OSError:
            return None
        sock.settimeout(_REPLY_S)
        sock.sendall(json.dumps({"tool": tool, "argv": list(argv)}).encode() + b"\n")
        reply = _read_all(sock)
    except OSError as exc:
        print(f"{TOOLS[tool][2]}: error: the graph agent did not answer ({exc})",
              file=sys.stderr)
        return 2
    finally:
        sock.close()
    try:
        answer = json.loads(reply)
        code, out, err = int(answer["code"]), str(answer["stdout"]), str(answer["stderr"])
    except (ValueError, KeyError, TypeError):
        print(f"{TOOLS[tool][2]}: error: the graph agent ended during the call",
              file=sys.stderr)
        return 2
    sys.stdout.write(out)
    sys.stderr.write(err)
    return code


def _read_all(sock: socket.socket) -> bytes:
    chunks = []
    while chunk := sock.recv(65536):
        chunks.append(chunk)
    return b"".join(chunks)


def _peer_uid(conn: socket.socket) -> int:
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return struct.unpack("3i", creds)[1]


def _run_tool(request: dict) -> dict:
    """One call: the tool's exit status and what it printed."""
    import importlib

    from .cli import run_cli

    tool, argv = request.get("tool"), request.get("argv")
    if tool not in TOOLS or not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
        return {"code": 2, "stdout": "", "stderr": f"graph agent: error: bad request {tool!r}\n"}
    module, function, prog = TOOLS[tool]
    body = getattr(importlib.import_module(module), function)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = run_cli(prog, body, argv)
        except SystemExit as done:  # argparse: --help, a refused argument
            code = done.code if isinstance(done.code, int) else (0 if done.code is None else 2)
    return {"code": int(code or 0), "stdout": out.getvalue(), "stderr": err.getvalue()}


class _Stop(Exception):
    """SIGINT/SIGTERM while the agent waits for a call."""


def serve(server: socket.socket, stop, state: dict) -> None:
    """Answer calls one at a time until ``stop()`` is true (checked every 0.5 s);
    ``state["busy"]`` is true while a call is served, ``state["served"]`` counts them."""
    server.settimeout(0.5)
    while not stop():
        try:
            conn, _ = server.accept()
        except socket.timeout:
            continue
        state["busy"] = True
        try:
            state["served"] += _answer(conn)
        finally:
            state["busy"] = False


def _answer(conn: socket.socket) -> int:
    """One connection: 1 when a call was served."""
    with conn:
        conn.settimeout(10.0)
        try:
            if _peer_uid(conn) != os.getuid():
                conn.sendall(json.dumps({"code": 2, "stdout": "", "stderr":
                                         "graph agent: error: another user's process\n"})
                             .encode())
                return 0
            line = conn.makefile("rb").readline()
            t0 = time.monotonic()
            try:
                request = json.loads(line)
            except ValueError:
                request = {}
            request = request if isinstance(request, dict) else {}
            reply = _run_tool(request)
            conn.sendall(json.dumps(reply).encode())
        except OSError as exc:  # the tool went away: its call is done anyway
            print(f"graph agent: a call ended early ({exc})", flush=True)
            return 0
        words = " ".join(str(a) for a in (request.get("argv") or [])[:6])
        print(f"graph agent: served {request.get('tool')} {words} -> {reply['code']} "
              f"({time.monotonic() - t0:.3f} s)", flush=True)
        return 1


def main(argv: list[str] | None = None) -> int:
    """The agent's process: its participant, then calls until SIGINT/SIGTERM or the
    launcher's end. Exit 0; 0 too when another agent already serves the domain (said)."""
    from .cli import Parser, host_ros

    argv = sys.argv[1:] if argv is None else list(argv)
    ours = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    Parser(prog="graph_agent", description="One DDS participant in the graph of this "
           "ROS_DOMAIN_ID that runs lifecycle.sh and param.sh calls, so that they join no new "
           "participant into a running graph (launch.sh starts it). Serves until SIGINT or "
           "SIGTERM, or the launcher's end; docs/NODES.md, \"Tools beside a running "
           "graph\".").parse_args(ours)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from axis_common.node_support import arm_parent_death

    os.environ[OFF_ENV] = "off"  # a tool run here never forwards (to this very agent)
    stopped: list[int] = []
    state = {"busy": False, "served": 0}

    def on_signal(signum, _frame) -> None:  # idle: at once (the launcher waits for the end)
        stopped.append(signum)
        if not state["busy"]:
            raise _Stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    arm_parent_death()
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        server.bind(address())
    except OSError:
        print(f"graph agent: another agent serves ROS_DOMAIN_ID="
              f"{os.environ.get('ROS_DOMAIN_ID') or '0'}; not started", flush=True)
        return 0
    server.listen(8)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    host_ros()
    node = rclpy.create_node("graph_agent", start_parameter_services=False)  # discovered now
    print(f"{READY} (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID') or '0'}, pid "
          f"{os.getpid()})", flush=True)
    try:
        import importlib

        for module, _, _ in TOOLS.values():  # now, not in the first call
            importlib.import_module(module)
        serve(server, lambda: bool(stopped), state)
    except _Stop:
        pass
    finally:
        server.close()
        node.destroy_node()
    print(f"graph agent: {state['served']} call(s) served; stopping", flush=True)
    sys.stdout.flush()
    os._exit(0)  # the context is dropped with the process, as the tools' own (lifecycle_cli)


if __name__ == "__main__":
    main()
