"""``scripts/simulate.sh``: one closed-loop run in process, written to a directory.

Exit codes: 0 ok, 1 the run faulted (outputs still written), 2 bad command line or parameter.
"""
from __future__ import annotations

import argparse
import math
import sys

from axis_common.paramspec import ParamError
from reference_gen.parameters import REFERENCE
from .config import PRESETS, resolve
from ppc_controller.registry import LAWS


def build_parser(prog: str = "simulate.sh") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description="Run the closed loop of one control law in process (no ROS) and write "
        "timeseries.csv, params.yaml and metrics.json.")
    add_run_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    return parser


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"duration must be a number of seconds, got '{text}'") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"duration must be > 0 s, got '{text}'")
    return value


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by simulate.sh and launch.sh."""
    parser.add_argument("--scenario", choices=REFERENCE["scenario"].choices, default=None,
                        help="reference command (default: the preset's, step)")
    parser.add_argument("--controller", choices=tuple(LAWS), default=None,
                        help="control law, a key of ppc_controller.registry.LAWS (default: the "
                        "preset's, aappc)")
    parser.add_argument("--preset", choices=PRESETS, default="default", help="parameter preset")
    parser.add_argument("--params", metavar="FILE.yaml", default=None,
                        help="ROS 2 parameter file applied on top of the preset")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                        help="override one parameter ([NODE/]NAME=VALUE); repeatable")
    parser.add_argument("--duration", type=_duration, default=40.0, metavar="S",
                        help="simulated time [s] (default 40)")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = resolve(args.preset, args.params, args.sets, args.scenario, args.controller)
    except ParamError as exc:
        print(f"simulate.sh: error: {exc}", file=sys.stderr)
        return 2
    from .simulation import simulate, write_outputs

    result = simulate(config, args.duration)
    out = write_outputs(result, args.out)
    m = result.metrics
    if not result.ok:
        print(f"simulate.sh: run FAULTED: {result.status}; partial outputs in {out}", file=sys.stderr)
        return 1
    um = lambda x: "n/a" if x is None else f"{x * 1e6:.3f} um"  # noqa: E731
    print(f"{config.labels['controller']} / {config.labels['scenario']} / preset {args.preset}: "
          f"steady-state max|z1| {um(m['max_abs_z1'])}, rms {um(m['rms_z1'])}, "
          f"max|u| {m['max_abs_u']:.4f} V, max|chi| {[round(c, 3) for c in m['max_abs_chi']]}, "
          f"bounds held: {'n/a' if m['bounds_held'] is None else m['bounds_held']}; "
          f"{result.wall_time:.2f} s wall -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
