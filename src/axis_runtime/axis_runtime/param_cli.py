"""``scripts/param.sh``: what ``ros2 param get/set/describe/list`` do, for machines without ros2cli.

    scripts/param.sh set /axis/ppc_controller k1 500

Main entry: :func:`main`. Values are converted with ``yaml.safe_load`` as ``ros2 param set``
does and sent with rclpy's ``AsyncParameterClient``; exit codes and conversion rules:
docs/ARCHITECTURE.md, "The path of one parameter".
"""
from __future__ import annotations

import argparse
import sys

import yaml

from .cli import fail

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="param.sh", description=__doc__.split("\n")[0])
    ap.add_argument("verb", choices=("get", "set", "describe", "list"))
    ap.add_argument("node", help="fully qualified node name, e.g. /axis/ppc_controller")
    ap.add_argument("name", nargs="?")
    ap.add_argument("value", nargs="?")
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the node")
    args = ap.parse_args(argv)
    if args.verb != "list" and not args.name:
        ap.error(f"'{args.verb}' needs a parameter name")
    if args.verb == "set" and args.value is None:
        ap.error("'set' needs a value")
    problem = check_node_name(args.node)
    if problem:
        return fail("param.sh", problem)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    rclpy.init()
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

        def call(future):
            executor.spin_until_future_complete(future, timeout_sec=args.timeout)
            if not future.done():
                raise TimeoutError(f"no answer from '{target}' within {args.timeout} s")
            return future.result()

        if args.verb == "set":
            value = yaml.safe_load(args.value)
            result = call(client.set_parameters([Parameter(args.name, value=value)])).results[0]
            if result.successful:
                print("Set parameter successful")
                return 0
            print(f"Setting parameter failed: {result.reason}")
            return 1
        if args.verb == "get":
            values = call(client.get_parameters([args.name])).values
            if not values or values[0].type == 0:
                print(f"Parameter not set: {args.name}")
                return 1
            print(f"{_TYPE_NAMES.get(values[0].type, values[0].type)} value is: {_value(values[0])}")
            return 0
        if args.verb == "describe":
            d = call(client.describe_parameters([args.name])).descriptors[0]
            print(f"Parameter name: {d.name}\n  Type: {_TYPE_NAMES.get(d.type, d.type)}\n"
                  f"  Description: {d.description}\n  Read only: {d.read_only}")
            if d.additional_constraints:
                print(f"  Constraints: {d.additional_constraints}")
            for r in d.floating_point_range:
                print(f"  Min value: {r.from_value}\n  Max value: {r.to_value}")
            for r in d.integer_range:
                print(f"  Min value: {r.from_value}\n  Max value: {r.to_value}")
            return 0
        names = call(client.list_parameters()).result.names
        print("\n".join(f"  {n}" for n in sorted(names)))
        return 0
    except TimeoutError as exc:
        print(f"param.sh: {exc}", file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
