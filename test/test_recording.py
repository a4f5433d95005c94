"""The recorder's ROS-free rules (axis_runtime.recording): topics by namespace, message classes,
the ``run`` metadata's namespace. No DDS."""
from __future__ import annotations

import pytest

from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY
from axis_common.paramspec import ParamError
from axis_runtime.recording import (DEFAULT_TOPICS, default_topics, message_class, parse_topics,
                                  run_metadata)

pytestmark = pytest.mark.unit

#: recorded by default: the blocks, not the 2 kHz control topics (state, valve_command)
GRAPH = ("plant_log", "reference", "controller_diagnostics", "plant_status")


def test_default_topics_are_relative_and_resolve_in_a_namespace():
    assert list(DEFAULT_TOPICS) == [*GRAPH, "sample_clock", "joint_states", "/parameter_events",
                                    "/rosout", "/diagnostics"]
    got = default_topics("/bench")
    assert got == {**{f"/bench/{n}": FLOAT64_MULTIARRAY for n in GRAPH},
                   "/bench/sample_clock": CLOCK_TYPE,
                   "/bench/joint_states": "sensor_msgs/msg/JointState",
                   "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
                   "/rosout": "rcl_interfaces/msg/Log",
                   "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    assert "/axis/plant_log" in default_topics()  # the default namespace
    assert "/plant_log" in default_topics("/") and "/plant_log" in default_topics("")
    assert "/axis/state" not in default_topics()
    assert default_topics("bench/") == got  # namespaces are normalized


def test_parse_topics_qualifies_relative_names_and_keeps_absolute_ones():
    assert parse_topics("", "/bench") == default_topics("/bench")
    assert parse_topics(" , ", "/bench") == default_topics("/bench")
    got = parse_topics("state, /bench/reference /clock /rosout extra=std_msgs/msg/String "
                       "/other/x=std_msgs/msg/Int32", "/bench")
    assert got == {"/bench/state": FLOAT64_MULTIARRAY, "/bench/reference": FLOAT64_MULTIARRAY,
                   "/clock": CLOCK_TYPE, "/rosout": "rcl_interfaces/msg/Log",
                   "/bench/extra": "std_msgs/msg/String", "/other/x": "std_msgs/msg/Int32"}
    assert parse_topics("sample_clock") == {"/axis/sample_clock": CLOCK_TYPE}


@pytest.mark.parametrize("text,needle", [
    ("/axis/state", "'/axis/state' is not a graph topic"),  # another graph's namespace
    ("nope", "'/bench/nope' is not a graph topic; give its type as nope=pkg/msg/Type"),
    ("a//b=std_msgs/msg/String", "not a valid topic name"),
    ("9x", "not a valid topic name"),
])
def test_parse_topics_refuses_with_a_reason(text, needle):
    with pytest.raises(ParamError, match="parameter 'topics'") as exc:
        parse_topics(text, "/bench")
    assert needle in str(exc.value)


def test_message_class():
    pytest.importorskip("std_msgs.msg")
    from std_msgs.msg import Float64MultiArray

    assert message_class(FLOAT64_MULTIARRAY) is Float64MultiArray
    assert message_class("std_msgs/Float64MultiArray") is Float64MultiArray
    with pytest.raises(ImportError, match="nope_msgs/msg/X"):
        message_class("nope_msgs/msg/X")


def test_run_metadata_records_the_namespace():
    assert run_metadata(namespace="axis/")["namespace"] == "/axis"
    assert run_metadata(namespace="/")["namespace"] == ""  # root
    assert "namespace" not in run_metadata()
