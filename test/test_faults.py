"""Fault injection: SIGKILL and SIGSTOP of each node during lockstep and realtime runs.

For every case a real ``scripts/launch.sh`` graph runs; one second into the run one node gets
SIGKILL, or SIGSTOP and SIGCONT ``STOP_S`` seconds later. Checked for each:

* the graph stops, or degrades, as documented in docs/RELIABILITY.md (the exit status of
  launch.sh, the node it names, the recorder's verdict);
* the recording up to the fault is readable, its states run from sample 0, and every gap
  (counted here from the states read back) is the recorder's own ``lost_total`` and shows in
  the exit status (5);
* the plant's status on /diagnostics in the recording (after a pause: OK with the run
  finished in lockstep, WARN for the late commands in realtime; after a kill nobody says the
  run finished: the statuses stop); every other node's worst status (OK; the recorder WARN
  when samples never reached it; in realtime the paused controller WARN:
  ``Expected.others``);
* no process of the run is left.

The measured outcome of every case (and the other reliability cases of the suite's sibling
tests) goes into a table: ``out/reliability/RELIABILITY.md`` on every run, and
``docs/RELIABILITY.md`` when ``AXIS_RELIABILITY_DOCS=1`` (``scripts/reliability.sh``).
Marker ``faults`` (``scripts/test.sh -m faults`` runs only these).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from ros_helpers import REPO_ROOT

pytest.importorskip("rclpy")

from axis_common.codec import decode_rows  # noqa: E402
from axis_common.contract import PLANT_LOG, PLANT_STATUS, STATE  # noqa: E402
from axis_runtime import mcap_reader  # noqa: E402
from axis_common.health import TASKS  # noqa: E402
from axis_runtime.health_log import read_statuses, worst  # noqa: E402
from process_helpers import alive, processes_with, wait_text  # noqa: E402
from reliability_table import Case, record_case  # noqa: E402

pytestmark = pytest.mark.faults

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
LOG = PLANT_LOG.topic()
STOP_S = 1.5  # a pause DDS recovers from within command_timeout (5 s): see expected()
NODES = ("hydraulic_plant", "ppc_controller", "reference_gen", "recorder")
# long enough that the run is still going when the node is signalled (0.5 s of wall time after
# the plant starts, about 0.7 s of a lockstep run) and, after a SIGSTOP, for 1.5 s more
MODES = {
    "lockstep": ["--duration", "3"],
    # realtime: AAC holding r = 0, as the realtime tests, in separate processes (the fault of
    # one node must not take the others with it: the composed node is one process)
    "realtime": ["--mode", "realtime", "--duration", "3.5", "--controller", "aac",
                 "--scenario", "constant", "--set", "ppc_controller/valve_command_limit=0.2"],
}


@dataclass
class Expected:
    """What the case must show: launch.sh's status, the node it names (or none), and whether
    the recording is finished (summary written) and complete (no sample lost)."""

    status: tuple[int, ...]  # launch.sh's exit status: one of these
    named: str | None
    finished: bool
    complete: bool | None  # None: either, but a loss is counted and gives status 5
    what: str  # the documented behaviour, one line

    def health(self, action: str, mode: str) -> tuple[str, str] | None:
        """The plant's worst status on /diagnostics, (level, words of its message): a pause
        finishes the run (lockstep: OK; realtime: WARN, late commands); after a kill none
        (launch.sh interrupts the others at once: their statuses stop, nobody says the run
        finished, which an aggregator shows as stale)."""
        if action == "SIGKILL":
            return None
        return ("OK", "run finished") if mode == "lockstep" else ("WARN", "late commands")

    @staticmethod
    def others(node: str, action: str, mode: str,
               lost_total: int) -> dict[str, tuple[str, str]]:
        """The worst status of each node besides the plant, (level, words of its message):
        OK for a node that ran through; the recorder WARN when samples never reached it (its
        counted loss). Realtime, after a pause: the stopped controller WARN (it resumes at
        the newest state, its bounds' margins gone while the valve was centred); not checked
        there: the controller when another node was paused (its margins then depend on when)
        and the paused reference generator (WARN when the plant outran the samples it had
        published: on an idle machine, not under load). A node whose statuses the recording
        lacks fails the check, except a killed one and a controller killed before its first
        status (once per second of samples)."""
        want = {name: ("OK", "") for name in ("recorder", "reference_gen", "ppc_controller")}
        if lost_total:
            want["recorder"] = ("WARN", "never reached the recorder")
        if action == "SIGKILL":
            want.pop(node, None)
            want.pop("ppc_controller", None)
        elif mode == "realtime":
            if node == "reference_gen":  # WARN when the plant outran its lead: timing
                want.pop("reference_gen")
            if node == "ppc_controller":
                want["ppc_controller"] = ("WARN", "margin")
                # or WARN, outrun: a sender to the stopped controller's shared-memory port can
                # stand up to 1 s in Fast DDS's health check of that port, send lock held
                # (docs/NODES.md, "Tools beside a running graph"): the generator, once in a
                # clean-clone run (1900 samples between two of its reads)
                want["reference_gen"] = ("OK|WARN", "|before its reference was published")
            else:
                want.pop("ppc_controller")
        return want


def expected(node: str, action: str, mode: str) -> Expected:
    if action == "SIGKILL":
        if node == "recorder":
            return Expected((137,), "recorder", False, True,
                            "launch.sh stops the graph and names the recorder; the file lacks "
                            "its summary, every chunk written before the kill is readable")
        return Expected((137,), node, True, True,
                        "launch.sh stops the other nodes, the recorder last (file finished), "
                        "and exits with the killed node's status")
    if node == "recorder":
        return Expected((0, 5), None, True, None,
                        "samples the writers' 1 s histories could not keep for the stopped "
                        "recorder are counted (lost_total): it exits 5 and launch.sh exits 5 "
                        "with the count; nothing lost: status 0. Never a silent gap")
    if mode == "lockstep":
        return Expected((0,), None, True, True,
                        "lockstep waits for the stopped node and finishes the run, if the pause "
                        "plus DDS's repair of what the stopped reader missed (within a writer "
                        "heartbeat period, 0.1 s in launch.sh's profile) stays within "
                        "command_timeout (5 s); else status 3")
    return Expected((0,), None, True, True,
                    "realtime: after safe_command_timeout without a command the plant applies "
                    "u = 0 V (valve centred) until commands return (safe_samples counted); the "
                    "run finishes")


# ------------------------------------------------------------------------------- helpers
def _recording(mcap: Path) -> tuple[bool, int, int, int, int]:
    """(finished, states, samples missing, the recorder's own count of lost states, its
    lost_total over every stream) of a recording. The missing states are counted from the
    states read back: the gaps between 0 and the last one, and, when the plant's final status
    says it finished at sample k, every state after the last recorded one up to k (a tail that
    never reached the recorder)."""
    info = mcap_reader.recording_info(mcap)
    ks = []
    for message in mcap_reader.iter_messages(mcap, [STATE.topic()]):
        rows, _ = decode_rows(message.data, STATE)
        ks.extend(int(row[0]) for row in rows or ())
    final = None
    for message in mcap_reader.iter_messages(mcap, [PLANT_STATUS.topic()]):
        rows, _ = decode_rows(message.data, PLANT_STATUS)
        for row in rows or ():
            if row[PLANT_STATUS.index("finished")] == 1.0 and row[PLANT_STATUS.index("fault")] == 0.0:
                final = int(row[PLANT_STATUS.index("k")])
    unique = set(ks)
    last = max(unique) if unique else -1
    missing = (max(last, -1 if final is None else final) + 1 - len(unique)) if unique else 0
    counts = mcap_reader.read_metadata(mcap).get("counts", {})
    return (not info.truncated, len(unique), missing,
            # states are recorded from plant_log (or, if asked, from state itself)
            int(counts.get(f"lost{STATE.topic()}", 0)) + int(counts.get(f"lost{LOG}", 0)),
            int(counts.get("lost_total", 0)))


def _steps_not_applied(mcap: Path) -> int:
    """The plant_log rows whose state says the step into it did not apply the command due
    (``command_applied == 0``: late, stale or limited)."""
    log = mcap_reader.read_arrays(mcap, [LOG]).get(LOG)
    if log is None or not len(log.data):
        return 0
    return int((log.data[:, log.fields.index("command_applied")] == 0.0).sum())


def _check_steps_not_applied(mcap: Path, plant_log: str, mode: str) -> None:
    """A complete recording's ``command_applied`` against the plant's own counts: none in
    lockstep (no limit in these runs); in realtime at least every safe sample and at most
    the late and safe ones together."""
    done = re.search(r"run finished: .*", plant_log)
    if done is None:  # the plant itself was stopped: no counts to hold it against
        return
    late, safe = (int(re.search(rf"\b{name}=(\d+)", done.group(0)).group(1))
                  for name in ("late", "safe_samples"))
    unapplied = _steps_not_applied(mcap)
    if mode == "lockstep":
        assert unapplied == 0, (unapplied, done.group(0))
    else:
        assert safe <= unapplied <= late + safe, (unapplied, done.group(0))


def _inject(pid: int, action: str) -> None:
    if action == "SIGKILL":
        os.killpg(pid, signal.SIGKILL)
    else:
        os.killpg(pid, signal.SIGSTOP)
        time.sleep(STOP_S)
        os.killpg(pid, signal.SIGCONT)


# ------------------------------------------------------------------------------- the cases
# lockstep: the plant waits for every command, so a pause only lengthens the run (untimed:
# it runs beside other tests); realtime measures lateness and runs alone (serial)
@pytest.mark.parametrize("mode", [pytest.param(m, marks=pytest.mark.untimed)
                                  if m == "lockstep" else m for m in MODES])
@pytest.mark.parametrize("action", ("SIGKILL", "SIGSTOP"))
@pytest.mark.parametrize("node", NODES)
def test_fault(tmp_path, ros_env, node, action, mode):
    out = tmp_path / "run"
    env = dict(ros_env)
    env.pop("AXIS_PARENT_PID", None)
    log = tmp_path / "launch.out"
    with open(log, "w") as f:
        proc = subprocess.Popen(["bash", LAUNCH, "--out", str(out), *MODES[mode]], env=env,
                                stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    pids: dict[str, int] = {}
    try:
        try:
            wait_text(out / "hydraulic_plant.log", "present: starting", 60.0)
        except AssertionError:  # say where the start-up stood: launch.sh's and every log
            logs = [log, *sorted(out.glob("*.log"))] if out.exists() else [log]
            pytest.fail("the plant did not start its run within 60 s; the logs:\n" + "\n".join(
                f"--- {p.name}:\n{p.read_text(errors='replace')[-1500:]}" for p in logs))
        time.sleep(0.5)  # into the run
        pids = {m[0]: int(m[1]) for m in re.findall(r"started (\S+) \(pid (\d+)\)",
                                                     log.read_text())}
        _inject(pids[node], action)
        status = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    left = sorted({p for p in pids.values() if alive(p)} | set(processes_with(str(out))))
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    named = re.search(r"ERROR: node (\S+) ", text)
    finished, states, missing, lost, lost_total = _recording(out / "run")
    want = expected(node, action, mode)
    got_named = named.group(1) if named else None
    if want.complete is None and lost_total:  # a counted loss: the recorder and launch.sh say so
        want.named = "recorder"
    statuses = read_statuses(out / "run")
    health = worst(statuses)
    plant = health.get(f"/axis/hydraulic_plant: {TASKS['hydraulic_plant']}")
    want_health = want.health(action, mode)
    health_ok = (plant is not None and plant.level_name == want_health[0]
                 and want_health[1] in plant.message) if want_health else \
        not any(s.message == "run finished" for s in statuses)
    for name, (levels, phrases) in want.others(node, action, mode, lost_total).items():
        got = health.get(f"/axis/{name}: {TASKS[name]}")  # "A|B": either (level, words)
        health_ok = health_ok and got is not None and any(
            got.level_name == level and words in got.message
            for level, words in zip(levels.split("|"), phrases.split("|")))
    done = re.search(r"done: .*", text)
    timing = re.search(r"late commands (\d+).*max ([\d.]+) ms", done.group(0)) if done else None
    safe = re.findall(r"safe_samples=(\d+)", (out / "hydraulic_plant.log").read_text())
    # every node ends by itself once the plant has finished (a controller paused in realtime
    # resumes at the newest state instead of working through a backlog it never catches up on)
    stopped_late = "nodes still running 15 s after the plant finished" in text
    ok = (not stopped_late and status in want.status and got_named == want.named
          and finished == want.finished
          and states > 0 and missing == lost and want.complete in (None, lost_total == 0)
          and (status == 5) == (lost_total > 0) and not left and health_ok)
    record_case(Case(f"{action} {node}", mode, want.what,
                     f"status {status}" + (f", names {got_named}" if named else "")
                     + f"; recording {'finished' if finished else 'without summary'}, "
                     f"{states} states from 0, {missing} missing, {lost} counted lost "
                     f"(lost_total {lost_total})"
                     + (f"; late commands {timing.group(1)}, period max {timing.group(2)} ms"
                        if timing and mode == "realtime" else "")
                     + (f", safe_samples {safe[-1]}" if safe and mode == "realtime" else "")
                     + (f"; plant diagnostics {plant.level_name} ({plant.message})" if plant
                        else "; no plant diagnostics")
                     + "".join(f", {name.split(': ')[0].rsplit('/', 1)[-1]} {got.level_name}"
                               for name, got in sorted(health.items()) if got is not plant)
                     + f"; {len(left)} process(es) left", ok=ok))
    assert not left, (left, text)
    assert not stopped_late, text
    assert status in want.status, text
    assert got_named == want.named, text
    assert finished == want.finished and states > 0, (finished, states, text)
    assert missing == lost, (missing, lost, text)  # every gap is counted by the recorder
    assert want.complete in (None, lost_total == 0), (lost_total, text)
    assert (status == 5) == (lost_total > 0), (status, lost_total, text)
    if status == 5:
        assert "lost_total=" in text, text
    if finished and lost_total == 0:
        _check_steps_not_applied(out / "run", (out / "hydraulic_plant.log").read_text(), mode)
    assert health_ok, (want_health, {n: (h.level_name, h.message) for n, h in health.items()})
    assert "Traceback" not in text + "".join(p.read_text(errors="replace")
                                             for p in out.glob("*.log"))
