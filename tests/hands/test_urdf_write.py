"""The one URDF writer: what it writes reads back to the same kinematics, and its format."""

from __future__ import annotations

import numpy as np
import pytest

from intermash_hands.description import load_description, mirror_description
from intermash_hands.registry import builtin_hands_dir
from intermash_hands.urdf import parse_urdf
from intermash_hands.urdf_write import UrdfJointSpec, UrdfLinkSpec, to_urdf_text, urdf_text
from intermash_hands.xml_source import parse_xml


def _same_kinematics(a, b):
    assert list(a.links) == list(b.links) and a.root == b.root and a.name == b.name
    for ja, jb in zip(a.joints, b.joints, strict=True):
        assert (ja.name, ja.type, ja.parent, ja.child) == (jb.name, jb.type, jb.parent, jb.child)
        assert (ja.lower, ja.upper, ja.mimic, ja.effort) == (jb.lower, jb.upper, jb.mimic, jb.effort), ja.name
        np.testing.assert_allclose(jb.origin, ja.origin, rtol=0, atol=1e-12)
        if ja.type != "fixed":
            np.testing.assert_allclose(jb.axis, ja.axis, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["allegro", "shadow", "barrett", "human"])
@pytest.mark.parametrize("mirror", [None, "y"])
def test_kinematics_only_urdf_reads_back(name, mirror, tmp_path):
    desc = load_description(builtin_hands_dir() / name / f"{name}.urdf")
    if mirror:
        desc = mirror_description(desc, mirror)
        assert desc.model_text == to_urdf_text(desc)
    text = to_urdf_text(desc)
    p = tmp_path / "k.urdf"
    _same_kinematics(desc, parse_urdf(p, text, parse_xml(text, p)))


def test_mjcf_model_text_reads_back(shared_assets, tmp_path):
    desc = load_description(
        shared_assets / "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml"
    )
    p = tmp_path / "k.urdf"
    _same_kinematics(desc, parse_urdf(p, desc.model_text, parse_xml(desc.model_text, p)))


def test_format():
    links = [UrdfLinkSpec("base", ("meshes/base.obj",)), UrdfLinkSpec("f")]
    joints = [
        UrdfJointSpec("j", "revolute", "base", "f", (0, 0, 0.1), axis=(1, 0, 0), limit=(0, 1.5), effort=2),
        UrdfJointSpec("m", "revolute", "base", "f", axis=(1, 0, 0), limit=(0, 1), mimic=("j", 0.5, 0.0)),
        UrdfJointSpec("o", "revolute", "base", "f", axis=(1, 0, 0), limit=(0, 1), mimic=("j", 1.0, 0.25)),
        UrdfJointSpec("t", "fixed", "f", "base"),
    ]
    text = urdf_text("r", links, joints, header="made here", velocity=3)
    lines = text.split("\n")
    assert lines[:3] == ['<?xml version="1.0"?>', "<!-- made here -->", '<robot name="r">']
    assert '    <visual><geometry><mesh filename="meshes/base.obj"/></geometry></visual>' in lines
    assert '    <collision><geometry><mesh filename="meshes/base.obj"/></geometry></collision>' in lines
    assert '  <link name="f">' in lines and lines[lines.index('  <link name="f">') + 1] == "  </link>"
    assert '    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0"/>' in lines
    assert '    <limit lower="0.0" upper="1.5" effort="2.0" velocity="3"/>' in lines
    assert '    <limit lower="0.0" upper="1.0" velocity="3"/>' in lines  # no effort given
    assert '    <mimic joint="j" multiplier="0.5" offset="0"/>' in lines  # a zero offset is written as 0
    assert '    <mimic joint="j" multiplier="1.0" offset="0.25"/>' in lines
    assert text.endswith("</robot>") and not urdf_text("r", links, joints).startswith("<?xml")
    assert sum("<axis" in ln for ln in lines) == 3  # not for the fixed joint
