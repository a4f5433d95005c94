"""From a recording of an axis to its model:

    scripts/identify.sh experiment --out DIR [--mode lockstep|realtime] [--duration 60]
                                   [--controller pid] [--band 2:40] [--band-acceleration 1]
                                   [--levels -0.01:0.01] [--set [NODE/]NAME=VALUE ...]
    scripts/identify.sh fit RECORDING --out DIR [--set NAME=VALUE ...] [--params FILE.yaml]
                                   [--fix NAME,...] [--segment 100] [--train-share 0.7]
    scripts/identify.sh check [--axes 6] [--corners 2] [--timing lockstep|realtime]

``experiment`` runs the node graph (launch.sh) in closed loop with a conservative controller
and the ``excitation`` reference, inside the stroke limits, and records a bag in DIR.
``fit`` reads a recording (a bag directory, an MCAP file, an .npy or a CSV with t, u, y, P1,
P2) and writes plant.yaml, identification.json / .md and residuals.png to DIR. The nominal
values (the fit's first guess) and the geometry it takes as known (piston area, chamber
volumes, return pressure, friction shapes) come from the preset and ``--set`` / ``--params``,
never from the recording. ``check`` identifies axes drawn from a study spec with their values
hidden (:mod:`axis_offline.identify_check`). Exit status: 0 done, 2 bad input (one line), 130 interrupted.
docs/IDENTIFICATION.md.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from typing import Optional

from axis_common.paramspec import ParamError
from axis_runtime.cli import Parser, fail, real, run_cli, whole
from axis_runtime.config import resolve

__all__ = ["main", "build_parser", "experiment_sets", "experiment_argv"]

PROG = "identify.sh"
#: the experiment's PID derivative gain [V s/m] (half the preset's 1.27)
EXPERIMENT_KD = 0.6


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not LOW:HIGH (two numbers)") from None
    return a, b


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description=__doc__.split("\n\n")[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="experiment|fit|check")
    sub.add_parser("check", help="identify axes drawn from a study spec, their values hidden, "
                                 "and compare (identify.sh check --help)", add_help=False)
    ex = sub.add_parser("experiment", help="record an identification experiment (a bag)")
    ex.add_argument("--out", required=True, metavar="DIR", help="the run directory (its bag)")
    ex.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                    help="plant run mode (default lockstep)")
    ex.add_argument("--duration", type=real, default=60.0, metavar="S",
                    help="length of the recording [s] (default 60)")
    ex.add_argument("--controller", default="pid", metavar="LAW",
                    help="the conservative controller that holds the axis (default pid)")
    ex.add_argument("--band", type=_pair, default=None, metavar="LOW:HIGH",
                    help="the band multisine's frequency band [Hz] (excitation.band_low/high)")
    ex.add_argument("--band-acceleration", type=real, default=None, metavar="A",
                    help="each band component's acceleration amplitude [m/s^2]")
    ex.add_argument("--levels", type=_pair, default=None, metavar="LOW:HIGH",
                    help="the slow part's hold levels [m] (excitation.low/high)")
    ex.add_argument("--set", action="append", default=[], metavar="[NODE/]NAME=VALUE",
                    help="any parameter of the run (repeatable), e.g. sensor.* of the plant")
    ex.add_argument("--compose", action="store_true",
                    help="the three nodes in one process (launch.sh --compose)")
    ft = sub.add_parser("fit", help="fit the axis's parameters to a recording")
    ft.add_argument("recording", metavar="RECORDING",
                    help="a bag directory, an MCAP file, an .npy or a CSV (t, u, y, P1, P2)")
    ft.add_argument("--out", required=True, metavar="DIR", help="where the results go")
    ft.add_argument("--preset", default="default", help="the nominal values' preset")
    ft.add_argument("--params", default=None, metavar="FILE.yaml",
                    help="a parameter file with the nominal values and the geometry")
    ft.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a nominal value or the geometry (plant parameter names; repeatable)")
    ft.add_argument("--fix", default="", metavar="NAME,...",
                    help="coefficients held at their nominal values instead of fitted")
    ft.add_argument("--free-damping", action="store_true",
                    help="with a nominal valve (valve.natural_frequency > 0): also fit its "
                         "damping ratio")
    ft.add_argument("--segment", type=whole, default=100, metavar="N",
                    help="samples per shooting segment (default 100 = 50 ms at 0.5 ms)")
    ft.add_argument("--train-share", type=real, default=0.7, metavar="F",
                    help="share of the recording fitted; the rest is the held-out validation")
    return parser


def experiment_sets(controller: str, sets: list[str], band=None, band_acceleration=None,
                    levels=None) -> list[str]:
    """The ``--set`` list of an experiment: the user's sets, the excitation's options, then
    the limits it needs (its own peaks, so that nothing asks more; identify.sh asks for them
    knowingly, every other rule, the stroke limits first, still applies). Raises ParamError
    for a set-up the reference generator would refuse."""
    from reference_gen.parameters import REFERENCE, envelope

    sets = list(sets)
    if controller == "pid" and not any(s.split("=")[0].endswith("pid.kd") for s in sets):
        # the PID preset with half its derivative gain: under the realtime timing, on an
        # estimated velocity, the preset's made a light, stiff axis of the envelope ring past
        # the guard's 0.5 m/s (with a band of 3 or 5 m/s^2 alike); with half, 0.2 m/s
        sets.insert(0, f"ppc_controller/pid.kd={EXPERIMENT_KD}")
    if band is not None:
        sets += [f"reference_gen/excitation.band_low={band[0]}",
                 f"reference_gen/excitation.band_high={band[1]}"]
    if band_acceleration is not None:
        sets.append(f"reference_gen/excitation.band_acceleration={band_acceleration}")
    if levels is not None:
        sets += [f"reference_gen/excitation.low={levels[0]}",
                 f"reference_gen/excitation.high={levels[1]}"]
    loose = resolve(scenario="excitation", controller=controller, sets=sets + [
        "reference_gen/limits.max_velocity=100", "reference_gen/limits.max_acceleration=1e6"])
    peak = envelope(REFERENCE.select(loose.reference))
    sets += [f"reference_gen/limits.max_velocity={max(peak.velocity * 1.001, 1e-6):.6g}",
             f"reference_gen/limits.max_acceleration={max(peak.acceleration * 1.001, 1e-6):.6g}"]
    resolve(scenario="excitation", controller=controller, sets=sets)
    return sets


def experiment_argv(args) -> list[str]:
    """The launcher's arguments of ``identify.sh experiment``."""
    sets = experiment_sets(args.controller, args.set, args.band, args.band_acceleration,
                           args.levels)
    argv = ["--scenario", "excitation", "--controller", args.controller, "--mode", args.mode,
            "--duration", f"{args.duration:g}", "--out", args.out]
    if args.compose:
        argv.append("--compose")
    for s in sets:
        argv += ["--set", s]
    return argv


def _experiment(args) -> int:
    if not args.duration > 0.0:
        return fail(PROG, f"--duration {args.duration:g}: must be above 0 s")
    try:
        argv = experiment_argv(args)
    except ParamError as exc:
        return fail(PROG, str(exc))
    child = subprocess.Popen([sys.executable, "-m", "axis_common.entry", "axis_runtime.launcher",
                              *argv])
    forward = lambda signum, _frame: child.send_signal(signum)  # noqa: E731
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        status = child.wait()
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if status == 0:
        print(f"{PROG}: experiment recorded in {args.out}; identify it with: "
              f"scripts/identify.sh fit {os.path.join(args.out, 'run')} --out "
              f"{os.path.join(args.out, 'identified')}",
              flush=True)
    return status if status >= 0 else 128 - status


def _fit(args) -> int:
    from .identify_data import DataError, load_signals
    from .identify_fit import fit
    from .identify_model import DEFAULT_FREE, VALVE
    from .identify_report import write_outputs

    try:
        nominal = resolve(preset=args.preset, params_file=args.params, sets=args.set).plant
    except ParamError as exc:
        return fail(PROG, str(exc))
    fixed = [n.strip() for n in args.fix.split(",") if n.strip()]
    unknown = [n for n in fixed if n not in DEFAULT_FREE + VALVE]
    if unknown:
        return fail(PROG, f"--fix {', '.join(unknown)}: not a coefficient of the model "
                          f"({', '.join(DEFAULT_FREE + VALVE)})")
    # a nominal valve that is not ideal: its natural frequency is fitted too (the damping
    # ratio only with --free-damping)
    valve = float(nominal["valve.natural_frequency"]) > 0.0  # type: ignore[arg-type]
    extra = [VALVE[0]] + ([VALVE[1]] if args.free_damping else []) if valve else []
    if args.segment < 10:
        return fail(PROG, f"--segment {args.segment}: at least 10 samples")
    if not 0.2 <= args.train_share <= 0.95:
        return fail(PROG, f"--train-share {args.train_share:g}: between 0.2 and 0.95")
    try:
        data = load_signals(args.recording)
    except DataError as exc:
        return fail(PROG, str(exc))
    if abs(data.T - float(nominal["sample_time"])) > 1e-9:  # type: ignore[arg-type]
        return fail(PROG, f"{args.recording}: sampled at {data.T:g} s, the model at "
                          f"{nominal['sample_time']} s (--set sample_time={data.T:g})")
    try:
        result = fit(data, nominal, [n for n in DEFAULT_FREE + tuple(extra) if n not in fixed],
                     args.segment, args.train_share)
    except ValueError as exc:
        return fail(PROG, f"{args.recording}: {exc}")
    core = [n for n in ("load_mass", "bulk_modulus", "flow_gain") if n in result.undetermined]
    if core:
        return fail(PROG, f"{args.recording}: the recording does not determine "
                          f"{', '.join(core)}: no estimate written; "
                          + next(w for w in result.warnings if w.startswith(core[0])))
    write_outputs(result, args.out)
    for w in result.warnings:
        print(f"{PROG}: warning: {w}", file=sys.stderr, flush=True)
    fitp = result.validation_fit
    print(f"{PROG}: {len(result.free)} coefficients from {len(data)} samples in "
          f"{result.seconds:.1f} s; validation fit y {fitp['y']:.1f} %, P1 {fitp['P1']:.1f} %, "
          f"P2 {fitp['P2']:.1f} %; written to {args.out}: plant.yaml, identification.md",
          flush=True)
    return 0


def _main(args) -> int:
    return _experiment(args) if args.command == "experiment" else _fit(args)


def main(argv: Optional[list[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["check"]:  # axes drawn from a study spec: axis_offline.identify_check
        from .identify_check import main as check

        return run_cli(PROG, check, argv[1:], interrupted=130)
    return run_cli(PROG, _main, build_parser().parse_args(argv), interrupted=130)


if __name__ == "__main__":
    sys.exit(main())
