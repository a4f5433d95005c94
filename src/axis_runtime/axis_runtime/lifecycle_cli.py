"""``scripts/lifecycle.sh``: what ``ros2 lifecycle nodes/get/list/set`` do, without ros2cli.

    scripts/lifecycle.sh set /axis/ppc_controller deactivate
    scripts/lifecycle.sh bringup /axis/hydraulic_plant /axis/ppc_controller

``bringup`` configures every node named, in order, then activates them in order (what
``launch.sh --managed`` runs). ``switch OLD NEW`` deactivates the controller OLD and activates
NEW right after (both services reached first, so the gap is one round trip: NEW's bumpless
start begins from OLD's last command).

Main entry: :func:`main` (:func:`run` without ending the process). The standard lifecycle
services of a managed node (``~/get_state``, ``~/get_available_transitions``,
``~/change_state``; lifecycle_msgs). ``set`` checks the transition against the node's
available ones first (an unknown or unavailable transition is refused with the ones there
are), sends it once, and on a refusal prints the reason the node logged (read from
/rosout). Exit statuses: 0 done, 1 the node refused, 2 bad input or no answer.
docs/NODES.md, "Managed nodes".
"""
from __future__ import annotations

import os
import sys
import time

from axis_common.lifecycle import TRANSITIONS

from .cli import Parser, fail, ros_init, ros_shutdown, run_cli
from .param_cli import answer, check_node_name, timeout_arg

_PROG = "lifecycle.sh"
_REASON_WAIT_S = 1.0  # after a refusal: how long to wait for the node's log line


class _Session:
    """A client node, its executor and the /rosout lines of one target node."""

    made: list[str] = []  # the targets of the sessions of this process (unique node names)

    def __init__(self, target: str, timeout_s: float, init: bool = True) -> None:
        import rclpy
        from rcl_interfaces.msg import Log
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        if init:
            ros_init()
        self.node = rclpy.create_node(f"lifecycle_cli_{os.getpid()}_{len(_Session.made)}",
                                      start_parameter_services=False)
        _Session.made.append(target)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.target, self.timeout_s = target, timeout_s
        logger = target.lstrip("/").replace("/", ".")
        self.lines: list[str] = []
        self.node.create_subscription(
            Log, "/rosout", lambda m: self.lines.append(m.msg) if m.name == logger else None,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def call(self, srv_type, name: str, request, once: bool = False):
        """The answer of ``target/name``; sent again every 0.5 s (a new client's first
        answers can be lost) unless ``once`` (a state change is sent one time only)."""
        client = self.node.create_client(srv_type, f"{self.target}/{name}")
        if not client.wait_for_service(timeout_sec=self.timeout_s):
            raise TimeoutError(f"node '{self.target}' offers no {name} service (is it running, "
                               f"a managed node, same ROS_DOMAIN_ID?)")
        # param_cli.answer sends again every resend_s: once = a resend period of the timeout
        return answer(lambda: client.call_async(request), self.executor, self.timeout_s,
                      self.target, resend_s=self.timeout_s if once else 0.5)

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState
        return self.call(GetState, "get_state", GetState.Request()).current_state.label

    def available(self) -> list[str]:
        from lifecycle_msgs.srv import GetAvailableTransitions
        answer = self.call(GetAvailableTransitions, "get_available_transitions",
                           GetAvailableTransitions.Request())
        return [t.transition.label for t in answer.available_transitions]

    def reason(self) -> str:
        """The node's "... refused: REASON" line, waited for up to ``_REASON_WAIT_S``."""
        deadline = time.monotonic() + _REASON_WAIT_S
        while time.monotonic() < deadline:
            for line in self.lines:
                if " refused: " in line:
                    return line
            self.executor.spin_once(timeout_sec=0.05)
        return "the node gave no reason on /rosout"

    def destroy(self) -> None:
        """Its executor shut down, its node destroyed (a graph agent runs many sessions)."""
        self.executor.shutdown()
        self.node.destroy_node()

    def close(self) -> None:
        self.destroy()
        ros_shutdown()


def _set(session: _Session, transition: str, quiet: bool = False) -> int:
    from lifecycle_msgs.srv import ChangeState

    state = session.state()  # also proves the response path before the one-time request
    available = session.available()
    if transition not in available:
        there = ", ".join(t for t in available if t in TRANSITIONS) or "none"
        return fail(_PROG, f"'{transition}' is not available for {session.target} in state "
                           f"'{state}' (available: {there})", 1)
    request = ChangeState.Request()
    request.transition.label = transition
    if session.call(ChangeState, "change_state", request, once=True).success:
        print(f"{session.target}: {transition}: {state} -> {session.state()}" if quiet
              else "Transitioning successful", flush=True)
        return 0
    print(f"{session.target}: {transition} failed: {session.reason()}" if quiet
          else f"Transitioning failed: {session.reason()}", flush=True)
    return 1


def _switch(targets: list[str], timeout_s: float) -> int:
    """deactivate ``targets[0]``, then at once activate ``targets[1]``."""
    old, new = (_Session(t, timeout_s, init=i == 0) for i, t in enumerate(targets))
    try:
        for session, wanted in ((old, "deactivate"), (new, "activate")):
            session.state()
            if wanted not in session.available():
                return fail(_PROG, f"'{wanted}' is not available for {session.target} in state "
                                   f"'{session.state()}'", 1)
        return _set(old, "deactivate", quiet=True) or _set(new, "activate", quiet=True)
    except TimeoutError as exc:
        return fail(_PROG, str(exc))
    finally:
        for session in (old, new):
            session.destroy()
        ros_shutdown()


def _bringup(targets: list[str], timeout_s: float) -> int:
    """configure each node of ``targets`` (unless past it), then activate each, in order."""
    sessions = [_Session(t, timeout_s, init=i == 0) for i, t in enumerate(targets)]
    try:
        for transition, before in (("configure", "unconfigured"), ("activate", "inactive")):
            for session in sessions:
                if session.state() == before:
                    code = _set(session, transition, quiet=True)
                    if code:
                        return code
        return 0
    except TimeoutError as exc:
        return fail(_PROG, str(exc))
    finally:
        for session in sessions:
            session.destroy()
        ros_shutdown()


def _nodes(timeout_s: float) -> int:
    """Every node of the graph with a ``~/change_state`` service (after discovery)."""
    import rclpy

    ros_init()
    node = rclpy.create_node("lifecycle_cli", start_parameter_services=False)
    try:
        time.sleep(min(timeout_s, 1.0))  # discovery
        names = sorted(name for name, types in node.get_service_names_and_types()
                       if name.endswith("/change_state")
                       and "lifecycle_msgs/srv/ChangeState" in types)
        print("\n".join(n[:-len("/change_state")] for n in names))
        return 0
    finally:
        node.destroy_node()
        ros_shutdown()


def run(argv=None) -> int:
    """The tool's work: its exit status (:func:`main` ends the process with it)."""
    ap = Parser(prog=_PROG, description=__doc__.split("\n")[0])
    ap.add_argument("verb", choices=("nodes", "get", "list", "set", "bringup", "switch"))
    ap.add_argument("node", nargs="?", help="fully qualified node name, e.g. /axis/ppc_controller")
    ap.add_argument("transition", nargs="*",
                    help=f"set: one of {', '.join(TRANSITIONS)}; bringup: more node names; "
                    f"switch: the controller to activate")
    ap.add_argument("--timeout", type=timeout_arg, default=5.0, help="seconds to wait for the node")
    args = ap.parse_args(argv)
    if args.verb == "nodes":
        return _nodes(args.timeout)
    if not args.node:
        ap.error(f"'{args.verb}' needs a node name")
    names = [args.node] + (args.transition if args.verb in ("bringup", "switch") else [])
    for name in names:
        problem = check_node_name(name)
        if problem:
            return fail(_PROG, problem)
    if args.verb == "bringup":
        return _bringup(["/" + n.lstrip("/") for n in names], args.timeout)
    if args.verb == "switch":
        if len(names) != 2:
            ap.error("'switch' needs two controllers: the active one, then the one to activate")
        return _switch(["/" + n.lstrip("/") for n in names], args.timeout)
    if args.verb == "set":
        if len(args.transition) != 1:
            ap.error("'set' needs one transition")
        args.transition = args.transition[0]
        if args.transition not in TRANSITIONS:
            return fail(_PROG, f"unknown transition '{args.transition}' (one of "
                               f"{', '.join(TRANSITIONS)})")
    elif args.transition:
        ap.error(f"'{args.verb}' takes a node name only")
    session = _Session("/" + args.node.lstrip("/"), args.timeout)
    try:
        if args.verb == "get":
            print(session.state())
            return 0
        if args.verb == "list":
            print("\n".join(f"- {t}" for t in session.available()))
            return 0
        return _set(session, args.transition)
    except TimeoutError as exc:
        return fail(_PROG, str(exc))
    finally:
        session.close()


def main(argv=None) -> None:
    """The console script: :func:`run`, then the process ends at once with its status.

    A transition is often sent to a running realtime graph (``switch``, ``bringup`` just
    before the run's first sample): the interpreter's and rclpy's teardown (about 0.2 s of
    CPU here) would compete with the graph's nodes right then. The client's participant is
    dropped instead of deleted; its peers forget it when its lease ends. While a launched
    graph runs, the call goes through its graph agent (axis_runtime.graph_agent).
    """
    from .graph_agent import forward

    args = sys.argv[1:] if argv is None else list(argv)
    code = forward("lifecycle", args)
    if code is None:  # no graph agent serves this domain: this process joins it
        code = run_cli(_PROG, run, args)
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(code)


if __name__ == "__main__":
    main()
