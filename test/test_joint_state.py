"""The axis as a ROS joint: joint_state.* refused with the reason, the message's fields.

The rate must be the sample rate over a whole number (at most one joint state per sample);
the joint name a ROS name. The encoder's bytes, deserialized by rclpy, carry the state given
and the effort A (P1 - P2). The graph's joint_states in a recording: test_bag.py.
"""
from __future__ import annotations

import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import resolve

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("rate, words", [
    (300.0, "does not divide the sample rate 2000 Hz"),
    (2001.0, "above the sample rate 2000 Hz"),
    (4000.0, "above the sample rate 2000 Hz"),
    (0.0, "out of range"),
    (-100.0, "out of range"),
])
def test_a_rate_that_is_not_the_sample_rate_over_a_whole_number_is_refused(rate, words):
    with pytest.raises(ParamError, match=words):
        resolve("default", sets=[f"hydraulic_plant/joint_state.rate={rate}"])


@pytest.mark.parametrize("rate, every", [(2000.0, 1), (1000.0, 2), (100.0, 20), (0.5, 4000)])
def test_a_rate_that_divides_it_is_every_nth_sample(rate, every):
    from hydraulic_plant.joint_state import divider

    plant = resolve("default", sets=[f"hydraulic_plant/joint_state.rate={rate}"]).plant
    assert divider(plant) == every


@pytest.mark.parametrize("name", ["", "two words", "9lives", "a/b"])
def test_a_joint_name_that_is_not_a_name_is_refused(name):
    with pytest.raises(ParamError, match="joint_state.joint_name"):
        resolve("default", sets=[f"hydraulic_plant/joint_state.joint_name='{name}'"])


@pytest.mark.parametrize("joint", ["rod", "a_much_longer_joint_name_x"])
def test_the_message_carries_the_state_and_the_hydraulic_force(joint):
    pytest.importorskip("sensor_msgs")
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hydraulic_plant.joint_state import JointStateEncoder

    plant = resolve("default", sets=[f"hydraulic_plant/joint_state.joint_name={joint}",
                                     "hydraulic_plant/piston_area=0.0008"]).plant
    encoder = JointStateEncoder(plant)
    msg = deserialize_message(encoder.encode(12.3455, 0.0125, -0.031, 6.0e6, 4.5e6), JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_500_000)
    assert list(msg.name) == [joint]
    assert list(msg.position) == [0.0125] and list(msg.velocity) == [-0.031]
    assert list(msg.effort) == [0.0008 * (6.0e6 - 4.5e6)]
    encoder.update({**plant, "piston_area": 0.001})  # a live change of the area
    msg = deserialize_message(encoder.encode(0.0005, 1.0, 2.0, 2.0e6, 1.0e6), JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 500_000)
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == \
        ([1.0], [2.0], [0.001 * 1.0e6])
