"""``scripts/param.sh``: what ``ros2 param get/set/describe/list`` do, for machines without ros2cli.

    scripts/param.sh set /axis/ppc_controller k1 500

Main entry: :func:`main`. Values are read with the project's number grammar
(:mod:`axis_common.numbers`; docs/PARAMETERS.md): YAML 1.1 as ``ros2 param set`` reads them,
and ``5e-4`` / ``1e31`` as doubles too; they are sent with rclpy's ``AsyncParameterClient``.
Exit codes: docs/ARCHITECTURE.md, "The path of one parameter".
"""
from __future__ import annotations

import argparse
import sys

from axis_common.paramspec import show_value
from axis_common.yaml_io import YamlError, read_number, read_value

from .cli import Parser, fail, ros_init, ros_shutdown, run_cli

_TYPE_NAMES = {1: "bool", 2: "integer", 3: "double", 4: "string", 5: "byte array", 6: "bool array",
               7: "integer array", 8: "double array", 9: "string array"}


def _value(pv):
    from rclpy.parameter import parameter_value_to_python
    return parameter_value_to_python(pv)


def check_node_name(name: str) -> str | None:
    """Why ``name`` (made absolute) is not a valid fully qualified node name, or None."""
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name

    namespace, _, node = ("/" + name.lstrip("/")).rpartition("/")
    try:
        validate_namespace(namespace or "/")
        validate_node_name(node)
    except NameValidationException as exc:  # rclpy's text: reason, then the name marked
        reason = str(exc).splitlines()[0].rstrip(":").split(": ", 1)[-1]
        return f"'{name}' is not a valid node name: {reason}"
    return None


def wait_until_answering(client, executor, timeout_s: float, probe_s: float = 0.5) -> bool:
    """True once ``client``'s node has answered a request, within ``timeout_s``.

    ``AsyncParameterClient.wait_for_services`` is true once this side sees the service's
    request reader and response writer; the service's side may not yet have matched this
    client's response reader. Fast DDS then waits only briefly before it drops the response
    ("client will not receive response"), so under load the first call can go unanswered
    forever. An empty ``get_parameters`` is answered by every node and changes nothing: it is
    sent again every ``probe_s`` until one comes back, after which the response path is known
    to be matched.
    """
    import time

    if not client.wait_for_services(timeout_sec=timeout_s):
        return False
    deadline = time.monotonic() + timeout_s
    while True:
        future = client.get_parameters([])
        remaining = deadline - time.monotonic()
        executor.spin_until_future_complete(future, timeout_sec=max(0.0, min(probe_s, remaining)))
        if future.done():
            return True
        if time.monotonic() >= deadline:
            return False


def _print_descriptor(d) -> None:
    """What ``ros2 param describe`` prints of a ``ParameterDescriptor``."""
    print(f"Parameter name: {d.name}\n  Type: {_TYPE_NAMES.get(d.type, d.type)}\n"
          f"  Description: {d.description}\n  Read only: {d.read_only}")
    if d.additional_constraints:
        print(f"  Constraints: {d.additional_constraints}")
    for r in list(d.floating_point_range) + list(d.integer_range):
        print(f"  Min value: {r.from_value}\n  Max value: {r.to_value}")


def _parameter(name: str, text: str):
    """The ``Parameter`` that ``set NAME TEXT`` sends: TEXT read with the number grammar.
    Raises ValueError (one line) for a value that is no ROS parameter value."""
    from rclpy.parameter import Parameter

    value = read_value(text, f"value {show_value(text)}")
    try:
        parameter = Parameter(name, value=value)
        parameter.to_parameter_msg()  # a 65-bit integer fails here, not in the request
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"value {show_value(text)} is not a ROS parameter value (a bool, "
                         f"an integer of 64 bits, a double, a text or a list of one of "
                         f"these)") from None
    return parameter


def timeout_arg(text: str) -> float:
    """argparse type of ``--timeout``: seconds, > 0 and <= 3600."""
    try:
        value = float(read_number(text))
    except (ValueError, OverflowError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not 0 < value <= 3600:
        raise argparse.ArgumentTypeError(f"must be > 0 and <= 3600 s, got {value:g}")
    return value


def answer(send, executor, timeout_s: float, target: str, resend_s: float = 1.0):
    """The result of the request ``send()`` makes, sent again every ``resend_s`` until one is
    answered (within ``timeout_s``). A service's first answers to a new client can be lost
    until its writer has matched the client's reader (see :func:`wait_until_answering`,
    which proves that for ``get_parameters`` only); every request here is idempotent (a set
    of the value just set changes nothing), so sending it again is safe."""
    import time

    deadline, futures = time.monotonic() + timeout_s, []
    while True:
        futures.append(send())
        remaining = deadline - time.monotonic()
        executor.spin_until_future_complete(futures[-1],
                                            timeout_sec=max(0.0, min(resend_s, remaining)))
        done = next((f for f in futures if f.done()), None)
        if done is not None:
            return done.result()
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no answer from '{target}' within {timeout_s:g} s")


def main(argv=None) -> int:
    """The console script: through the graph agent of this ROS_DOMAIN_ID when one serves it
    (axis_runtime.graph_agent: no new participant joins a running graph), else :func:`run`."""
    from .graph_agent import forward

    args = sys.argv[1:] if argv is None else list(argv)
    code = forward("param", args)
    return run_cli("param.sh", run, args) if code is None else code


def run(argv=None) -> int:
    """The tool's work (``get``, ``set``, ``describe``, ``list``): its exit status."""
    ap = Parser(prog="param.sh", description=__doc__.split("\n")[0])
    ap.add_argument("verb", choices=("get", "set", "describe", "list"))
    ap.add_argument("node", help="fully qualified node name, e.g. /axis/ppc_controller")
    ap.add_argument("name", nargs="?")
    ap.add_argument("value", nargs="?")
    ap.add_argument("--timeout", type=timeout_arg, default=5.0, help="seconds to wait for the node")
    args = ap.parse_args(argv)
    if args.verb != "list" and not args.name:
        ap.error(f"'{args.verb}' needs a parameter name")
    if args.verb == "set" and args.value is None:
        ap.error("'set' needs a value")
    problem = check_node_name(args.node)
    if problem:
        return fail("param.sh", problem)
    try:
        parameter = _parameter(args.name, args.value) if args.verb == "set" else None
    except (YamlError, ValueError) as exc:
        return fail("param.sh", str(exc))

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient

    ros_init()
    node = rclpy.create_node("param_cli", start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    target = "/" + args.node.lstrip("/")
    client = AsyncParameterClient(node, target)
    try:
        if not wait_until_answering(client, executor, args.timeout):
            print(f"param.sh: node '{target}' does not answer (is it running, same ROS_DOMAIN_ID?)",
                  file=sys.stderr)
            return 2

        def call(send):
            return answer(send, executor, args.timeout, target)

        if args.verb == "set":
            result = call(lambda: client.set_parameters([parameter])).results[0]
            if result.successful:
                print("Set parameter successful")
                return 0
            print(f"Setting parameter failed: {result.reason}")
            return 1
        if args.verb == "get":
            values = call(lambda: client.get_parameters([args.name])).values
            if not values or values[0].type == 0:
                print(f"Parameter not set: {args.name}")
                return 1
            print(f"{_TYPE_NAMES.get(values[0].type, values[0].type)} value is: {_value(values[0])}")
            return 0
        if args.verb == "describe":
            _print_descriptor(call(lambda: client.describe_parameters([args.name])).descriptors[0])
            return 0
        names = call(lambda: client.list_parameters()).result.names
        print("\n".join(f"  {n}" for n in sorted(names)))
        return 0
    except TimeoutError as exc:
        print(f"param.sh: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.shutdown()  # the graph agent runs one call after another in one process
        node.destroy_node()
        ros_shutdown()


if __name__ == "__main__":
    sys.exit(main())
