#!/usr/bin/env python3
"""Benchmark the node graph over ROS: lockstep throughput and realtime lateness / jitter.

    scripts/bench.sh lockstep [--duration 10] [--repeats 3] [--variants a,b,..]
                              [--domain-id 31] [--json FILE] [--profile]

Every run is a real ``scripts/launch.sh`` run (recorder, reference generator, controller,
plant; localhost-only discovery; ``--domain-id``), the figures are what the plant reports in
its last log line (``run finished: samples=.. wall=.. late=.. period_p50=..``), so they are
the loop alone, without process start-up. Variants (interleaved, ``--repeats`` rounds, because
the shared machine is noisy: compare within one round):

``lockstep+rec``      lockstep with the recorder (the headline figure)
``lockstep``          lockstep, ``--no-record``
``lockstep+rec:state`` the reference generator follows ``/axis/state`` instead of ``/clock``
``lockstep+rec:lead20`` ``lead_samples = 20`` instead of 200 (not run by default)
``lockstep:composed+rec``, ``lockstep:composed``
                      lockstep with the three nodes in one process (``--compose``)
``realtime+rec``      realtime, recorder on, separate processes
``realtime``          realtime, ``--no-record``
``realtime:fifo+rec`` separate processes under SCHED_FIFO (``--rt-priority 20``)
``realtime:composed+rec``, ``realtime:composed``
                      the three nodes in one process (``--compose``)
``realtime:composed+fifo+rec``, ``realtime:composed+fifo``
                      one process under SCHED_FIFO 20: the recommended realtime arrangement
``realtime:fifo+pin1+rec``, ``realtime:fifo+pin10+rec``
                      separate processes under SCHED_FIFO 20 with a CPU affinity
                      (``scripts/bench/pin_nodes.sh`` as ``PPC_NODE_WRAPPER``): every node on
                      CPU 1, or the plant on CPU 1 and the controller and reference generator
                      on CPU 0 (not run by default)
``sleep``             no ROS: a Python loop sleeping to absolute 0.5 ms deadlines, i.e. what
                      the machine's scheduler alone does to a 2 kHz schedule (run just before
                      the realtime variants, for comparison); ``sleep:fifo`` the same under
                      SCHED_FIFO 20

Lockstep: samples per second of sample time (2000 samples/s = 1.0 x real time; goal >= 1.0,
moonshot 2.0) and CPU time of all processes per sample (start-up included, about 2 s of CPU).
Realtime: fraction of steps whose command was late, of those the steps the plant took on
schedule (within one period of the deadline, i.e. not while catching up after a stall),
p50/p99/max step period, p50/p99 command latency (state k out -> command k in); goal < 1 %
late, p99 period < 1 ms. ``sleep`` counts a wake-up more than one period after its deadline
as late. The realtime runs are the default AAPPC step run (Case 1) with launch.sh's realtime
timing: command k is due at the step k+1 -> k+2 (``command_delay = 1``), compensated by the
controller (``delay_compensation = 1``); a run that faults ends early (noted).

``old:lockstep+rec``, ``old:lockstep``
                      the same runs with the graph of git revision ``--baseline-rev`` (default
                      53d0361, the last revision whose nodes ran the hand-made wait-set loop on
                      rclpy's private layer), extracted with ``git archive`` into a temporary
                      directory and built there with colcon: today's public-API path (raw
                      subscriptions and ``publish(bytes)`` on rclpy's EventsExecutor) against
                      the old lean loop, side by side, interleaved in the same rounds.
                      ``--no-baseline`` leaves them out.

``--profile``: one more lockstep run with every node under cProfile (through launch.sh's
``PPC_NODE_WRAPPER``), printing each node's top functions by own time.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_tree import BASELINE_REV, extract  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "scripts" / "launch.sh"
#: the realtime runs: the default AAPPC step run (Case 1), the configuration of the realtime
#: goals; launch.sh gives realtime the one-sample delay and its compensation
REALTIME_ARGS = ["--mode", "realtime", "--controller", "aappc", "--scenario", "step"]
#: SCHED_FIFO priority of the ``fifo`` variants (launch.sh --rt-priority; the sleep loop too)
FIFO_PRIORITY = 20
COMPOSED = ["--compose"]
FIFO = ["--rt-priority", str(FIFO_PRIORITY)]
VARIANTS = {
    "lockstep+rec": [],
    "lockstep": ["--no-record"],
    "lockstep+rec:state": ["--set", "reference_gen/follow=state"],
    "lockstep+rec:lead20": ["--set", "reference_gen/lead_samples=20"],
    "lockstep:composed+rec": COMPOSED,
    "lockstep:composed": COMPOSED + ["--no-record"],
    "sleep": None,
    "sleep:fifo": None,
    "realtime+rec": REALTIME_ARGS,
    "realtime": REALTIME_ARGS + ["--no-record"],
    "realtime:fifo+rec": REALTIME_ARGS + FIFO,
    "realtime:composed+rec": REALTIME_ARGS + COMPOSED,
    "realtime:composed": REALTIME_ARGS + COMPOSED + ["--no-record"],
    "realtime:composed+fifo+rec": REALTIME_ARGS + COMPOSED + FIFO,
    "realtime:composed+fifo": REALTIME_ARGS + COMPOSED + FIFO + ["--no-record"],
}
#: pinned variants: REALTIME_ARGS through pin_nodes.sh (SCHED_FIFO 20 and a CPU affinity per
#: node), the environment each needs
_PIN = str(Path(__file__).resolve().parent / "pin_nodes.sh")
PINNED = {
    "realtime:fifo+pin1+rec": {"PPC_NODE_WRAPPER": _PIN, "PIN_hydraulic_plant": "1",
                               "PIN_ppc_controller": "1", "PIN_reference_gen": "1"},
    "realtime:fifo+pin10+rec": {"PPC_NODE_WRAPPER": _PIN, "PIN_hydraulic_plant": "1",
                                "PIN_ppc_controller": "0", "PIN_reference_gen": "0"},
}
VARIANTS.update({name: REALTIME_ARGS for name in PINNED})
BASELINE = {"old:lockstep+rec": [], "old:lockstep": ["--no-record"]}
VARIANTS.update(BASELINE)
DEFAULT = ("lockstep+rec", "old:lockstep+rec", "lockstep", "old:lockstep", "lockstep+rec:state",
           "lockstep:composed+rec", "lockstep:composed",
           "sleep", "sleep:fifo", "realtime+rec", "realtime", "realtime:composed+rec",
           "realtime:composed+fifo+rec", "realtime:composed+fifo")
_FIELD = re.compile(r"(\w+)=([-\d.e+inf]+)")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


_SHIM = """# written by scripts/bench.sh lockstep: the baseline tree uses the caller's interpreter
REPO_ROOT="{root}"
PYTHON="{python}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${{ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}}"
set +u  # colcon's setup.bash reads unset variables
# shellcheck disable=SC1091
source "$REPO_ROOT/install/setup.bash"
set -u
"""


def _strip_paths(env: dict, root: Path) -> dict:
    """``env`` without this checkout's install prefix in the search paths (for the baseline)."""
    out = dict(env)
    for key in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        parts = [p for p in out.get(key, "").split(os.pathsep) if p and str(root) not in p]
        out[key] = os.pathsep.join(parts)
    return out


def build_baseline(rev: str, tmp: Path) -> Path:
    """Extract revision ``rev`` of this repository into ``tmp`` and build it with colcon."""
    root = tmp / f"baseline-{rev}"
    root.mkdir()
    extract(rev, root, prog="bench_lockstep")
    env = _strip_paths(os.environ, ROOT)
    build = subprocess.run(
        [sys.executable, "-c", "import sys; from colcon_core.command import main; "
         "sys.argv[0] = 'colcon'; sys.exit(main())", "--log-base", str(root / "log"), "build",
         "--symlink-install", "--base-paths", str(root / "src"), "--build-base",
         str(root / "build"), "--install-base", str(root / "install")],
        cwd=root, env=env, capture_output=True, text=True)
    if build.returncode != 0:
        raise SystemExit(f"bench_lockstep: colcon build of {rev} failed:\n{build.stdout[-2000:]}")
    (root / "scripts" / "env.sh").write_text(_SHIM.format(root=root, python=sys.executable))
    print(f"baseline: revision {rev} built in {root}", flush=True)
    return root


def run_launch(args: list[str], out: Path, domain: int, duration: float,
               env_extra: dict | None = None, root: Path | None = None) -> dict:
    """One launch.sh run (of ``root``, default this checkout); the plant's summary fields plus
    wall and CPU time."""
    base = os.environ if root is None else _strip_paths(os.environ, ROOT)
    env = dict(base, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", **(env_extra or {}))
    launch = LAUNCH if root is None else root / "scripts" / "launch.sh"
    cpu0, t0 = _children_cpu(), time.perf_counter()
    try:
        proc = subprocess.run(["bash", str(launch), "--duration", repr(duration), "--out",
                               str(out), "--domain-id", str(domain), *args], env=env,
                              capture_output=True, text=True, stdin=subprocess.DEVNULL,
                              timeout=5 * duration + 90)
    except subprocess.TimeoutExpired as exc:  # launch.sh stops its nodes on SIGTERM... kill
        proc = subprocess.CompletedProcess(exc.cmd, -1, exc.stdout or "", "timed out")
    total_wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    logs = [out / name for name in ("hydraulic_plant.log", "composed_node.log")]
    log = next((p.read_text() for p in logs if p.exists()), "")
    line = next((ln for ln in reversed(log.splitlines()) if "samples=" in ln), "")
    fields = {k: float(v) for k, v in _FIELD.findall(line)}
    fields.update(ok=proc.returncode == 0, code=proc.returncode, launch_wall=total_wall, cpu=cpu)
    if not fields["ok"]:
        fields["error"] = (proc.stderr or proc.stdout)[-400:]
    return fields


def sleep_loop(duration: float, period: float = 5e-4, fifo: int = 0) -> dict:
    """Absolute-deadline sleep loop without ROS: the scheduler's own jitter (under SCHED_FIFO
    priority ``fifo`` if not 0, as launch.sh --rt-priority runs the nodes)."""
    if fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
        try:
            return sleep_loop(duration, period)
        finally:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    n = int(duration / period)
    now = time.perf_counter
    t0 = now()
    last, periods, late = t0, [], 0
    for k in range(1, n + 1):
        deadline = t0 + k * period
        if (d := deadline - now()) > 0:
            time.sleep(d)
        t = now()
        periods.append(t - last)
        late += t - deadline > period  # would have missed the next sample
        last = t
    periods.sort()
    return {"ok": True, "samples": n, "late": late, "period_p50": 1e3 * periods[n // 2],
            "period_p99": 1e3 * periods[int(0.99 * n)], "period_max": 1e3 * periods[-1]}


def fmt(values: list[float], digits: int = 3) -> str:
    if not values:
        return "-"
    med = statistics.median(values)
    return f"{med:.{digits}f} [{min(values):.{digits}f}-{max(values):.{digits}f}]"


#: the pairs whose throughput shows what the recorder costs the loop: (with, without)
RECORDING_PAIRS = (("lockstep+rec", "lockstep"), ("lockstep:composed+rec", "lockstep:composed"))


def round_ratios(results: dict[str, list[dict]], a: str, b: str) -> list[float]:
    """samples/s of variant ``a`` over ``b``, per round in which both ran fine."""
    if a not in results or b not in results:
        return []
    return [x["samples_per_s"] / y["samples_per_s"] for x, y in zip(results[a], results[b])
            if x.get("ok") and y.get("ok") and x.get("samples_per_s") and y.get("samples_per_s")]


def recording_cost(results: dict[str, list[dict]]) -> None:
    """Print the recorder's cost per round: 1 - (samples/s with it) / (samples/s without it),
    the two runs of a round taken next to each other (the order alternates between rounds)."""
    for rec, bare in RECORDING_PAIRS:
        costs = [1.0 - r for r in round_ratios(results, rec, bare)]
        if costs:
            print(f"recording cost, {bare}, per round: "
                  + ", ".join(f"{100 * c:+.1f} %" for c in costs)
                  + f" (median {100 * statistics.median(costs):+.1f} %)")


def report(results: dict[str, list[dict]], duration: float) -> None:
    print(f"\nmedian [min-max] of {max(len(v) for v in results.values())} interleaved rounds, "
          f"{duration:g} s of sample time each (2000 samples/s = 1.0 x real time)")
    print(f"{'variant':22} {'x real time':>22} {'samples/s':>22} {'CPU us/sample':>18}")
    for name, runs in results.items():
        if "lockstep" not in name:
            continue
        ok = [r for r in runs if r.get("ok") and r.get("samples_per_s")]
        cpu = [1e6 * r["cpu"] / r["samples"] for r in ok if r.get("samples")]
        print(f"{name:22} {fmt([r['realtime_ratio'] for r in ok]):>22} "
              f"{fmt([r['samples_per_s'] for r in ok], 0):>22} {fmt(cpu, 0):>18}"
              + ("" if len(ok) == len(runs) else f"  ({len(runs) - len(ok)} failed)"))
    for name in BASELINE:
        new = name.split(":", 1)[1]
        if name in results and new in results:
            ratios = round_ratios(results, new, name)
            print(f"public path / old lean loop, {new}, per round: "
                  + (", ".join(f"{r:.3f}" for r in ratios) or "-")
                  + (f" (median {statistics.median(ratios):.3f})" if ratios else ""))
    recording_cost(results)
    print(f"\n{'variant':14} {'late %':>20} {'on schedule %':>20} {'period p50 ms':>20} "
          f"{'period p99 ms':>22} {'period max ms':>24} {'cmd latency p50/p99 ms':>24}")
    for name, runs in results.items():
        if "lockstep" in name:
            continue
        ok = [r for r in runs if r.get("samples")]
        late = [100.0 * r["late"] / r["samples"] for r in ok]
        on_time = [100.0 * r["late_on_schedule"] / r["samples"] for r in ok
                   if "late_on_schedule" in r]
        lat = "-"
        if ok and "command_latency_p50" in ok[0]:
            lat = (f"{statistics.median(r['command_latency_p50'] for r in ok):.3f} / "
                   f"{statistics.median(r['command_latency_p99'] for r in ok):.3f}")
        print(f"{name:14} {fmt(late, 2):>20} {fmt(on_time, 2):>20} "
              f"{fmt([r['period_p50'] for r in ok]):>20} "
              f"{fmt([r['period_p99'] for r in ok]):>22} "
              f"{fmt([r['period_max'] for r in ok], 1):>24} {lat:>24}"
              + ("" if all(r.get("ok") for r in runs) else
                 f"  ({sum(not r.get('ok') for r in runs)} run(s) ended early)"))


def profile(tmp: Path, domain: int, duration: float) -> None:
    wrapper = tmp / "profile_node.sh"
    wrapper.write_text('#!/usr/bin/env bash\nname="$1"; shift\n'
                       f'exec "$PYTHON" -m cProfile -o "{tmp}/$name.prof" "$@"\n')
    wrapper.chmod(0o755)
    fields = run_launch(["--no-record"], tmp / "profile", domain, duration,
                        {"PPC_NODE_WRAPPER": str(wrapper)})
    print(f"\nprofiled lockstep run (no recorder): {fields.get('samples_per_s', 0):.0f} "
          f"samples/s under cProfile")
    import pstats

    for name in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_runtime",
     "axis_offline"):
        path = tmp / f"{name}.prof"
        if path.exists():
            print(f"--- {name}: top functions by own time")
            stats = pstats.Stats(str(path))
            stats.sort_stats("tottime").print_stats(8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="sample time per run [s]")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", default=",".join(DEFAULT),
                    help=f"comma-separated subset of {', '.join(VARIANTS)}")
    ap.add_argument("--domain-id", type=int, default=31)
    ap.add_argument("--json", metavar="FILE", help="write every run's figures as JSON")
    ap.add_argument("--profile", action="store_true", help="add a cProfile'd lockstep run")
    ap.add_argument("--baseline-rev", default=BASELINE_REV, metavar="REV",
                    help=f"git revision of the old:* variants (default {BASELINE_REV})")
    ap.add_argument("--no-baseline", action="store_true", help="leave out the old:* variants")
    args = ap.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    if args.no_baseline:
        names = [n for n in names if n not in BASELINE]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}")
    results: dict[str, list[dict]] = {name: [] for name in names}
    with tempfile.TemporaryDirectory(prefix="bench_lockstep_") as tmpdir:
        tmp = Path(tmpdir)
        old_root = build_baseline(args.baseline_rev, tmp) if any(n in BASELINE for n in names) \
            else None
        for rnd in range(args.repeats):
            # alternate the order, so that a drift of the machine within a round does not
            # always favour the same variant of a pair
            for name in (names if rnd % 2 == 0 else names[::-1]):
                if VARIANTS[name] is None:
                    fields = sleep_loop(args.duration,
                                        fifo=FIFO_PRIORITY if name.endswith("fifo") else 0)
                else:
                    out = tmp / f"{name.replace(':', '_').replace('+', '_')}-{rnd}"
                    fields = run_launch(VARIANTS[name], out, args.domain_id, args.duration,
                                        env_extra=PINNED.get(name),
                                        root=old_root if name in BASELINE else None)
                results[name].append(fields)
                brief = {k: fields.get(k) for k in ("samples_per_s", "realtime_ratio", "late",
                                                     "period_p99", "code") if k in fields}
                print(f"round {rnd + 1} {name}: {brief}"
                      + (f" ERROR {fields['error']}" if "error" in fields else ""), flush=True)
        report(results, args.duration)
        if args.profile:
            profile(tmp, args.domain_id, args.duration)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
