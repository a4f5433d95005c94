"""The nodes' health as ROS diagnostics: a level, a reason and key values per node and period.

Main entries: :data:`DIAGNOSTICS_TOPIC`, the levels (:data:`OK`, :data:`WARN`, :data:`ERROR`:
diagnostic_msgs/DiagnosticStatus's), :class:`Health`, :func:`plant_health` (from the plant's
status rows), :func:`bound_health` (from a law's bound ratios), the threshold parameters
(:data:`LATE_WARN`, :data:`MARGIN_WARN`), :class:`DiagnosticsPublisher` (a node's
``/diagnostics`` writer; it imports rclpy and diagnostic_msgs when made) and
:class:`BoundMonitor` (a controller's, from its diagnostics blocks). What each level
means: docs/NODES.md, "Diagnostics".
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from axis_common.paramspec import ParamSpec

__all__ = ["DIAGNOSTICS_TOPIC", "DIAGNOSTIC_ARRAY_TYPE", "OK", "WARN", "ERROR", "LEVEL_NAMES",
           "Health", "LATE_WARN", "MARGIN_WARN", "PLANT_FAULTS", "plant_health", "bound_health",
           "recorder_health", "reference_health", "standby_health", "TASKS",
           "DiagnosticsPublisher", "BoundMonitor"]

#: Where every node's diagnostics go: the global topic diagnostic aggregators, rqt_robot_monitor
#: and Foxglove's Diagnostics panel read (the node's name and namespace are in each status).
DIAGNOSTICS_TOPIC = "/diagnostics"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
#: each node's task, by its default name: its status is named "<node's full name>: <task>"
TASKS = {"hydraulic_plant": "axis", "ppc_controller": "control", "reference_gen": "reference",
         "recorder": "recording"}
OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}

LATE_WARN = ParamSpec(
    "diagnostics.late_warn", 0.01, "1",
    "Diagnostics: the share of a status period's samples with a late command (or a safe or "
    "limited step) above which the plant's status on /diagnostics is WARN",
    min=0.0, max=1.0, read_only=True)
MARGIN_WARN = ParamSpec(
    "diagnostics.margin_warn", 0.1, "1",
    "Diagnostics: the margin 1 - max |chi_i| of a prescribed bound over a status period below "
    "which the controller's status on /diagnostics is WARN (laws without bounds: never)",
    min=0.0, max=1.0, read_only=True)

#: the plant status's fault codes (contract.PLANT_STATUS) -> (level, reason)
PLANT_FAULTS = {
    1.0: (ERROR, "plant fault (end stop or non-finite state)"),
    2.0: (ERROR, "missing peer or command timeout"),
    3.0: (WARN, "interrupted (SIGINT/SIGTERM)"),
    4.0: (ERROR, "a command of another run"),
    5.0: (ERROR, "a stroke or velocity limit stopped the run"),
}


@dataclass(frozen=True)
class Health:
    """One status: level (:data:`OK` ...), message (the reasons, ``; ``-separated, or ``ok``)
    and key values (name, text) as diagnostic_msgs/KeyValue holds them."""

    level: int
    message: str
    values: tuple[tuple[str, str], ...] = ()


def _text(x: float) -> str:
    return "nan" if isinstance(x, float) and math.isnan(x) else f"{x:.6g}"


def plant_health(row: Mapping[str, float], before: Mapping[str, float] | None,
                 late_warn: float) -> Health:
    """The plant's health at a status ``row`` (contract.PLANT_STATUS fields by name), counting
    what happened since the status ``before`` (None: since the start): a fault is ERROR (an
    interruption WARN); late commands, safe samples or limited samples over more than
    ``late_warn`` of the period's samples are WARN, as is any safe or limited sample."""
    k0 = before["k"] if before else 0.0
    samples = max(1.0, row["k"] - k0)
    delta = {n: row[n] - (before[n] if before else 0.0)
             for n in ("late_commands", "missing_commands", "safe_samples", "limit_samples")}
    level, reasons = OK, []
    fault = row["fault"]
    if fault != 0.0:
        level, reason = PLANT_FAULTS.get(fault, (ERROR, f"fault {fault:g}"))
        reasons.append(reason)
    share = delta["late_commands"] / samples
    if share > late_warn:
        level = max(level, WARN)
        reasons.append(f"late commands {share:.2%} of the last {samples:.0f} samples "
                       f"(diagnostics.late_warn {late_warn:.2%})")
    for name, what in (("safe_samples", "the safe command (no command within "
                                        "safe_command_timeout)"),
                       ("limit_samples", "the safe command at a stroke or velocity limit")):
        if delta[name] > 0.0:
            level = max(level, WARN)
            reasons.append(f"{what} on {delta[name]:.0f} of the last {samples:.0f} samples")
    if not reasons:
        reasons.append("run finished" if row["finished"] == 1.0 else "ok")
    values = tuple((n, _text(row[n])) for n in (
        "k", "t", "late_commands", "missing_commands", "safe_samples", "limit_samples",
        "period_p99", "param_revision", "finished", "fault"))
    return Health(level, "; ".join(reasons), values)


def bound_health(names: Sequence[str], peaks: Sequence[float], fault: str,
                 margin_warn: float, k: float, t: float) -> Health:
    """A controller's health over a period: ``peaks`` the largest ``|chi_i|`` of each bound
    ``names`` (nan: none seen), ``fault`` the fault's text or ``""``. A fault is ERROR; a
    margin ``1 - max |chi_i|`` under ``margin_warn`` is WARN."""
    level, reasons = OK, []
    if fault:
        level = ERROR
        reasons.append(fault)
    for name, peak in zip(names, peaks):
        if math.isfinite(peak) and 1.0 - peak < margin_warn:
            level = max(level, WARN)
            reasons.append(f"bound {name} margin {1.0 - peak:.3f} (max |{name}| {peak:.3f}; "
                           f"diagnostics.margin_warn {margin_warn:g})")
    values = (("k", _text(k)), ("t", _text(t)),
              *((f"max_abs_{n}", _text(p)) for n, p in zip(names, peaks)))
    return Health(level, "; ".join(reasons) or "ok", values)


def standby_health(state: str, broken: str, k: float, t: float) -> Health:
    """A managed controller that is not active (``state``): OK in standby (its law runs, no
    command), WARN once its law faulted there (``broken``, the reason: activation refused)."""
    if broken:
        return Health(WARN, f"{state}: {broken}; activation refused",
                      (("state", state), ("k", _text(k)), ("t", _text(t))))
    return Health(OK, f"{state}: standby, the law runs without commanding",
                  (("state", state), ("k", _text(k)), ("t", _text(t))))


def recorder_health(lost: int, lost_before: int, error: str, messages: int,
                    t: float) -> Health:
    """The recorder's health: ERROR once writing failed (``error``, the reason), WARN while
    samples never reached it since the status before (``lost`` against ``lost_before``, the
    gaps it counts); values: messages received, samples lost in all, the newest sample time."""
    level, reasons = OK, []
    if error:
        level = ERROR
        reasons.append(f"writing failed: {error}")
    if lost > lost_before:
        level = max(level, WARN)
        reasons.append(f"{lost - lost_before} sample(s) never reached the recorder "
                       f"({lost} in all): the recording is incomplete")
    return Health(level, "; ".join(reasons) or "ok",
                  (("messages", str(messages)), ("lost_total", str(lost)), ("t", _text(t))))


def reference_health(scenario: str, published_to: int, progress: int, overruns: int,
                     settled_from: int, revision: int, t: float) -> Health:
    """The reference generator's health: WARN if the plant ran ahead of what it had published
    since the status before (``overruns`` times: the controller waited for the reference);
    OK otherwise, saying a live change's transition while it runs (until ``settled_from``)."""
    level, reasons = OK, []
    if overruns:
        level = WARN
        reasons.append(f"the plant ran ahead of the published reference {overruns} time(s) "
                       f"(a larger lead_samples avoids that)")
    if settled_from > published_to >= 0:
        reasons.append(f"a parameter change's transition runs until sample {settled_from}")
    values = (("scenario", scenario), ("published_to", str(published_to)),
              ("plant_progress", str(progress)), ("param_revision", str(revision)),
              ("t", _text(t)))
    return Health(level, "; ".join(reasons) or "ok", values)


class DiagnosticsPublisher:
    """A node's writer of ``diagnostic_msgs/DiagnosticArray`` on :data:`DIAGNOSTICS_TOPIC`:
    one status named ``<node's full name>: <task>`` with the graph's namespace as its
    hardware id, stamped with the sample time; ``run_id()`` is the run's id, a key value."""

    def __init__(self, node, task: str, run_id=lambda: "") -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.qos import QoSProfile

        self.run_id = run_id  # () -> the run's id (a key value of every status)
        self._types = DiagnosticArray, DiagnosticStatus, KeyValue
        self.name = f"{node.get_fully_qualified_name()}: {task}"
        self.hardware_id = node.get_namespace()
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, QoSProfile(depth=10))

    def message(self, health: Health, t: float):
        """The DiagnosticArray of ``health`` at sample time ``t`` [s]."""
        array_type, status_type, key_value = self._types
        msg = array_type()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(t * 1e9)),
                                                                1_000_000_000)
        status = status_type(level=bytes([health.level]), name=self.name,
                             message=health.message, hardware_id=self.hardware_id)
        status.values = [key_value(key=k, value=v) for k, v in health.values]
        status.values.append(key_value(key="run_id", value=str(self.run_id())))
        msg.status = [status]
        return msg

    def publish(self, health: Health, t: float):
        """Publish the status of ``health`` at sample time ``t`` [s]; returns the message."""
        msg = self.message(health, t)
        self.pub.publish(msg)
        return msg


class BoundMonitor:
    """A controller's health from its diagnostics blocks: the peaks of the law's bound ratios
    ``|chi_i|`` since the last status, published every ``every`` samples (:func:`bound_health`),
    and a last status at the end of the run or at a fault."""

    def __init__(self, publisher: DiagnosticsPublisher, fields: Sequence[str],
                 bounds: Sequence[str], margin_warn: float, every: int) -> None:
        self.publisher, self.bounds, self.margin_warn = publisher, tuple(bounds), margin_warn
        self.width, self.every = len(fields), max(1, int(every))
        self.columns = [fields.index(b) for b in self.bounds]
        self.peaks = np.full(len(self.columns), np.nan)
        self.next_k = self.every
        self.k = self.t = 0.0
        self.fresh = False  # rows since the last status

    def block(self, rows: Sequence[float]) -> None:
        """A diagnostics block just published (flat rows ``k, t, ...``): the peaks, and the
        status once its last sample reaches the next multiple of ``every``."""
        if not len(rows):
            return
        self.fresh = True
        if self.columns:  # a law without bounds needs no array
            chi = np.abs(np.asarray(rows, dtype=float).reshape(-1, self.width)[:, self.columns])
            chi[~np.isfinite(chi)] = np.nan  # a non-finite row (a fault) is no peak
            self.peaks = np.fmax(self.peaks, np.fmax.reduce(chi, axis=0))
        self.k, self.t = float(rows[-self.width]), float(rows[-self.width + 1])
        if self.k >= self.next_k:
            self.publish()
            self.next_k = (int(self.k) // self.every + 1) * self.every

    def publish(self, fault: str = "") -> None:
        """The status of the peaks since the last one (then cleared); nothing without a fault
        and without a row since the last status (the run's end right after one)."""
        if not (fault or self.fresh):
            return
        self.publisher.publish(bound_health(self.bounds, self.peaks.tolist(), fault,
                                            self.margin_warn, self.k, self.t), self.t)
        self.peaks[:] = np.nan
        self.fresh = False
