"""Hostile and degenerate input: small files that would take the machine, runs that would do
nothing, messages that must lead somewhere (issue 27, items 3-5).

* A YAML alias bomb ("billion laughs": nested anchors and aliases, 10^9 values from a few
  hundred bytes) as a parameter file of scripts/simulate.sh and scripts/launch.sh and as a
  study spec of scripts/study.sh, in bag metadata and in a run_config: one line naming the
  file, status 2, at once, the process's peak RSS bounded (``os.wait4``: that child alone).
* Durations under one sample (T = sample_time = 0.5 ms), inf, nan, negative, huge: refused
  with the reason by launch.sh, simulate.sh and a study spec; never a traceback, never a run
  of 0 samples called a success.
* The number grammar (``axis_common.numbers``): a hint's suggestion is itself accepted (fed
  back); inf and NaN are named; ``--set`` of a parameter the chosen law does not declare is
  refused naming the law; a busy ``--live`` port is refused before anything starts.

Real processes for the scripts (launch.sh with a leased ROS_DOMAIN_ID and LOCALHOST
discovery: it must refuse before any node starts), in-process ``main()`` calls where the
script path is covered. The fault-style cases (bombs, empty runs) go to the reliability
table (``reliability_table.record_case``).
"""
from __future__ import annotations

import os
import re
import resource
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from axis_common.numbers import yaml11_float_text
from axis_common.paramspec import ParamError, ParamSpec, show_value
from axis_common.yaml_io import (MAX_DEPTH, MAX_VALUES, YamlError, parse_yaml, read_number,
                                 read_value)
from reliability_table import Case, record_case
from ros_helpers import REPO_ROOT

pytestmark = pytest.mark.faults

SCRIPTS = REPO_ROOT / "scripts"
MEMORY_LIMIT = 3 << 30  # address space of every process started here: a regression fails
PEAK_MIB = 400  # what a refusal may take (a Python with numpy and rclpy imported: ~60 MiB)
QUICK_S = 15.0  # env.sh, the imports and the refusal (before the fix: 34 s to a MemoryError)


def bomb_lines(levels: int = 9, indent: str = "") -> list[str]:
    """Nested anchors and aliases: list ``i`` holds ten aliases of list ``i - 1``, 10^levels
    values in all, as YAML list items under ``indent``."""
    lines, prev = [], None
    for i in range(levels):
        items = ",".join(['"lol"'] * 10 if prev is None else [f"*a{prev}"] * 10)
        lines.append(f"{indent}- &a{i} [{items}]")
        prev = i
    return lines


def params_bomb(tmp_path: Path) -> Path:
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(["/**/ppc_controller:", "  ros__parameters:", "    k1:",
                               *bomb_lines(indent="      ")]) + "\n")
    return path


def spec_text(duration: str = "1.0", extra: str = "") -> str:
    return (f"name: tiny\nduration: {duration}\nsteady_window: 1.0e-4\ndraws: 1\n"
            "controllers:\n  aappc: {controller_type: aappc}\n"
            f"scenarios:\n  step: {{set: {{scenario: step}}}}\n{extra}")


def spec_bomb(tmp_path: Path) -> Path:
    path = tmp_path / "bomb_spec.yaml"
    path.write_text(spec_text() + "figures:\n  success_grid:\n"
                    + "\n".join(bomb_lines(indent="    ")) + "\n")
    return path


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run_measured(argv, env=None, timeout: float = 60.0):
    """Run ``argv`` in its own session under :data:`MEMORY_LIMIT`; (completed process, wall
    seconds, peak RSS in MiB of that process alone)."""
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        start = time.monotonic()
        proc = subprocess.Popen([str(a) for a in argv], stdout=out, stderr=err, env=env,
                                stdin=subprocess.DEVNULL, preexec_fn=_limit,
                                start_new_session=True)
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - start > timeout:
                os.killpg(proc.pid, signal.SIGKILL)
                os.wait4(proc.pid, 0)
                proc.returncode = -9
                pytest.fail(f"{argv[0]} still running after {timeout} s (killed)")
            time.sleep(0.02)
        elapsed = time.monotonic() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        done = subprocess.CompletedProcess(argv, proc.returncode, out.read(), err.read())
    return done, elapsed, usage.ru_maxrss / 1024


def error_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("env.sh:")]


def one_line(proc, *needles: str, rc: int = 2) -> str:
    """The one error line of ``proc`` (stderr), with every needle; no traceback."""
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text[-3000:]
    assert proc.returncode == rc, (proc.returncode, text[-3000:])
    lines = error_lines(proc.stderr)
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def captured_line(capsys, *needles: str) -> str:
    """The one stderr line an in-process ``main()`` printed, with every needle."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = error_lines(err)
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def shown(line: str, tmp_path: Path) -> str:
    """An error line for the table: without the program's prefix and the temporary paths."""
    return line.split(": error: ", 1)[-1].replace(f"{tmp_path}/", "")[:110]


def record_refusal(case: str, mode: str, expected: str, proc, elapsed: float, rss: float,
                   line: str, tmp_path: Path) -> None:
    ok = proc.returncode == 2 and elapsed < QUICK_S and rss < PEAK_MIB
    record_case(Case(case, mode, expected, f"status {proc.returncode} in {elapsed:.1f} s, "
                     f"peak RSS {rss:.0f} MiB: {shown(line, tmp_path)}", ok))


# ------------------------------------------------------------------ A: alias bombs
def test_alias_bomb_parameter_file_of_simulate_sh_is_refused_at_once(tmp_path):
    bomb = params_bomb(tmp_path)
    proc, elapsed, rss = run_measured([SCRIPTS / "simulate.sh", "--params", bomb,
                                       "--out", tmp_path / "out"])
    line = one_line(proc, str(bomb), f"more than {MAX_VALUES} values", "aliases")
    record_refusal(f"alias bomb (10^9 values, {bomb.stat().st_size} bytes) as simulate.sh "
                   "--params", "in process", "refused at once: one line naming the file, "
                   "status 2, memory flat", proc, elapsed, rss, line, tmp_path)
    assert elapsed < QUICK_S and rss < PEAK_MIB, (elapsed, rss)
    assert not (tmp_path / "out").exists()


def test_alias_bomb_parameter_file_of_launch_sh_is_refused_before_any_node(tmp_path, ros_env):
    bomb = params_bomb(tmp_path)
    proc, elapsed, rss = run_measured([SCRIPTS / "launch.sh", "--params", bomb,
                                       "--out", tmp_path / "run"], env=ros_env)
    line = one_line(proc, str(bomb), f"more than {MAX_VALUES} values")
    record_refusal(f"alias bomb (10^9 values, {bomb.stat().st_size} bytes) as launch.sh "
                   "--params", "lockstep", "refused before any node starts: one line, "
                   "status 2, memory flat", proc, elapsed, rss, line, tmp_path)
    assert elapsed < QUICK_S and rss < PEAK_MIB, (elapsed, rss)
    assert "started" not in proc.stdout and not (tmp_path / "run").exists()


def test_alias_bomb_study_spec_is_refused_at_once(tmp_path):
    bomb = spec_bomb(tmp_path)
    proc, elapsed, rss = run_measured([SCRIPTS / "study.sh", "--spec", bomb, "--out",
                                       tmp_path / "out", "--no-progress"])
    line = one_line(proc, str(bomb), f"more than {MAX_VALUES} values")
    record_refusal(f"alias bomb (10^9 values, {bomb.stat().st_size} bytes) as a study.sh "
                   "spec", "in process", "refused before any run: one line naming the file, "
                   "status 2, memory flat", proc, elapsed, rss, line, tmp_path)
    assert elapsed < QUICK_S and rss < PEAK_MIB, (elapsed, rss)


@pytest.mark.unit
def test_alias_bomb_in_bag_metadata_and_run_config_is_one_error(tmp_path):
    from axis_runtime.bag import resolve
    from axis_runtime.mcap_schema import RecordingError
    from axis_runtime.recording import run_metadata

    bag = tmp_path / "run"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  files:\n"
                                       + "\n".join(bomb_lines(indent="    ")) + "\n")
    start = time.monotonic()
    with pytest.raises(RecordingError, match="not a rosbag2 metadata file") as info:
        resolve(bag)
    assert f"more than {MAX_VALUES} values" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ParamError, match=r"run_config '.*bomb.yaml': refused at line"):
        run_metadata(str(params_bomb(tmp_path)))
    assert time.monotonic() - start < 2.0


@pytest.mark.unit
@pytest.mark.parametrize("text,needle", [
    ("a: &a [*a]\n", "a recursive alias"),
    ("x: " + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "\n", f"deeper than {MAX_DEPTH}"),
    ("a: &a [[[[[[[[1]]]]]]]]\n" + "".join(f"b{i}: &b{i} [*{'a' if i == 0 else f'b{i - 1}'}]\n"
                                            for i in range(60)), f"deeper than {MAX_DEPTH}"),
    ("a: 1\nb: 2\na: 3\n", "duplicate key 'a'"),
    ("a: " + "9" * 5000 + "\n", "4300 digits"),
    ("a: [1, 2\n", "malformed YAML at line 2"),
])
def test_yaml_bounds_refuse_with_one_line(text, needle):
    with pytest.raises(YamlError) as info:
        parse_yaml(text, "f.yaml")
    message = str(info.value)
    assert message.startswith("f.yaml: ") and needle in message and "\n" not in message, message


@pytest.mark.unit
def test_yaml_within_the_bounds_reads_aliases_merges_and_the_shorthand():
    data = parse_yaml("base: &b {k1: 5e-4, k2: 1.0e+3}\nlaw: {<<: *b, k2: 7}\nq: '5e-4'\n"
                      "again: *b\n", "f.yaml")
    assert data["law"] == {"k1": 5e-4, "k2": 7} and data["again"] == {"k1": 5e-4, "k2": 1e3}
    assert data["q"] == "5e-4"  # quoted: a text
    with pytest.raises(YamlError, match="over the limit of 1048576 bytes"):
        parse_yaml("#" * (1 << 20) + "\n", "f.yaml")


@pytest.mark.unit
def test_a_huge_value_is_never_formatted_whole():
    spec = ParamSpec("k", 1.0, "1", "a gain")
    huge = [[0.0] * 1000] * 1000  # 10^6 values, shared rows (what an alias makes)
    start = time.monotonic()
    for value in (huge, "x" * 10 ** 7, {i: i for i in range(10 ** 5)}, 10 ** 5000):
        with pytest.raises(ParamError) as info:
            spec.validate(value)
        assert len(str(info.value)) < 200, str(info.value)[:300]
    assert time.monotonic() - start < 1.0
    assert show_value(huge) == "<a list of 1000 items>"


# ------------------------------------------------------------------ B: runs that do nothing
def test_launch_sh_duration_under_one_sample_is_refused_before_any_node(tmp_path, ros_env):
    proc, elapsed, rss = run_measured([SCRIPTS / "launch.sh", "--duration", "1e-9",
                                       "--out", tmp_path / "run"], env=ros_env)
    line = one_line(proc, "--duration 1e-09 s", "under one sample", "sample_time = 0.0005 s")
    record_refusal("launch.sh --duration 1e-9 (under one sample)", "lockstep",
                   "refused before any node starts (was: 'done: 0 samples', status 0)",
                   proc, elapsed, rss, line, tmp_path)
    assert "started" not in proc.stdout and not (tmp_path / "run").exists()


def test_simulate_sh_duration_under_one_sample_is_refused(tmp_path):
    proc, elapsed, rss = run_measured([SCRIPTS / "simulate.sh", "--duration", "0.0002",
                                       "--out", tmp_path / "out"])
    line = one_line(proc, "--duration 0.0002 s", "under one sample")
    record_refusal("simulate.sh --duration 0.0002 (under one sample)", "in process",
                   "refused before the run (was: a TypeError traceback)", proc, elapsed, rss,
                   line, tmp_path)
    assert not (tmp_path / "out").exists()


@pytest.mark.unit
@pytest.mark.parametrize("text,needle", [
    ("inf", "inf is not a finite number"), ("nan", "nan is not a finite number"),
    (".inf", "inf is not a finite number"), ("-1", "must be > 0 s"), ("0", "must be > 0 s"),
    ("1e300", "over the longest run, 1e+07 s"), ("1" + "0" * 400, "over the longest run"),
    ("1e400", "beyond the range of a double"), ("abc", "'abc' is not a number"),
    ("0.0004999", "under one sample"),
])
def test_simulate_and_launch_refuse_every_bad_duration(tmp_path, capsys, text, needle):
    from axis_offline.simulate_cli import main as simulate_main
    from axis_runtime.launch_config import prepare

    for run in (lambda: simulate_main(["--duration", text, "--out", str(tmp_path / "s")]),
                lambda: prepare(["--duration", text, "--out", str(tmp_path / "l")])):
        try:
            status = run()
        except SystemExit as exc:  # argparse: one line, status 2
            status = exc.code
        assert status == 2
        captured_line(capsys, needle)
    assert not (tmp_path / "s").exists() and not (tmp_path / "l").exists()


@pytest.mark.unit
def test_study_spec_of_runs_under_one_sample_is_refused(tmp_path, capsys):
    from axis_offline.study_cli import main as study_main

    spec = tmp_path / "empty_runs.yaml"
    spec.write_text(spec_text("1.0e-6"))
    start = time.monotonic()
    status = study_main(["--spec", str(spec), "--out", str(tmp_path / "out"), "--no-progress"])
    line = captured_line(capsys, str(spec), "duration", "1e-06 s is under one sample",
                         "sample_time = 0.0005 s")
    elapsed = time.monotonic() - start
    record_case(Case("study.sh with duration: 1.0e-6 (under one sample)", "in process",
                     "refused before any run (was: every run 'ok' with 0 samples)",
                     f"status {status} in {elapsed:.1f} s: {shown(line, tmp_path)}",
                     status == 2))
    assert status == 2 and not (tmp_path / "out").exists()


@pytest.mark.unit
@pytest.mark.parametrize("duration,needle", [
    (".inf", "inf is not a finite number"), (".nan", "nan is not a finite number"),
    ("inf", "inf is not a finite number"), ("-1", "must be > 0 s"),
    ("2.0e+5", "over the limit of 100000 s per run"),
    ("1" + "0" * 400, "beyond the range of a double"),
])
def test_study_spec_refuses_every_bad_duration(tmp_path, duration, needle):
    from axis_offline.study_spec import load_spec

    spec = tmp_path / "spec.yaml"
    spec.write_text(spec_text(duration))
    with pytest.raises(ParamError) as info:
        load_spec(spec)
    assert f"{spec}: duration: " in str(info.value) and needle in str(info.value), info.value


@pytest.mark.unit
def test_study_spec_of_more_than_a_day_of_compute_is_refused(tmp_path):
    from axis_offline.study_spec import MAX_SIMULATED, load_spec

    spec = tmp_path / "spec.yaml"
    spec.write_text(spec_text("9.0e+4").replace("draws: 1", "draws: 200") + "uncertain:\n"
                    "  m: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}\n")
    with pytest.raises(ParamError, match=re.escape(f"over the limit of {MAX_SIMULATED:g} s")):
        load_spec(spec)


# ------------------------------------------------------------------ C: the number grammar
HINTED = ["1e31", "1.0e31", "1e+31", "5e-4", "-2E-3", ".5e3", "1.e5", "7e-12"]


@pytest.mark.unit
@pytest.mark.parametrize("text", HINTED)
def test_a_hint_suggestion_is_accepted_when_fed_back(text):
    """The node's refusal of a text (what ``ros2 param set`` sends for ``text``) names a form
    that plain YAML 1.1 reads as the same double, and that form is accepted."""
    spec = ParamSpec("theta", 1.0, "1", "no range")
    with pytest.raises(ParamError) as info:
        spec.validate(text)
    message = str(info.value)
    suggestion = message.rsplit("write ", 1)[1].rstrip(")")
    assert suggestion == yaml11_float_text(text)
    sent = yaml.safe_load(suggestion)  # ros2 param set: plain YAML 1.1
    assert isinstance(sent, float) and sent == float(text), (text, suggestion, sent)
    assert spec.validate(sent) == float(text)
    assert read_value(suggestion, "x") == read_value(text, "x") == float(text)


@pytest.mark.unit
def test_the_circle_of_theta_max_1_ends_in_a_range_refusal():
    """param.sh set ... theta_max_1 1e31: the value is read as a number (no text hint), and
    is refused for its range; ros2 param set's text gets a suggestion that parses."""
    from ppc_controller.parameters import CONTROLLER_NODE

    spec = CONTROLLER_NODE["theta_max_1"]
    with pytest.raises(ParamError, match=r"= 1e\+31 is out of range: must be <= 1e\+30"):
        spec.validate(read_value("1e31", "x"))
    with pytest.raises(ParamError, match=r"write 1\.0e\+31\)$"):
        spec.validate("1e31")
    with pytest.raises(ParamError, match="out of range") as info:
        spec.validate(yaml.safe_load("1.0e+31"))
    assert "write" not in str(info.value)


@pytest.mark.unit
@pytest.mark.parametrize("text,value", [
    ("500", 500), ("-3", -3), ("5e-4", 5e-4), ("1e31", 1e31), ("1.0e31", 1e31),
    ("1.0e+31", 1e31), ("2E+3", 2000.0), ("0.5", 0.5), (".5", 0.5), ("017", 15),
    ("0x1f", 31), ("1_000", 1000), ("1:30", 90),
])
def test_the_number_grammar_reads_every_number_form(text, value):
    got = read_number(text)
    assert got == value and type(got) is type(value), (text, got)


@pytest.mark.unit
@pytest.mark.parametrize("text", ["inf", "-inf", ".inf", "nan", ".NaN", "Infinity"])
def test_inf_and_nan_are_named_as_such(text, capsys, tmp_path):
    from axis_offline.simulate_cli import main as simulate_main

    word = "nan" if "n" == text.strip(".-").lower()[0] else \
        ("-inf" if text.startswith("-") else "inf")
    with pytest.raises(ValueError, match=f"^{word} is not a finite number$"):
        read_number(text)
    status = simulate_main(["--set", f"ppc_controller/k1={text}", "--out", str(tmp_path)])
    assert status == 2
    captured_line(capsys, f"{word} is not a finite number", "'k1'")


@pytest.mark.unit
@pytest.mark.parametrize("argv,needles", [
    (["--controller", "aappc", "--set", "ppc_controller/pid.kp=5.0"],
     ["pid.kp", "controller_type 'aappc'", "parameter of pid", "--controller pid"]),
    (["--set", "pid.ki=2.0"], ["pid.ki", "parameter of pid"]),
    (["--controller", "pid", "--set", "ppc_controller/k1=500"],
     ["'k1'", "controller_type 'pid'", "aappc, aac"]),
])
def test_set_of_another_laws_parameter_is_refused_naming_the_law(tmp_path, capsys, argv,
                                                                   needles):
    from axis_offline.simulate_cli import main as simulate_main
    from axis_runtime.launch_config import prepare

    assert simulate_main([*argv, "--out", str(tmp_path / "s")]) == 2
    captured_line(capsys, *needles)
    assert prepare([*argv, "--out", str(tmp_path / "l")]) == 2
    captured_line(capsys, *needles)
    assert not (tmp_path / "s").exists() and not (tmp_path / "l").exists()


@pytest.mark.unit
def test_set_of_the_chosen_laws_parameter_is_accepted(tmp_path):
    from axis_runtime.launch_config import prepare

    launch = prepare(["--controller", "pid", "--set", "ppc_controller/pid.kp=5e3",
                      "--out", str(tmp_path / "l")])
    assert not isinstance(launch, int)
    assert "kp: 5000.0" in launch.params.read_text()


@pytest.mark.graph
def test_a_busy_live_port_is_refused_before_anything_starts(tmp_path, ros_env):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc, elapsed, _ = run_measured([SCRIPTS / "launch.sh", "--live", port, "--duration",
                                         "1", "--out", tmp_path / "run"], env=ros_env)
    one_line(proc, f"--live {port}", "in use", "nothing was started", "--live 0")
    assert "started" not in proc.stdout and not (tmp_path / "run").exists()
    assert elapsed < QUICK_S


# --------------------------------------------------------- the number grammar on every command
_EVERY_CLI = (
    ("axis_offline.study_cli", ["--chunk", "inf", "spec.yaml", "--out", "x"], "inf is not a finite number"),
    ("axis_offline.study_cli", ["--chunk", "2.5", "spec.yaml", "--out", "x"], "is not an integer"),
    ("axis_offline.tuning", ["--duration", "nan"], "nan is not a finite number"),
    ("axis_offline.tuning", ["--candidates", "1e400"], "beyond the range of a double"),
    ("axis_offline.tuning", ["--plant", "p.yaml", "--budget", "abc"], "'abc' is not a number"),
    ("axis_offline.identify_cli", ["experiment", "--out", "x", "--duration", ".inf"],
     "inf is not a finite number"),
    ("axis_offline.reproduction", ["--duration", "inf"], "inf is not a finite number"),
    ("axis_runtime.playback", ["--rate", "nan", "bag"], "nan is not a finite number"),
)


@pytest.mark.unit
@pytest.mark.parametrize("module, argv, reason", _EVERY_CLI,
                         ids=[f"{m.split('.')[-1]}-{a[-1] if a[0] == '--chunk' else a[1]}"
                              for m, a, _ in _EVERY_CLI])
def test_every_command_reads_numbers_by_one_grammar_and_refuses_in_one_line(
        module, argv, reason, capsys):
    import importlib

    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2, err
    assert len(err.splitlines()) == 1 and reason in err, err
