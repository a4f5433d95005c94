"""The axis's URDF (config/axis.urdf, installed in the runtime package's share/config): a
prismatic joint named as the plant's joint states, limited by the stroke, the body between
the end stops. Read back with the standard library's XML parser."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from axis_runtime.config import resolve
from axis_runtime.urdf import axis_urdf

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]


def _joint(root):
    (joint,) = root.findall("joint")
    return joint


def test_the_shipped_urdf_is_the_default_axis():
    plant = resolve("default").plant
    root = ET.parse(ROOT / "config" / "axis.urdf").getroot()
    assert root.tag == "robot" and {l.get("name") for l in root.findall("link")} == \
        {"cylinder", "rod"}
    joint = _joint(root)
    assert joint.get("name") == plant["joint_state.joint_name"] == "piston"
    assert joint.get("type") == "prismatic"
    assert (joint.find("parent").get("link"), joint.find("child").get("link")) == \
        ("cylinder", "rod")
    limit = joint.find("limit")
    assert float(limit.get("lower")) == plant["stroke.position_min"]
    assert float(limit.get("upper")) == plant["stroke.position_max"]
    assert float(limit.get("velocity")) == plant["stroke.max_velocity"]
    assert float(limit.get("effort")) == pytest.approx(
        plant["piston_area"] * (plant["supply_pressure"] - plant["return_pressure"]))
    # the body spans the end stops: y where a chamber holds its minimum volume
    body = root.find("link[@name='cylinder']/visual")
    length = float(body.find("geometry/cylinder").get("length"))
    centre = float(body.find("origin").get("xyz").split()[0])
    v_min, area = plant["minimum_chamber_volume"], plant["piston_area"]
    low = -(plant["chamber1_volume"] - v_min) / area
    high = (plant["chamber2_volume"] - v_min) / area
    assert (centre - length / 2, centre + length / 2) == (pytest.approx(low), pytest.approx(high))
    assert low < plant["stroke.position_min"] < plant["stroke.position_max"] < high
    rod = float(root.find("link[@name='rod']/visual/geometry/cylinder").get("radius"))
    assert rod == pytest.approx(0.5 * math.sqrt(area / math.pi))


def test_the_joint_follows_the_plants_name_and_stroke():
    plant = resolve("default", sets=["hydraulic_plant/joint_state.joint_name=rod_joint",
                                     "stroke.position_min=-0.01",
                                     "stroke.position_max=0.02"]).plant
    joint = _joint(ET.fromstring(axis_urdf(plant)))
    assert joint.get("name") == "rod_joint"
    assert (float(joint.find("limit").get("lower")), float(joint.find("limit").get("upper"))) \
        == (-0.01, 0.02)


def test_the_urdf_is_installed_with_the_runtime_package():
    share = pytest.importorskip("ament_index_python.packages").get_package_share_directory(
        "axis_runtime")
    assert (Path(share) / "config" / "axis.urdf").read_text() == \
        (ROOT / "config" / "axis.urdf").read_text()
