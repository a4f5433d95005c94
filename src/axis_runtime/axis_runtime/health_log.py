"""The nodes' diagnostics in a recording: every status on /diagnostics, and each node's worst.

Main entries: :class:`Status`, :func:`read_statuses` (a recording's ``/diagnostics``, decoded
by rclpy), :func:`worst` (each status name's highest level and its reasons). The report shows
them (``report.sh``); docs/NODES.md, "Diagnostics".
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from axis_common.health import DIAGNOSTICS_TOPIC, LEVEL_NAMES
from . import mcap_reader

__all__ = ["Status", "read_statuses", "worst"]


@dataclass(frozen=True)
class Status:
    """One diagnostic status: its stamp [s], name (``/ns/node: task``), level, message and
    key values."""

    t: float
    name: str
    level: int
    message: str
    values: dict

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES.get(self.level, f"level {self.level}")


def read_statuses(path) -> list[Status]:
    """Every status of every DiagnosticArray on ``/diagnostics`` in the recording ``path``
    (file order; none if it has no such topic; a message that is not a DiagnosticArray is
    skipped). Raises mcap_reader.RecordingError."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    out = []
    for message in mcap_reader.iter_messages(path, [DIAGNOSTICS_TOPIC]):
        try:
            array = deserialize_message(bytes(message.data), DiagnosticArray)
        except RuntimeError:  # rclpy: not a DiagnosticArray's CDR (another tool's topic)
            continue
        t = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
        for s in array.status:
            out.append(Status(t, s.name, s.level[0] if isinstance(s.level, bytes) else s.level,
                              s.message, {kv.key: kv.value for kv in s.values}))
    return out


def worst(statuses: Iterable[Status]) -> dict[str, Status]:
    """Each status name's first status of its highest level (of a name that was always OK,
    its last status)."""
    out: dict[str, Status] = {}
    for s in statuses:
        seen = out.get(s.name)
        if seen is None or s.level > seen.level or (s.level == seen.level
                                                    and s.level == 0):
            out[s.name] = s
    return out
