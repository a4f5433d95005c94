"""``scripts/study.sh``: a robustness study over a spec, on the batch engine, here or on Dask.

    scripts/study.sh --spec config/studies/envelope.yaml --out out/envelope [--workers 2]

Main entry: :func:`main` (the spec's runs in chunks on the batch engine, each chunk journalled in
``DIR/runs.jsonl``; then the table, metrics.json, figures and the report page). SIGINT or SIGTERM
ends a study within about a second, with one line, 130 or 143 and every finished run in the
journal (in this process also those of the chunk under way). The outputs, resuming and the exit
codes: docs/OFFLINE.md, "Studies".
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from axis_common.paramspec import ParamError
from axis_common.physics_lanes import LANES
from axis_runtime.cli import Parser, fail, whole

from .stopping import catch_signals, exit_status, signal_name, unwritable

#: runs per task: two blocks of the batch engine's SIMD lanes (a chunk of fewer runs leaves
#: lanes idle, and with one block a core)
DEFAULT_CHUNK = 2 * LANES

__all__ = ["main", "run_chunk", "make_row", "build_parser"]

PROG = "study.sh"
JOURNAL = "runs.jsonl"
OUTPUTS = ("runs.csv", "metrics.json", "REPORT.md")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog=PROG, description="Run a robustness study (a YAML spec of controllers, scenarios and "
        "uncertain quantities) on the batch engine; write runs.csv, metrics.json, figures and "
        "REPORT.md into --out.")
    parser.add_argument("--spec", required=True, metavar="FILE.yaml", help="the study spec")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=whole, metavar="N",
                       help="start a local Dask cluster of N worker processes (localhost only)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="use the running Dask cluster at tcp://HOST:PORT")
    parser.add_argument("--chunk", type=whole, default=DEFAULT_CHUNK, metavar="RUNS",
                        help=f"runs per task (default {DEFAULT_CHUNK}: two blocks of the batch "
                        "engine's SIMD lanes, one per core here)")
    parser.add_argument("--threads", type=whole, default=None, metavar="N",
                        help="lanes computed at once per process (default: every core here, "
                        "1 per Dask worker)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the study whose journal --out holds")
    parser.add_argument("--overwrite", action="store_true",
                        help="start afresh even if --out holds a study")
    parser.add_argument("--report", metavar="FILE.md",
                        help="also write the report page at FILE.md (figures beside it)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-figures", action="store_true",
                        help="the table, metrics.json and the report page without figures "
                        "(no matplotlib)")
    return parser


def make_row(run_spec, result: dict) -> dict:
    """The per-run table row of a batch result (column meanings: ``study_report``)."""
    m = result["metrics"]
    chi = list(m["max_abs_chi"]) + [None] * (3 - len(m["max_abs_chi"]))
    row = {"run": run_spec.run, "controller": run_spec.controller,
           "scenario": run_spec.scenario, "point": run_spec.point, "kind": run_spec.kind}
    row.update(run_spec.values)
    row.update(status=result["status"], fault_time=result["fault_time"],
               fault_cause=result["fault_cause"], M_e=m["max_abs_z1"], mu=m["mean_abs_z1"],
               sigma=m["std_abs_z1"], rms=m["rms_z1"], max_abs_u=m["max_abs_u"],
               max_abs_chi1=chi[0], max_abs_chi2=chi[1], max_abs_chi3=chi[2],
               bounds_held=m["bounds_held"], bound_violations=result["bound_violations"],
               samples=result["samples"])
    return row


def run_chunk(payload: dict) -> list[dict]:
    """Rows of the runs ``payload["runs"]`` of ``payload["spec"]`` (a task: runs anywhere the
    package imports, in this process or on a Dask worker)."""
    from .batch import BatchInterrupted, run_batch
    from .study_exec import ChunkInterrupted

    spec = payload["spec"]
    runs = spec.runs()
    chosen = [runs[i] for i in payload["runs"]]
    try:
        results = run_batch([r.config(spec.preset) for r in chosen], spec.duration,
                            spec.steady_window, threads=payload.get("threads"))
    except BatchInterrupted as stop:  # the runs that finished are kept
        raise ChunkInterrupted([make_row(chosen[i], res)
                                for i, res in sorted(stop.results.items())]) from None
    return [make_row(r, res) for r, res in zip(chosen, results)]


def _check_args(args) -> str | None:
    if args.chunk < 1:
        return f"--chunk must be >= 1, got {args.chunk}"
    if args.threads is not None and args.threads < 1:
        return f"--threads must be >= 1, got {args.threads}"
    if args.workers is not None and args.workers < 1:
        return f"--workers must be >= 1, got {args.workers}"
    if args.resume and args.overwrite:
        return "--resume and --overwrite exclude each other"
    if args.report:
        page = Path(args.report)
        problem = (f"{page} exists and is not a regular file"
                   if page.exists() and not page.is_file() else unwritable(page))
        if problem:
            return f"--report {args.report}: {problem}"
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return f"--out {args.out}: exists and is not a directory"
    held = (out / JOURNAL).exists() or any((out / n).exists() for n in OUTPUTS)
    if held and not (args.resume or args.overwrite):
        return (f"--out {args.out}: already holds a study; pass --resume to continue it, "
                f"--overwrite to start afresh, or choose another directory")
    return None


def _progress_bar(total: int, done: int, enabled: bool):
    """A tqdm bar (runs done, faults so far, time left) and its update function."""
    if not enabled:
        return None, lambda done, total, faults: None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, unit="run", desc="study", file=sys.stderr,
               dynamic_ncols=True)

    def update(done_now: int, total_now: int, faults: int) -> None:
        bar.n = done + done_now
        bar.set_postfix(faults=faults, refresh=False)
        bar.refresh()

    return bar, update


def _execute(args, spec, journal) -> list[dict]:
    from .study_exec import chunk_runs, execute

    total = len(spec.runs())
    done = journal.done_runs()
    threads = args.threads if args.threads is not None else (
        1 if (args.workers or args.scheduler) else None)
    chunks = [{"runs": c, "spec": spec, "threads": threads}
              for c in chunk_runs(total, args.chunk, skip=done)]
    bar, update = _progress_bar(total, len(done), not args.no_progress)
    try:
        execute(chunks, run_chunk, scheduler=args.scheduler, workers=args.workers,
                on_rows=journal.append, progress=update)
    finally:
        if bar is not None:
            bar.close()
    return journal.rows()


def _write_outputs(args, spec, rows: list[dict], wall: float) -> None:
    from . import study_report as report

    out = Path(args.out)
    report.write_table(rows, spec, out / "runs.csv")
    summary = report.summarize(rows, spec)
    worst = report.worst_cases(rows, spec)
    page = Path(args.report) if args.report else out / "REPORT.md"
    fig_dir = page.parent / "figures" / spec.name if args.report else out / "figures"
    figures = []
    if not args.no_figures:
        from .study_figures import write_figures

        figures = write_figures(rows, spec, fig_dir)
    links = [str(Path(f).relative_to(page.parent)) for f in figures]
    (out / "metrics.json").write_text(json.dumps(
        {"study": spec.name, "spec": str(args.spec), "runs": len(rows), "wall_time": wall,
         "summary": summary, "worst_cases": worst}, indent=2, allow_nan=False) + "\n")
    command = " ".join(["scripts/study.sh", "--spec", shlex.quote(str(args.spec)), "--out",
                        shlex.quote(str(args.out))] + (
        ["--report", shlex.quote(str(args.report))] if args.report else []) + (
        ["--no-figures"] if args.no_figures else []))
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(report.markdown(spec, summary, worst, links, command))


def _body(args) -> int:
    from .study_exec import Journal, StudyExecError, spec_hash
    from .study_spec import load_spec

    problem = _check_args(args)
    if problem:
        return fail(PROG, problem)
    try:
        spec = load_spec(args.spec)
        total = len(spec.runs())
    except ParamError as exc:
        return fail(PROG, str(exc))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        journal = Journal(out / JOURNAL, spec_hash({"spec": Path(args.spec).read_text()}),
                          overwrite=args.overwrite)
    except (OSError, StudyExecError) as exc:
        return fail(PROG, f"--out {args.out}: {exc}")
    start = time.perf_counter()
    try:
        rows = _execute(args, spec, journal)
        wall = time.perf_counter() - start
        _write_outputs(args, spec, rows, wall)
    except KeyboardInterrupt:
        kept = len(journal.done_runs())
        print(f"{PROG}: stopped by {signal_name()}: {kept} of {total} runs are kept in "
              f"{out / JOURNAL}; resume with: scripts/study.sh --spec {shlex.quote(args.spec)} "
              f"--out {shlex.quote(args.out)} --resume", file=sys.stderr, flush=True)
        return exit_status()
    except StudyExecError as exc:
        status = 2 if "scheduler" in str(exc) or "worker" in str(exc) else 1
        return fail(PROG, str(exc), status)
    faults = sum(r["status"] != "ok" for r in rows)
    print(f"{PROG}: {len(rows)} runs ({faults} faulted) in {wall:.1f} s; results in {out}"
          + (f", report {args.report}" if args.report else ""), file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``scripts/study.sh``; SIGINT/SIGTERM: one line, 130/143, the journal kept."""
    args = build_parser().parse_args(argv)
    catch_signals()
    try:
        return _body(args)
    except KeyboardInterrupt:  # before the journal was open
        print(f"{PROG}: stopped by {signal_name()} before the runs began", file=sys.stderr,
              flush=True)
        return exit_status()
    except Exception as exc:  # noqa: BLE001 - never a traceback for a user
        return fail(PROG, f"{type(exc).__name__}: {exc}", 1)


if __name__ == "__main__":
    sys.exit(main())
