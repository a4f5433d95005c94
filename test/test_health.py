"""The nodes' health as diagnostics levels: the plant's from its status rows, the
controller's from its bound ratios (axis_common.health). The statuses of real runs:
test_nodes_lockstep.py (clean and faulted lockstep runs), test_faults.py (fault injection).
"""
from __future__ import annotations

import math

import pytest

from axis_common.contract import PLANT_STATUS
from axis_common.health import ERROR, OK, WARN, bound_health, plant_health

pytestmark = pytest.mark.unit


def status(k, **values):
    row = dict.fromkeys(PLANT_STATUS.fields, 0.0)
    row.update(k=float(k), t=k * 5e-4, **values)
    return row


def test_a_clean_period_is_ok_and_the_last_status_says_finished():
    before = status(2000)
    assert plant_health(status(4000), before, 0.01).level == OK
    assert plant_health(status(4000), before, 0.01).message == "ok"
    done = plant_health(status(4000, finished=1.0), before, 0.01)
    assert (done.level, done.message) == (OK, "run finished")
    assert dict(done.values)["k"] == "4000"


@pytest.mark.parametrize("fault, level, words", [
    (1.0, ERROR, "plant fault"), (2.0, ERROR, "missing peer"), (3.0, WARN, "interrupted"),
    (4.0, ERROR, "another run"), (5.0, ERROR, "limit"), (9.0, ERROR, "fault 9")])
def test_a_fault_is_an_error_an_interruption_a_warning(fault, level, words):
    health = plant_health(status(100, fault=fault), None, 0.01)
    assert health.level == level and words in health.message


def test_late_commands_warn_over_the_share_of_the_period_only():
    """Counted since the status before: 25 late of 2000 samples is 1.25 % (> 1 %), whatever
    came late before that status."""
    before = status(2000, late_commands=500.0)
    assert plant_health(status(4000, late_commands=520.0), before, 0.01).level == OK
    warn = plant_health(status(4000, late_commands=525.0), before, 0.01)
    assert warn.level == WARN and "late commands 1.25% of the last 2000 samples" in warn.message
    assert plant_health(status(4000, late_commands=525.0), before, 0.02).level == OK


@pytest.mark.parametrize("name, words", [("safe_samples", "safe command (no command"),
                                         ("limit_samples", "stroke or velocity limit")])
def test_any_safe_or_limited_sample_warns(name, words):
    before = status(2000, **{name: 7.0})
    assert plant_health(status(4000, **{name: 7.0}), before, 0.01).level == OK
    health = plant_health(status(4000, **{name: 8.0}), before, 0.01)
    assert health.level == WARN and words in health.message and "1 of the last 2000" in \
        health.message


def test_a_fault_keeps_its_error_beside_the_warnings():
    health = plant_health(status(4000, fault=2.0, safe_samples=40.0), status(2000), 0.01)
    assert health.level == ERROR
    assert health.message.startswith("missing peer") and "safe command" in health.message


def test_a_bound_margin_under_the_threshold_warns():
    names = ("chi1", "chi2", "chi3")
    assert bound_health(names, [0.2, 0.5, 0.89], "", 0.1, 10, 0.005).level == OK
    warn = bound_health(names, [0.2, 0.95, math.nan], "", 0.1, 10, 0.005)
    assert warn.level == WARN and "bound chi2 margin 0.050" in warn.message
    assert "chi3" not in warn.message and dict(warn.values)["max_abs_chi3"] == "nan"
    fault = bound_health(names, [1.2, 0.1, 0.1], "prescribed bound violated", 0.1, 10, 0.005)
    assert fault.level == ERROR and fault.message.startswith("prescribed bound violated")
    assert bound_health((), [], "", 0.1, 10, 0.005).level == OK  # a law without bounds


def test_the_recorder_warns_while_samples_are_lost_and_errs_when_writing_fails():
    from axis_common.health import recorder_health

    assert recorder_health(5, 5, "", 100, 1.0).level == OK  # lost before the last status
    warn = recorder_health(12, 5, "", 100, 1.0)
    assert warn.level == WARN and warn.message.startswith("7 sample(s) never reached")
    assert dict(warn.values)["lost_total"] == "12"
    error = recorder_health(12, 12, "[Errno 28] No space left on device", 100, 1.0)
    assert error.level == ERROR and "No space left" in error.message


def test_the_reference_warns_when_the_plant_ran_ahead_and_says_a_transition_runs():
    from axis_common.health import reference_health

    assert reference_health("step", 2249, 2000, 0, 0, 0, 1.0).message == "ok"
    warn = reference_health("step", 2249, 2000, 3, 0, 0, 1.0)
    assert warn.level == WARN and "ran ahead of the published reference 3 time(s)" in \
        warn.message
    moving = reference_health("sine", 2249, 2000, 0, 6000, 1, 1.0)
    assert moving.level == OK and "transition runs until sample 6000" in moving.message


def test_a_recording_s_diagnostics_read_back_and_a_foreign_message_skipped(tmp_path):
    """health_log reads the statuses rclpy serialized into an MCAP file (this project's
    writer) and skips a /diagnostics message that is not a DiagnosticArray."""
    pytest.importorskip("diagnostic_msgs")
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    from axis_runtime.health_log import read_statuses, worst
    from axis_runtime.mcap_writer import RunWriter

    def array(t_ns, level, message):
        msg = DiagnosticArray()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        msg.status = [DiagnosticStatus(level=bytes([level]), name="/axis/x: y", message=message,
                                       values=[KeyValue(key="k", value="1")])]
        return serialize_message(msg)

    path = tmp_path / "d.mcap"
    with RunWriter(path) as writer:
        writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        writer.write("/diagnostics", array(0, OK, "ok"), 0)
        writer.write("/diagnostics", b"\x00\x01\x00\x00garbage", 1)
        writer.write("/diagnostics", array(1_500_000_000, WARN, "late"), 2)
        writer.write("/diagnostics", array(2_000_000_000, OK, "run finished"), 3)
    statuses = read_statuses(path)
    assert [(s.t, s.level, s.message) for s in statuses] == [
        (0.0, OK, "ok"), (1.5, WARN, "late"), (2.0, OK, "run finished")]
    assert statuses[0].values == {"k": "1"}
    (only,) = worst(statuses).values()
    assert (only.level_name, only.message, only.t) == ("WARN", "late", 1.5)
