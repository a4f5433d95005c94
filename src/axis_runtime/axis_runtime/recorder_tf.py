"""The recorder's 3D view of the axis: ``/tf`` from the joint states, ``/robot_description``.

Main entry: :class:`AxisTransforms`. A viewer's 3D panel (Foxglove, RViz) draws the URDF of
:mod:`axis_runtime.urdf` from ``/robot_description`` (std_msgs/String, written once) and
moves its rod by the transform ``cylinder -> rod`` on ``/tf`` (tf2_msgs/TFMessage): the
translation along the joint's axis x is the joint position of each recorded
``joint_states`` message, stamped with its stamp. What robot_state_publisher would publish
for the prismatic joint, written by the recorder into the file (no TF library here: the
TFMessage is encoded below, checked against an independent CDR implementation in the tests).
docs/NODES.md, "Joint states".
"""
from __future__ import annotations

import struct
from typing import Mapping, Optional

from .urdf import BASE_LINK, MOVING_LINK, axis_urdf

__all__ = ["AxisTransforms", "TF_TOPIC", "TF_TYPE", "DESCRIPTION_TOPIC", "DESCRIPTION_TYPE",
           "tf_message"]

TF_TOPIC, TF_TYPE = "/tf", "tf2_msgs/msg/TFMessage"
DESCRIPTION_TOPIC, DESCRIPTION_TYPE = "/robot_description", "std_msgs/msg/String"
_PLANT = "hydraulic_plant/"
_URDF_INPUTS = ("piston_area", "minimum_chamber_volume", "chamber1_volume", "chamber2_volume",
                "supply_pressure", "return_pressure", "stroke.position_min",
                "stroke.position_max", "stroke.max_velocity", "joint_state.joint_name")


def _string(out: bytearray, text: str) -> None:
    raw = text.encode("utf-8") + b"\0"
    out += b"\0" * (-len(out) % 4)
    out += struct.pack("<I", len(raw)) + raw


def tf_message(stamp_ns: int, parent: str, child: str, translation: tuple,
               rotation: tuple = (0.0, 0.0, 0.0, 1.0)) -> bytes:
    """CDR (little endian) of a ``tf2_msgs/TFMessage`` holding one
    ``geometry_msgs/TransformStamped``: ``parent -> child``, ``translation`` (x, y, z) [m],
    ``rotation`` (x, y, z, w), stamped ``stamp_ns`` [ns]."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    body = bytearray(struct.pack("<IiI", 1, sec, nanosec))  # transforms[1], header.stamp
    _string(body, parent)   # header.frame_id
    _string(body, child)    # child_frame_id
    body += b"\0" * (-len(body) % 8)  # doubles align to 8 from the start of the data
    body += struct.pack("<7d", *translation, *rotation)
    return b"\x00\x01\x00\x00" + bytes(body)


class AxisTransforms:
    """The transforms and the description of one run's axis.

    ``meta`` is the recording's run metadata (``hydraulic_plant/<name>`` values): the URDF is
    that of the run's plant when they are all there (else the default preset's, the installed
    ``config/axis.urdf``), the joint ``joint_state.joint_name``.
    """

    def __init__(self, meta: Mapping[str, str]) -> None:
        values = {n: meta.get(_PLANT + n) for n in _URDF_INPUTS}
        if all(v is not None for v in values.values()):
            self.joint = str(values["joint_state.joint_name"])
            numbers = {n: float(v) for n, v in values.items() if n != "joint_state.joint_name"}
            self.description = axis_urdf({**numbers, "joint_state.joint_name": self.joint},
                                         "Written by the recorder from the run's plant "
                                         "parameters")
        else:
            self.joint, self.description = "", _installed_urdf()

    def description_message(self) -> Optional[bytes]:
        """``/robot_description``'s CDR (std_msgs/String), None without a URDF."""
        if self.description is None:
            return None
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        return serialize_message(String(data=self.description))

    def transform(self, joint_state: bytes) -> Optional[bytes]:
        """``/tf``'s CDR for one recorded ``joint_states`` message (its stamp, the position of
        the axis's joint), None if the message does not hold that joint."""
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        try:
            msg = deserialize_message(joint_state, JointState)
        except Exception:  # noqa: BLE001 - not a JointState's CDR: nothing to draw
            return None
        names = list(msg.name)
        joint = self.joint or (names[0] if names else "")
        if joint not in names or names.index(joint) >= len(msg.position):
            return None
        y = float(msg.position[names.index(joint)])
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return tf_message(stamp, BASE_LINK, MOVING_LINK, (y, 0.0, 0.0))


def _installed_urdf() -> Optional[str]:
    """The default preset's URDF as installed (share/axis_runtime/config), None if not."""
    from pathlib import Path

    try:
        from ament_index_python.packages import get_package_share_directory

        return (Path(get_package_share_directory("axis_runtime")) / "config" /
                "axis.urdf").read_text()
    except Exception:  # noqa: BLE001 - not installed: no description
        return None


class TfStreams:
    """The two streams the recorder writes beside ``source`` (the joint states' topic):
    ``/robot_description`` once, before the first transform, and a ``/tf`` per joint state.
    ``register(stream, like=None)`` and ``add_one(topic, data, ns, sequence)`` are the
    recorder's; ``make_stream(topic, type_name)`` builds its stream record."""

    def __init__(self, source: str, meta: Mapping[str, str], make_stream, register,
                 add_one) -> None:
        self.source, self.axis = source, AxisTransforms(meta)
        self.tf = make_stream(TF_TOPIC, TF_TYPE)
        self.description = make_stream(DESCRIPTION_TOPIC, DESCRIPTION_TYPE)
        self._register, self._add_one = register, add_one

    @property
    def streams(self) -> tuple:
        return self.tf, self.description

    def write(self, joint_state: bytes, ns: int) -> None:
        """After the joint state ``joint_state`` (logged at ``ns``) was queued."""
        data = self.axis.transform(joint_state)
        if data is None:
            return
        if not self.tf.registered:
            text = self.axis.description_message()
            if text is not None:
                self._register(self.description, like=None)
                self._add_one(DESCRIPTION_TOPIC, text, ns, 0)
                self.description.count += 1
            self._register(self.tf, like=None)
        self._add_one(TF_TOPIC, data, ns, self.tf.count)
        self.tf.count += 1
