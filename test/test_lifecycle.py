"""Managed nodes: the plant and the controller through the standard lifecycle services.

Real processes and DDS: ``launch.sh --managed`` brings the graph up in order; a second
controller (PID, ``-r __node:=ppc_controller_b``) waits in standby; ``scripts/lifecycle.sh``
drives every transition. Checked from the recording (the plant's applied commands) and the
nodes' logs:

- the bring-up order; an unmanaged run and a managed one give the same samples bit for bit;
- activating the second controller while the first is active is refused, naming the first;
  an unknown transition and one the state does not offer are refused with the reason;
- ``switch`` (deactivate one, activate the other) mid-run is bumpless: the applied command
  moves by at most ``switch.max_step`` per sample from the first law's last command until it
  meets the second law's, where the laws' commands differed by more than that;
- the plant deactivated applies the safe command (0 V) with the commands ignored, activated
  applies them again; its shutdown transition ends the run with a finished status.
- realtime: the controller deactivated (the plant centres the valve), then activated: it
  starts from 0 V and moves by at most ``switch.max_step`` per command.
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from process_helpers import stop_processes, wait_text
from ros_helpers import REPO_ROOT, resolve_executable

from axis_common.codec import decode_rows
from axis_common.contract import PLANT_LOG, PLANT_STATUS

LAUNCH = str(REPO_ROOT / "scripts" / "launch.sh")
LIFECYCLE = str(REPO_ROOT / "scripts" / "lifecycle.sh")
A, B, PLANT = "/axis/ppc_controller", "/axis/ppc_controller_b", "/axis/hydraulic_plant"
MAX_STEP = 0.05  # switch.max_step's default [V]
_U, _OK = PLANT_LOG.index("u"), PLANT_LOG.index("command_applied")
pytestmark = pytest.mark.graph
_REACHED = re.compile(r"the law's command reached at sample (\d+) after (\d+) sample")
_OFFSET = re.compile(r"bumpless start at sample (\d+): offset (\S+) V \(from (\S+) V, the "
                     r"law's (\S+) V\) to 0 over (\d+) sample")

_FIFO = 50  # SCHED_FIFO priority of the realtime case's graph
_BUMPLESS = re.compile(r"active from sample (\d+): bumpless start from (\S+) V .* towards the "
                       r"law's (\S+) V")


def _env(domain_id: int) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               ROS_DOMAIN_ID=str(domain_id))
    env.pop("AXIS_PARENT_PID", None)
    return env


def _lifecycle(env: dict, *args: str, timeout_s: float = 60.0,
               fifo: int = 0) -> subprocess.CompletedProcess:
    """scripts/lifecycle.sh ARGS; under SCHED_FIFO at priority ``fifo`` if not 0."""
    return subprocess.run((["chrt", "-f", str(fifo)] if fifo else []) + ["bash", LIFECYCLE, *args],
                          env=env, capture_output=True, text=True, timeout=timeout_s)


def _second_controller(tmp_path: Path, env: dict, run_id: str, *extra: str,
                       fifo: int = 0) -> subprocess.Popen:
    """Controller B: PID, managed, unconfigured until told; the run's id; under SCHED_FIFO
    at priority ``fifo`` if not 0 (as launch.sh --rt-priority starts the graph's nodes)."""
    log = open(tmp_path / "b.log", "w")
    exe = resolve_executable("ppc_controller", "controller_node")
    argv = [sys.executable, exe, "--ros-args", "-r", "__node:=ppc_controller_b", "-r",
            "__ns:=/axis", "-p", "controller_type:=pid", "-p", "lifecycle.autostart:=false",
            "-p", f"run_id:={run_id}", *extra]
    proc = subprocess.Popen((["chrt", "-f", str(fifo)] if fifo else []) + argv, env=env,
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    wait_text(tmp_path / "b.log", "managed: unconfigured", 60.0)
    return proc


def _launch(out: Path, env: dict, *args: str) -> subprocess.Popen:
    log = open(out.parent / f"{out.name}.out", "w")
    return subprocess.Popen(["bash", LAUNCH, "--out", str(out), *args], env=env, stdout=log,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def _plant_rows(run: Path) -> list[tuple]:
    from axis_runtime import mcap_reader

    rows = []
    for message in mcap_reader.iter_messages(run):
        if message.topic == PLANT_LOG.topic():
            block, problem = decode_rows(message.data, PLANT_LOG)
            assert problem is None, problem
            rows += [tuple(r) for r in block]
    return rows


def _final_status(run: Path) -> tuple:
    from axis_runtime import mcap_reader

    statuses = [m for m in mcap_reader.iter_messages(run) if m.topic == PLANT_STATUS.topic()]
    rows, _ = decode_rows(statuses[-1].data, PLANT_STATUS)
    return rows[-1]


def _text(*paths: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text(errors='replace')}" for p in paths if p.exists())


def _wait_samples(path: Path, after: float, timeout_s: float = 60.0) -> None:
    """Until the plant's log shows the run going for ``after`` more seconds of wall time."""
    wait_text(path, "present: starting", timeout_s)
    time.sleep(after)


# ----------------------------------------------------------------------------- lockstep
def _steps(env: dict) -> dict:
    """The transitions of the lockstep case, in order: {what: (status, stdout, stderr)}."""
    plan = (("configure B", ("set", B, "configure")), ("activate B", ("set", B, "activate")),
            ("unknown", ("set", A, "foo")), ("unavailable", ("set", A, "configure")),
            ("get A", ("get", A)), ("switch", ("switch", A, B)),
            ("plant off", ("set", PLANT, "deactivate")),
            ("plant on early", ("set", PLANT, "activate")),
            ("B off", ("set", B, "deactivate")), ("plant on", ("set", PLANT, "activate")),
            ("B on", ("set", B, "activate")), ("end", ("set", PLANT, "shutdown")))
    said = {}
    for what, args in plan:
        result = _lifecycle(env, *args)
        said[what] = (result.returncode, result.stdout.strip(), result.stderr.strip())
        if what == "switch":
            time.sleep(0.5)  # the blend runs its course
        elif what == "B on":
            time.sleep(0.2)  # a part of it (the law wound up against the centred valve)
    return said


def _blends(log: str) -> list[tuple[int, float, float, float, int]]:
    """Each bumpless start the controller logged: (sample, offset, from, the law's, samples),
    the numbers as it printed them (repr: exact)."""
    return [(int(k), float(e), float(f), float(law), int(n))
            for k, e, f, law, n in _OFFSET.findall(log)]


def _check_blend(command: dict[int, float], blend: tuple, step: float, before: float,
                 reached: list[tuple[int, int]], run_end: int, exact: bool = True) -> None:
    """A bumpless start in the commands (by sample): from ``before`` (the command before
    it), the first is the law's plus the offset less one share (the controller's formula,
    the same floating-point operations), at most ``step`` from ``before``; the offset is
    ``from - law`` and lasts the fewest samples that keep a share within ``step``; the
    controller said when it ended (if before ``run_end``, the run's last sample): at its
    last sample when ``exact`` (lockstep), else possibly later (realtime: the first sample
    a controller that fell behind commanded after it)."""
    k, offset, start, law, n = blend
    assert start == before and offset == start - law, (blend, before)
    assert n == max(1, math.ceil(abs(offset) / step - 1e-12)), blend
    if k in command:
        assert command[k] == (law + offset * (n - 1) / n if n > 1 else law), (command[k], blend)
        assert abs(command[k] - before) <= step * (1 + 1e-12)
    # at sample k + n - 1, or (realtime, a controller behind) the first it commanded after
    ends = [(K, done) for K, done in reached if K == k + done - 1 and done >= n]
    assert ends or k + n - 1 > run_end, (blend, reached, run_end)
    assert not ends or not exact or ends[0][1] == n, (blend, ends)


#: B's subscription to the plant's transition events moved to a topic nobody publishes (a
#: remapping of B's own names): B hears none of the plant's transitions, as when its
#: subscription was made on a name the graph did not know yet (a clean-clone run under load:
#: B restarted from its own wound-up 10 V after the plant had been inactive, and the plant
#: stopped at its velocity limit); the command_applied of the states B commanded decides
DEAF = ["-r", f"{PLANT}/transition_event:=/axis/transition_events_nobody_publishes"]


@pytest.mark.slow
@pytest.mark.parametrize("events", ["heard", "missed"])
def test_managed_lockstep_graph_bring_up_refusals_switch_plant_states_and_shutdown(
        tmp_path, ros_domain_id, events):
    env = _env(ros_domain_id)
    out, run_id, step = tmp_path / "run", "lifecycle1", 0.002
    # B's diagnostics in messages of one row: every standby row ends a batch, and the row of
    # the sample its activation commands at once must still reach the recording (lost at a
    # batch's end before: the recorder's status 5 in one clean-clone run)
    b = _second_controller(tmp_path, env, run_id, "-p", f"switch.max_step:={step}",
                           "-p", "diagnostics_batch:=1", *(DEAF if events == "missed" else []))
    # while no controller is active the lockstep plant waits: command_timeout covers that
    launch = _launch(out, env, "--managed", "--scenario", "sine", "--duration", "100",
                     "--run-id", run_id,
                     "--set", "hydraulic_plant/command_timeout=60")
    try:
        _wait_samples(out / "hydraulic_plant.log", 0.5)
        said = _steps(env)
        code = launch.wait(timeout=60)
        b_code = b.wait(timeout=30)
    finally:
        stop_processes(launch, b)
    logs = _text(out.parent / "run.out", *sorted(out.glob("*.log")), tmp_path / "b.log")
    assert code == 0 and b_code == 0, (said, logs)
    bring_up = (out / "lifecycle.log").read_text().splitlines()
    assert bring_up == [f"{PLANT}: configure: unconfigured -> inactive",
                        f"{A}: configure: unconfigured -> inactive",
                        f"{PLANT}: activate: inactive -> active",
                        f"{A}: activate: inactive -> active"], bring_up
    assert said["activate B"][0] == 1 and f"{A} (active)" in said["activate B"][1], said
    assert said["unknown"][0] == 2 and "unknown transition 'foo'" in said["unknown"][2], said
    assert said["unavailable"][0] == 1 and "in state 'active'" in said["unavailable"][2], said
    assert said["get A"] == (0, "active", ""), said
    assert said["switch"][0] == 0 and f"{A}: deactivate: active -> inactive" in \
        said["switch"][1] and f"{B}: activate: inactive -> active" in said["switch"][1], said
    assert said["plant on early"][0] == 1 and f"{B} (active)" in said["plant on early"][1], said
    for key in ("configure B", "plant off", "B off", "plant on", "B on", "end"):
        assert said[key][0] == 0, said

    rows = _plant_rows(out / "run")
    u = [r[_U] for r in rows[:-1]]  # the last row: the final state, no command
    # u[k] was applied as due iff the next state says so (STATE's command_applied)
    applied = [rows[k + 1][_OK] == 1.0 for k in range(len(u))]
    b_log = (tmp_path / "b.log").read_text()
    starts = _BUMPLESS.findall(b_log)
    blends = _blends(b_log)
    reached = [(int(k), int(n)) for k, n in _REACHED.findall(b_log)]
    assert len(starts) == 2 and len(blends) == 2, logs
    (k1, start1, _), (k2, start2, _) = ((int(k), float(a), float(b)) for k, a, b in starts)
    command = dict(enumerate(u))  # lockstep, command_delay 0: command k acts at step k
    assert blends[0][0] == k1 and start1 != 0.0
    _check_blend(command, blends[0], step, u[k1 - 1], reached, len(u) - 1)  # A's last
    # the fewest samples that keep each share within the step (1 when the two laws happened
    # to agree within it at the switch: 1.5 mV apart in one run)
    assert blends[0][4] == max(1, math.ceil(abs(blends[0][1]) / step - 1e-12)), blends[0]
    n1 = blends[0][4]
    # the plant inactive: 0 V applied, flagged, while B's commands came; nothing after B
    # was deactivated until B's second start, from the centred valve
    off = [k for k in range(k1 + n1, k2) if not applied[k]]
    assert off and off == list(range(off[0], k2)) and all(u[k] == 0.0 for k in off), off[:3]
    # the second start, from the centred valve: the law restarted, sample k2 got 0 V, then
    # the blend (to its own target)
    assert start2 == 0.0 and "the law restarts" in b_log and u[k2] == 0.0
    assert blends[1][0] == k2 + 1
    _check_blend(command, blends[1], step, 0.0, reached, len(u) - 1)
    # the shutdown transition: the plant's last step applies the safe command
    end = next(k for k in range(k2, len(u)) if not applied[k])
    assert end == len(u) - 1 and u[end] == 0.0
    status = _final_status(out / "run")
    assert status[PLANT_STATUS.index("finished")] == 1.0 and \
        status[PLANT_STATUS.index("fault")] == 0.0
    assert "run ended by the shutdown transition" in (out / "hydraulic_plant.log").read_text()
    # /diagnostics: B said standby (OK) before its start; A after the switch says standby,
    # OK, or, once its law faulted there (the PID's looser tracking can leave AAPPC's
    # bounds), WARN with the fault: its activation is refused
    from axis_runtime.health_log import read_statuses

    statuses = read_statuses(out / "run")
    b_standby = [st for st in statuses if st.name.startswith(B + ":") and st.t < k1 * 5e-4]
    assert b_standby and all(st.level == 0 and "standby" in st.message for st in b_standby)
    a_after = [st for st in statuses if st.name.startswith(A + ":") and st.t > k1 * 5e-4]
    broken = "its law faulted in standby" in (out / "ppc_controller.log").read_text()
    assert a_after and all((st.level, "standby" in st.message) == (0, True) or
                           (st.level, "activation refused" in st.message) == (1, True)
                           for st in a_after), [(st.level, st.message) for st in a_after]
    assert broken == any(st.level == 1 for st in a_after)


def test_a_managed_lockstep_run_equals_an_unmanaged_one_bit_for_bit(tmp_path, ros_domain_id):
    """launch.sh --managed (the plant and the controller brought up through their lifecycle)
    and a plain launch of the same run: every recorded plant row alike, NaN where NaN."""
    env = _env(ros_domain_id)
    rows = {}
    for name, extra in (("plain", ()), ("managed", ("--managed",))):
        out = tmp_path / name
        proc = _launch(out, env, "--duration", "1", *extra)
        assert proc.wait(timeout=120) == 0, _text(out.parent / f"{name}.out")
        rows[name] = _plant_rows(out / "run")
    assert len(rows["plain"]) == len(rows["managed"]) == 2001

    def same(a: float, b: float) -> bool:
        return a == b or (math.isnan(a) and math.isnan(b))

    assert all(same(a, b) for ra, rb in zip(rows["plain"], rows["managed"])
               for a, b in zip(ra, rb))
    assert (tmp_path / "managed" / "lifecycle.log").read_text().count("-> active") == 2


# ----------------------------------------------------------------------------- realtime
def _known_commands(rows: list[tuple], delay: int) -> dict[int, float]:
    """The commands the plant applied as due, by sample: command j acts over the step
    j + delay -> j + delay + 1, and the state after it says whether it came in time (else the
    plant held the one before, or centred the valve)."""
    return {k - delay: rows[k][_U] for k in range(len(rows) - 1) if rows[k + 1][_OK] == 1.0
            and k >= delay}


@pytest.mark.serial
def test_realtime_switch_and_restart_of_a_controller_are_bumpless(tmp_path, ros_domain_id):
    env = _env(ros_domain_id)
    out, run_id, step = tmp_path / "run", "lifecycle2", 0.001
    # under SCHED_FIFO (how realtime is run here): a starting lifecycle.sh takes about 0.6 s
    # of CPU, which under the normal scheduler makes enough commands late on 2 cores for
    # the realtime loop to fault (docs/NODES.md, "Managed nodes"); B with the realtime
    # timing launch.sh gives the graph's controller
    b = _second_controller(tmp_path, env, run_id, "-p", f"switch.max_step:={step}",
                           "-p", "delay_compensation:=1", fifo=_FIFO)
    configured = _lifecycle(env, "set", B, "configure")  # before the graph: at once
    launch = _launch(out, env, "--managed", "--mode", "realtime", "--controller", "aac",
                     "--duration", "60", "--run-id", run_id, "--rt-priority", str(_FIFO))
    try:
        _wait_samples(out / "hydraulic_plant.log", 1.0)
        said = {"configure B": (configured.returncode, configured.stdout, configured.stderr)}
        for what, args in (("switch", ("switch", A, B)), ("B off", ("set", B, "deactivate")),
                           ("B on", ("set", B, "activate")),
                           ("end", ("set", PLANT, "shutdown"))):
            # at the normal scheduler: a few seconds a call beside the SCHED_FIFO graph; under
            # SCHED_FIFO (below the graph) it used the RT budget the kernel shares among all
            # such tasks, the graph was throttled and its commands came late (1 of 2 tries)
            result = _lifecycle(env, *args, "--timeout", "30")
            said[what] = (result.returncode, result.stdout.strip(), result.stderr.strip())
            time.sleep(0.5)
        code = launch.wait(timeout=60)
        b_code = b.wait(timeout=30)
    finally:
        stop_processes(launch, b)
    logs = _text(out.parent / "run.out", *sorted(out.glob("*.log")), tmp_path / "b.log")
    assert code == 0 and b_code == 0 and all(v[0] == 0 for v in said.values()), (said, logs)
    # the bring-up and the four calls into the run went through the graph agent: no new DDS
    # participant joined the running graph (docs/NODES.md, "Tools beside a running graph")
    served = (out / "graph_agent.log").read_text()
    assert served.count("graph agent: served lifecycle ") == 5, served
    b_log = (tmp_path / "b.log").read_text()
    starts = [(int(k), float(a), float(c)) for k, a, c in _BUMPLESS.findall(b_log)]
    blends = _blends(b_log)
    reached = [(int(k), int(n)) for k, n in _REACHED.findall(b_log)]
    stopped = [int(k) for k in re.findall(r"no commands after sample (\d+)", b_log)]
    assert len(starts) == 2 and len(blends) == 2 and len(stopped) == 1, logs
    (k1, start1, _), (k2, start2, _) = starts
    rows = _plant_rows(out / "run")
    known = _known_commands(rows, 1)  # launch.sh --mode realtime: command_delay 1
    # the switch: from A's last command, or from 0 V once the valve was centred
    first_line = next(line for line in b_log.splitlines() if "bumpless start from" in line)
    before = 0.0 if "centred since" in first_line else known.get(blends[0][0] - 1, start1)
    _check_blend(known, blends[0], step, before, reached, len(rows) - 1, exact=False)
    # deactivated: no command of B after its last; the plant centres the valve after
    # safe_command_timeout (40 samples) and holds it there until B's restart, from 0 V
    assert not [k for k in known if stopped[0] < k < k2 - 1], "commands while inactive"
    centred = [r[_U] for r in rows if stopped[0] + 1 + 40 + 1 < r[0] < k2]
    assert centred and all(u == 0.0 for u in centred)
    assert start2 == 0.0 and "centred since" in b_log
    _check_blend(known, blends[1], step, 0.0, reached, len(rows) - 1, exact=False)


# ----------------------------------------------------------------------------- bad input
def test_bad_transitions_names_and_graph_shapes_are_refused_with_the_reason(tmp_path,
                                                                           ros_domain_id):
    env = _env(ros_domain_id)
    cases = {
        ("set", A, "reboot"): (2, "unknown transition 'reboot' (one of configure, cleanup, "
                                  "activate, deactivate, shutdown)"),
        ("set", "/axis/no such", "activate"): (2, "is not a valid node name"),
        ("set", A, "activate", "--timeout", "1"): (2, f"node '{A}' offers no get_state service"),
        ("set", A): (2, "'set' needs one transition"),
        ("switch", A): (2, "'switch' needs two controllers"),
    }
    for args, (status, text) in cases.items():
        result = _lifecycle(env, *args)
        assert result.returncode == status and text in result.stderr, (args, result.stderr)
        assert "Traceback" not in result.stderr
    launch = subprocess.run(["bash", LAUNCH, "--managed", "--compose", "--out",
                             str(tmp_path / "c")], env=env, capture_output=True, text=True,
                            timeout=120)
    assert launch.returncode == 2 and "--managed needs the nodes in their own processes" in \
        launch.stderr, launch.stderr
    params = tmp_path / "managed.yaml"
    params.write_text("/**/hydraulic_plant:\n  ros__parameters:\n    lifecycle.autostart: false\n")
    composed = subprocess.run(
        [sys.executable, resolve_executable("axis_runtime", "composed_node"), "--ros-args",
         "--params-file", str(params)], env=env, capture_output=True, text=True, timeout=120)
    assert composed.returncode == 2 and "lifecycle.autostart = false needs the nodes in " \
        "their own processes" in composed.stderr, composed.stderr[-2000:]
