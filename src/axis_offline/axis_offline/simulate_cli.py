"""``scripts/simulate.sh``: one closed-loop run in process, written to a directory.

Main entry: :func:`main`. The timeseries is streamed block by block, so memory stays flat for any
duration; the output directory is checked before the run. Outputs and exit codes:
docs/OFFLINE.md, "Offline runs".
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from axis_common.paramspec import ParamError
from axis_common.yaml_io import read_number
from axis_runtime.cli import Parser, fail
from axis_runtime.config import (add_run_arguments, check_duration, duration_seconds,
                                 foreign_law_sets, resolve)


def build_parser(prog: str = "simulate.sh") -> argparse.ArgumentParser:
    parser = Parser(
        prog=prog, description="Run the closed loop of one control law in process (no ROS) and write "
        "timeseries.csv, params.yaml and metrics.json.")
    add_run_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results of a run already in --out")
    parser.add_argument("--format", choices=("npy", "csv"), default="npy",
                        help="timeseries file: npy = timeseries.npy, a NumPy structured array "
                        "(np.load(path)['y']), written in milliseconds (default); csv = "
                        "timeseries.csv (text, seconds for a 40 s run)")
    parser.add_argument("--no-timeseries", action="store_true",
                        help="write only params.yaml and metrics.json (no timeseries file)")
    parser.add_argument("--steady-window", type=_window, default=10.0, metavar="S",
                        help="the metrics' steady-state window: the last S seconds (default 10)")
    parser.add_argument("--progress-every", type=_every, default=5.0, metavar="S",
                        help="seconds of wall time between progress lines on stderr (default 5)")
    return parser


def check_out_dir(out: str, overwrite: bool) -> str | None:
    """Create ``out`` and probe-write it; the problem as one line, or None."""
    from .simulation import RESULT_FILES
    path = Path(out)
    if path.exists() and not path.is_dir():
        return f"--out {out}: exists and is not a directory"
    taken = [name for name in RESULT_FILES if (path / name).exists()]
    if taken and not overwrite:
        return (f"--out {out}: already holds a run ({', '.join(taken)}); choose another "
                f"directory, remove it or pass --overwrite")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".simulate-probe-") as probe:
            probe.write(b"probe")
            probe.flush()
    except OSError as exc:
        return f"--out {out}: cannot write there: {exc.strerror or exc}"
    return None


def check_disk(out: str, config, duration: float, fmt: str = "csv") -> str | None:
    """Room on the disk of ``out`` for the estimated timeseries file; the problem or None."""
    import shutil

    from .simulation import csv_bytes, npy_bytes

    samples = int(round(duration / float(config.controller["sample_time"])))
    need = (npy_bytes if fmt == "npy" else csv_bytes)(config.controller["controller_type"],
                                                      samples)
    where = Path(out).absolute()
    while not where.exists():  # the nearest existing ancestor holds the disk
        where = where.parent
    free = shutil.disk_usage(where).free
    if need > free:
        return (f"--duration {duration:g} s: timeseries.{fmt} would take about "
                f"{need / 1e9:.3g} GB and {out} has {free / 1e9:.3g} GB free; shorten the run "
                f"or pass --no-timeseries (metrics only)")
    return None


def _run(config, args):
    """The streamed run: the timeseries block by block, then params.yaml and metrics.json."""
    from .simulation import CsvSink, NpySink, csv_columns, simulate, write_run_files

    out = Path(args.out)
    sink = None
    names = csv_columns(str(config.controller["controller_type"]))
    target = out / f"timeseries.{args.format}"
    if not args.no_timeseries:
        samples = int(round(args.duration / float(config.controller["sample_time"])))
        sink = NpySink(target, names, samples) if args.format == "npy" else CsvSink(target, names)
    try:
        result = simulate(config, args.duration, _progress, args.progress_every, sink=sink,
                          keep=False, steady_window=args.steady_window)
    except OSError as exc:
        rows = sink.rows if sink is not None else 0
        raise OSError(f"{exc.strerror or exc} after {rows} samples; {target} "
                      f"holds those {rows} rows") from None
    finally:
        if sink is not None:
            sink.close()
    write_run_files(result, out)
    return result, out


def _progress(t: float, duration: float, wall: float) -> None:
    left = wall * (duration - t) / t if t > 0 else float("nan")
    print(f"simulate.sh: {t:.1f} of {duration:g} s simulated ({100 * t / duration:.0f} %), "
          f"{wall:.1f} s wall, about {left:.0f} s to go", file=sys.stderr, flush=True)


def _window(text: str) -> float:
    try:
        return duration_seconds(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"the steady window must be > 0 s: {exc}") from None


def _every(text: str) -> float:
    try:
        value = float(read_number(text))
    except (ValueError, OverflowError) as exc:
        raise argparse.ArgumentTypeError(f"{exc} (seconds of wall time > 0)") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {value:g}")
    return value


def _resolve(args):
    """The run's configuration, or the one-line problem: a bad parameter, a ``--set`` the
    chosen law does not use, a duration under one sample."""
    try:
        config = resolve(args.preset, args.params, args.sets, args.scenario, args.controller)
        check_duration(args.duration, float(config.controller["sample_time"]))
    except ParamError as exc:
        return None, str(exc)
    return config, foreign_law_sets(config, args.sets)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    config, problem = _resolve(args)
    if not problem:
        problem = (None if args.no_timeseries else check_disk(args.out, config, args.duration,
                                                               args.format)) \
            or check_out_dir(args.out, args.overwrite)
    if problem:
        return fail("simulate.sh", problem)
    try:
        result, out = _run(config, args)
    except OSError as exc:
        return fail("simulate.sh", f"--out {args.out}: writing the results failed: "
                                   f"{exc.strerror or exc}")
    except KeyboardInterrupt:
        print(f"simulate.sh: interrupted; {args.out} holds the samples written so far "
              f"(no metrics.json)", file=sys.stderr)
        return 130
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
