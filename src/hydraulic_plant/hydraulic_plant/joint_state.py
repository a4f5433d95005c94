"""The axis as a ROS joint: sensor_msgs/JointState of the measured state, every N samples.

Main entries: :data:`JOINT_STATE_SPECS` (``joint_state.*``), :func:`rate_divides_sample_rate`
(their rule), :func:`divider`, :class:`JointStateEncoder` (the plant node's: the serialized
message of a sample). The layout and what a viewer does with it: docs/NODES.md, "Joint
states". No rclpy at import (the message class is imported by the encoder).
"""
from __future__ import annotations

import struct
from typing import Mapping

from axis_common.paramspec import ParamSpec

__all__ = ["JOINT_STATE_SPECS", "rate_divides_sample_rate", "divider", "JointStateEncoder"]

JOINT_STATE_SPECS = (
    ParamSpec("joint_state.rate", 100.0, "Hz",
              "Rate of sensor_msgs/JointState on joint_states (the axis as a prismatic joint: "
              "the measured piston position y [m], velocity v [m/s] and effort A (P1 - P2) "
              "[N], stamped with the sample time): the sample rate 1/sample_time divided by a "
              "whole number (2000 Hz = every sample, 100 Hz = every 20th)",
              min=0.0, min_exclusive=True, max=1e6, read_only=True),
    ParamSpec("joint_state.joint_name", "piston", "",
              "Name of the axis's joint in joint_states (the prismatic joint of the runtime "
              "package's axis.urdf)", pattern=r"[A-Za-z_][A-Za-z0-9_]*",
              pattern_hint="a joint name: a letter or '_', then letters, digits or '_'",
              read_only=True),
)


def divider(values: Mapping[str, object]) -> int:
    """Samples between two joint states: ``round(1 / (rate sample_time))``, at least 1."""
    rate = float(values["joint_state.rate"])  # type: ignore[arg-type]
    T = float(values["sample_time"])  # type: ignore[arg-type]
    return max(1, round(1.0 / (rate * T)))


def rate_divides_sample_rate(values: Mapping[str, object]) -> str | None:
    """Rule (ParamGroup form): ``joint_state.rate`` is the sample rate over a whole number."""
    rate, T = values.get("joint_state.rate"), values.get("sample_time")
    if rate is None or T is None:
        return None
    fs = 1.0 / float(T)  # type: ignore[arg-type]
    if float(rate) > fs * (1.0 + 1e-9):  # type: ignore[arg-type]
        return (f"parameter 'joint_state.rate' = {rate!r} Hz is above the sample rate {fs:g} Hz "
                f"(1/sample_time): at most one joint state per sample")
    n = fs / float(rate)  # type: ignore[arg-type]
    if abs(n - round(n)) > 1e-9 * n:
        examples = ", ".join(f"{fs / d:g}" for d in (1, 2, 4, 10, 20, 40) if fs / d >= 1.0)
        return (f"parameter 'joint_state.rate' = {rate!r} Hz does not divide the sample rate "
                f"{fs:g} Hz: a joint state every {n:.4g} samples (choose e.g. {examples} Hz)")
    return None


#: distinct doubles the message template is serialized with, to find where each field lies
_MARKS = (1.2345678901234567e-300, 2.3456789012345678e-300, 3.4567890123456789e-300)
_DOUBLE = struct.Struct("<d")
_STAMP = struct.Struct("<iI")


class JointStateEncoder:
    """The serialized ``sensor_msgs/JointState`` of a sample: a template serialized once by
    rclpy, the stamp and the three values written into their places (2 us against 12 us for a
    serialization per message; read back by rclpy in test_joint_state.py)."""

    def __init__(self, values: Mapping[str, object]) -> None:
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        self.every = divider(values)
        self.area = float(values["piston_area"])  # type: ignore[arg-type]
        msg = JointState()
        msg.name = [str(values["joint_state.joint_name"])]
        msg.position, msg.velocity, msg.effort = ([m] for m in _MARKS)
        self._buf = bytearray(serialize_message(msg))
        if self._buf[:2] != b"\x00\x01":  # CDR little endian: the stamp then lies at 4
            raise RuntimeError("rclpy serialized a JointState that is not little-endian CDR")
        self._at = tuple(self._buf.find(_DOUBLE.pack(m)) for m in _MARKS)

    def update(self, values: Mapping[str, object]) -> None:
        """A live change of the plant (the piston area of the effort)."""
        self.area = float(values["piston_area"])  # type: ignore[arg-type]

    def encode(self, t: float, y: float, v: float, p1: float, p2: float) -> bytes:
        """The message of the measured state at ``t`` [s]: position y [m], velocity v [m/s],
        effort A (P1 - P2) [N]; stamped ``t`` (the sample time, as the sample clock)."""
        buf = self._buf
        _STAMP.pack_into(buf, 4, *divmod(int(round(t * 1e9)), 1_000_000_000))
        at_y, at_v, at_f = self._at
        _DOUBLE.pack_into(buf, at_y, y)
        _DOUBLE.pack_into(buf, at_v, v)
        _DOUBLE.pack_into(buf, at_f, self.area * (p1 - p2))
        return bytes(buf)
