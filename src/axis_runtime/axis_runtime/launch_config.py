"""The launcher's arguments: resolve the run exactly as ``scripts/simulate.sh`` does and write
``DIR/params.yaml`` (every effective parameter of every node, reusable as ``--params``).

Main entry: :func:`prepare` (a :class:`Launch`, or exit status 2 after a one-line message,
before anything starts). docs/NODES.md, "The launcher".
"""
from __future__ import annotations

import argparse
import datetime as _dt
import errno
import os
import shlex
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from axis_common.common_params import RUN_ID
from axis_common.contract import DEFAULT_NAMESPACE, normalize_namespace
from axis_common.run_identity import new_run_id
from axis_common.paramspec import ParamError
from hydraulic_plant.parameters import PLANT_NODE
from reference_gen.parameters import REFERENCE_NODE
from .cli import Parser, fail
from .live_bridge_parameters import DEFAULT_PORT, HOST, LIVE_BRIDGE
from .config import RunConfig, add_run_arguments, check_duration, foreign_law_sets, resolve
from ppc_controller.parameters import CONTROLLER_NODE

__all__ = ["build_parser", "resolve_launch", "write_params", "check_graph", "Launch", "prepare",
           "port_problem", "main"]

PLANT, CONTROLLER, REFERENCE = PLANT_NODE.node_name, CONTROLLER_NODE.node_name, \
    REFERENCE_NODE.node_name
DOMAIN_MAX = 232  # ROS_DOMAIN_ID range (Fast DDS port arithmetic; 0-101 on every OS)
RECORDER_NAME = "recorder"  # the recorder's node name (axis_runtime recorder_node)


def _namespace(text: str) -> str:
    """A ROS namespace (``axis2`` or ``/axis2``, ``/robot1/axis``) -> ``/axis2``, checked by
    rclpy's own rules."""
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_namespace import validate_namespace

    ns = normalize_namespace(text)
    try:
        validate_namespace(ns or "/")
    except NameValidationException as exc:  # rclpy's text: reason, then the name marked
        reason = str(exc).splitlines()[0].rstrip(":").split(": ", 1)[-1]
        raise argparse.ArgumentTypeError(f"'{text}' is not a ROS namespace: {reason}") from None
    if not ns:
        raise argparse.ArgumentTypeError("the root namespace '/' is not a graph's namespace")
    return ns


def _domain(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer 0..{DOMAIN_MAX}, got '{text}'") \
            from None
    if not 0 <= value <= DOMAIN_MAX:
        raise argparse.ArgumentTypeError(f"must be in 0..{DOMAIN_MAX}, got {value}")
    return value


def _run_id(text: str) -> str:
    try:
        value = RUN_ID.validate(text)
    except ParamError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(" is not valid: ")[-1]) from None
    if not value:
        raise argparse.ArgumentTypeError("must not be empty")
    return value


def _port(text: str) -> int:
    try:
        return LIVE_BRIDGE["port"].validate(int(text))
    except ValueError:  # ParamError is a ValueError
        raise argparse.ArgumentTypeError(f"must be a TCP port 0..65535, got '{text}'") from None


def port_problem(port: int | None) -> str | None:
    """Why the live bridge could not listen on ``HOST:port`` (another program has it), or None
    (``port`` None: no live bridge; 0: any free port). A probe bind, as the bridge's server
    binds (``SO_REUSEADDR``: a port left in TIME_WAIT is free)."""
    if not port:
        return None
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind((HOST, port))
    except OSError as exc:
        why = "in use by another program" if exc.errno == errno.EADDRINUSE else \
            (exc.strerror or str(exc))
        return (f"--live {port}: cannot listen on {HOST}:{port} ({why}); nothing was "
                f"started: choose another port, or --live 0 for any free one")
    finally:
        probe.close()
    return None


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="launch.sh",
        description="Start the recorder, reference generator, controller and plant nodes "
        "(plant last), wait for the run to finish and leave DIR/ with the bag run/, params.yaml "
        "and one log per node.")
    add_run_arguments(parser)
    parser.set_defaults(duration=None)  # None: the plant's own duration (default 40 s)
    parser.add_argument("--mode", choices=PLANT_NODE["run_mode"].choices, default=None,
                        help="plant run mode (default: lockstep)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: out/run-<timestamp>)")
    parser.add_argument("--domain-id", type=_domain, default=None, metavar="N",
                        help="ROS_DOMAIN_ID of every node (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--no-record", action="store_true",
                        help="do not start the recorder (no bag)")
    parser.add_argument("--namespace", type=_namespace, default=DEFAULT_NAMESPACE, metavar="NS",
                        help=f"namespace of the graph's nodes and topics (default "
                        f"{DEFAULT_NAMESPACE}); graphs in different namespaces run side by side")
    parser.add_argument("--run-id", type=_run_id, default=None, metavar="ID",
                        help="the run's identity, given to every node (default: a fresh "
                        "random one; a params.yaml given back with --params gets a fresh one "
                        "too)")
    parser.add_argument("--live", nargs="?", const=DEFAULT_PORT, default=None, type=_port,
                        metavar="PORT",
                        help="also start the live bridge: the graph's topics over the Foxglove "
                        f"WebSocket protocol on ws://127.0.0.1:PORT (default {DEFAULT_PORT}; "
                        "0 = any free port)")
    parser.add_argument("--compose", action="store_true",
                        help="run the reference generator, controller and plant as one process "
                        "(ROS 2 composition: axis_runtime composed_node; their messages stay "
                        "inside it), the recorder and live bridge apart")
    parser.add_argument("--managed", action="store_true",
                        help="start the plant and the controller as managed nodes waiting "
                        "unconfigured (lifecycle.autostart = false), then bring them up in "
                        "order: configure the plant, the controller, activate the plant, the "
                        "controller (scripts/lifecycle.sh bringup); not with --compose")
    parser.add_argument("--rt-priority", type=_priority, default=0, metavar="N",
                        help="run the graph's nodes under the SCHED_FIFO real-time policy at "
                        "priority N (1-99; chrt); 0 = the normal scheduler (default). Needs "
                        "the right to (root, CAP_SYS_NICE or an rtprio limit): refused "
                        "otherwise")
    parser.add_argument("--keep-cpus-awake", action="store_true",
                        help="also run one SCHED_IDLE busy loop per CPU while the graph runs: "
                        "they get only time no other process wants, so a CPU never idles (a "
                        "halted vCPU wakes 0.1-0.2 ms late here; what idle=poll does in the "
                        "kernel). Costs the idle time of every core; they end with the run")
    parser.add_argument("--no-clock", action="store_true",
                        help="the plant does not publish the global /clock (another graph on "
                        "this ROS_DOMAIN_ID is the time master)")
    return parser


#: what ``--mode realtime`` sets before the user's ``--set``: the command of state k is applied
#: from k + 1 on (the controller has one sample to compute and deliver it) and the controller
#: compensates that sample with its model (ppc_controller.predictor)
REALTIME_TIMING = (f"{PLANT}/command_delay=1", f"{CONTROLLER}/delay_compensation=1")


def _priority(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f"{value} is outside 0-99 (SCHED_FIFO priorities 1-99)")
    if value:
        try:
            _probe_fifo(value)
        except (OSError, AttributeError) as exc:
            raise argparse.ArgumentTypeError(
                f"priority {value}: this user may not use SCHED_FIFO "
                f"({getattr(exc, 'strerror', None) or exc}); give it an rtprio limit "
                f"(/etc/security/limits.conf) or run without --rt-priority") from None
    return value


def _probe_fifo(value: int) -> None:
    """Whether ``chrt -f value`` will be allowed: this thread takes SCHED_FIFO for a moment and
    gets its own policy back (the launcher runs this in process: it must stay as started)."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    low = os.sched_get_priority_min(os.SCHED_FIFO)
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(max(low, value)))  # raises if refused
    try:
        os.sched_setscheduler(0, policy, param)
    except OSError:  # lowering is always allowed; never stay SCHED_FIFO
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def check_graph(config: RunConfig) -> None:
    """Rules across nodes. Raises :class:`ParamError` naming the parameters."""
    plant, ref = config[PLANT], config[REFERENCE]
    if ref["follow"] == "clock" and ref["lead_samples"] < plant["clock_divider"]:
        raise ParamError(
            f"inconsistent parameters: 'reference_gen/lead_samples' = {ref['lead_samples']} must "
            f"be >= 'hydraulic_plant/clock_divider' = {plant['clock_divider']} (the reference "
            f"generator follows /clock, published every clock_divider samples)")


def resolve_launch(args: argparse.Namespace) -> RunConfig:
    """The run of ``args``; the plant waits for the recorder unless ``--no-record``."""
    sets = list(args.sets)
    if args.mode == "realtime":  # a digital servo's timing, unless --set says otherwise
        sets = list(REALTIME_TIMING) + sets
    if args.mode is not None:
        sets.append(f"{PLANT}/run_mode={args.mode}")
    if args.duration is not None:
        sets.append(f"{PLANT}/duration={args.duration!r}")
    if args.no_clock:
        sets.append(f"{PLANT}/publish_clock=false")
    if args.managed:
        if args.compose:
            raise ParamError("--managed needs the nodes in their own processes: not with "
                             "--compose")
        sets += [f"{PLANT}/lifecycle.autostart=false", f"{CONTROLLER}/lifecycle.autostart=false"]
    config = resolve(args.preset, args.params, sets, args.scenario, args.controller)
    plant = config[PLANT]
    if plant["duration"] > 0:  # 0: until stopped
        check_duration(float(plant["duration"]), float(plant["sample_time"]),
                       "--duration" if args.duration is not None else f"{PLANT}/duration =")
    foreign = foreign_law_sets(config, args.sets)
    if foreign:
        raise ParamError(foreign)
    run_id = args.run_id or new_run_id()
    for node in (PLANT, CONTROLLER, REFERENCE):
        config[node]["wait_for_subscriber"] = "" if args.no_record else RECORDER_NAME
        config[node]["run_id"] = run_id
    check_graph(config)
    return config


def labels_of(config: RunConfig, namespace: str = DEFAULT_NAMESPACE) -> dict[str, str]:
    return dict(config.labels, mode=str(config[PLANT]["run_mode"]), namespace=namespace)


class _Quoted(str):
    """A string parameter value, written quoted: ROS's parameter-file parser reads a plain
    scalar such as ``012345678901`` as a number where PyYAML writes it plain as a string."""


class _ParamsDumper(yaml.SafeDumper):
    pass


_ParamsDumper.add_representer(
    _Quoted, lambda dumper, value: dumper.represent_scalar("tag:yaml.org,2002:str", str(value),
                                                           style="'"))


def write_params(config: RunConfig, path: Path, argv: list[str],
                 namespace: str = DEFAULT_NAMESPACE) -> None:
    """``params.yaml``: labels and the command in comments, then every node's parameters,
    keyed ``/**/node`` so that they apply to the node in any namespace."""
    labels = " ".join(f"{k}={v}" for k, v in labels_of(config, namespace).items())
    body = {f"/**/{node}": {"ros__parameters": {name: _Quoted(v) if isinstance(v, str) else v
                                                for name, v in values.items()}}
            for node, values in config.items()}
    text = (f"# launch.sh run: {labels} duration={config[PLANT]['duration']!r} s\n"
            f"# command: launch.sh {shlex.join(argv)}\n"
            f"# effective parameters of every node (ROS 2 parameter file; reuse with --params)\n"
            + yaml.dump(body, Dumper=_ParamsDumper, sort_keys=False))
    path.write_text(text)


def _out_dir(text: str | None) -> Path:
    if text:
        return Path(text)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("out") / f"run-{stamp}"


@dataclass(frozen=True)
class Launch:
    """A resolved run, what the launcher starts (``DIR/params.yaml`` is written)."""

    out: Path  #: absolute output directory
    params: Path  #: absolute DIR/params.yaml
    mode: str  #: the plant's run_mode
    duration: float
    samples: int
    sample_time: float
    domain_id: int | None  #: --domain-id, None: the environment's ROS_DOMAIN_ID
    record: bool
    labels: str  #: "scenario=.. controller=.. preset=.. mode=.. namespace=.."
    namespace: str
    run_id: str
    live: int | None  #: --live port, None: no live bridge
    compose: bool
    managed: bool  #: bring the plant and controller up through their lifecycle
    rt_priority: int  #: 0: the normal scheduler
    keep_awake: bool


def prepare(argv: list[str] | None = None) -> Launch | int:
    """Resolve ``argv`` (launch.sh's arguments) and write ``DIR/params.yaml``: the
    :class:`Launch`, or 2 after a one-line error (argparse exits 2 itself, or 0 for --help)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)  # exits 2 naming a bad argument
    try:
        config = resolve_launch(args)
    except ParamError as exc:
        return fail("launch.sh", str(exc))
    problem = port_problem(args.live)
    if problem:
        return fail("launch.sh", problem)
    out = _out_dir(args.out)
    if out.exists() and not out.is_dir():
        return fail("launch.sh", f"--out {out}: exists and is not a directory")
    taken = [name for name in ("run", "run.mcap", "params.yaml") if (out / name).exists()]
    if taken:
        return fail("launch.sh", f"--out {out}: already holds a run ({', '.join(taken)}); "
                                 f"choose another directory or remove it")
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_params(config, out / "params.yaml", argv, args.namespace)
    except OSError as exc:
        return fail("launch.sh", f"--out {out}: {exc.strerror or exc}")
    plant = config[PLANT]
    sample_time = float(plant["sample_time"])
    duration = float(plant["duration"])
    return Launch(
        out=out.resolve(), params=(out / "params.yaml").resolve(), mode=str(plant["run_mode"]),
        duration=duration, samples=int(round(duration / sample_time)), sample_time=sample_time,
        domain_id=args.domain_id, record=not args.no_record,
        labels=" ".join(f"{k}={v}" for k, v in labels_of(config, args.namespace).items()),
        namespace=args.namespace, run_id=str(plant["run_id"]), live=args.live,
        compose=args.compose, managed=args.managed, rt_priority=args.rt_priority,
        keep_awake=args.keep_cpus_awake)
