"""Bad robot descriptions give errors naming the file and element; nothing partial is written."""

from __future__ import annotations

import hashlib

import pytest

from intermash_core.errors import HandAssetError

GOOD = """<robot name="two">
  <link name="base"><visual><geometry><box size="0.05 0.05 0.02"/></geometry></visual></link>
  <link name="f1"><visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></visual></link>
  <link name="f2"><visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></visual></link>
  <link name="t1"><visual><origin xyz="0 0 0.015"/><geometry><cylinder radius="0.007" length="0.03"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="f1"/><origin xyz="0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5"/></joint>
  <joint name="j2" type="revolute"><parent link="base"/><child link="f2"/><origin xyz="-0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5"/></joint>
  <joint name="j3" type="revolute"><parent link="base"/><child link="t1"/><origin xyz="0 -0.03 0.0" rpy="1.2 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-1.2" upper="0.2"/></joint>
</robot>
"""

BAD = {
    "empty": ("", "empty"),
    "missing_mesh": (
        GOOD.replace('<box size="0.05 0.05 0.02"/>', '<mesh filename="meshes/palm.stl"/>'),
        "palm.stl",
    ),
    "missing_link": (GOOD.replace('<child link="f2"/>', '<child link="f9"/>'), "'j2'"),
    "cycle": (
        GOOD.replace(
            "</robot>",
            '<joint name="jc" type="fixed"><parent link="f1"/><child link="base"/></joint></robot>',
        ),
        "link 'base'",
    ),
    "non_numeric_limit": (
        GOOD.replace(
            'lower="0" upper="1.5"/></joint>\n  <joint name="j2"',
            'lower="zero" upper="1.5"/></joint>\n  <joint name="j2"',
        ),
        "lower='zero'",
    ),
    "not_xml": ("<robot><link name='a'>", "not well-formed"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_description_names_file_and_element(case, tmp_path):
    from intermash_hands.description import load_description

    text, needle = BAD[case]
    p = tmp_path / f"{case}.urdf"
    p.write_text(text)
    with pytest.raises(HandAssetError) as e:
        load_description(p)
    assert str(p) in str(e.value) and needle in str(e.value), str(e.value)


@pytest.mark.parametrize("case", sorted(BAD))
def test_hand_add_leaves_no_partial_manifest(case, tmp_path, fresh_registry):
    from intermash_hands.cli import add_hand

    text, _ = BAD[case]
    p = tmp_path / f"{case}.urdf"
    p.write_text(text)
    out = tmp_path / "hands"
    with pytest.raises(HandAssetError):
        add_hand(p, f"bad_{case}", out=out)
    assert not (out / f"bad_{case}").exists()


def test_good_minimal_hand_is_added_and_registered(tmp_path, fresh_registry):
    from intermash_core.registry import get_registry
    from intermash_hands.cli import add_hand

    p = tmp_path / "two.urdf"
    p.write_text(GOOD)
    mp, emb = add_hand(p, "two_finger_test", out=tmp_path / "hands")
    assert mp.is_file() and emb.num_joints == 3
    assert "two_finger_test" in get_registry().names("hands")
    assert emb.finger_names[0] == "thumb"


def test_hand_check_reports_problems(tmp_path, capsys, fresh_registry):
    from intermash_core.cli import main

    p = tmp_path / "nolimit.urdf"
    p.write_text(GOOD.replace('<limit lower="-1.2" upper="0.2"/>', ""))
    assert main(["hand", "check", str(p)]) == 1
    out = capsys.readouterr().out
    assert "j3" in out and "no <limit" in out


def test_mjcf_loads_without_editing_the_file(shared_assets):
    from intermash_hands.description import load_description

    p = shared_assets / "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml"
    before = hashlib.sha256(p.read_bytes()).hexdigest()
    d = load_description(p)
    assert hashlib.sha256(p.read_bytes()).hexdigest() == before
    assert d.format == "mjcf" and d.root == "robot0:palm" and len(d.movable_joints()) == 22
    assert any("dropped <option>" in n for n in d.notes)


def test_package_urls_resolve(shared_assets):
    from intermash_hands.description import load_description

    d = load_description(shared_assets / "hands/shadowhand_sr_grasp/urdf/shadowhand.urdf")
    srcs = [g.source for lk in d.links.values() for g in lk.visuals if g.source]
    assert srcs and all(s.startswith("package://") for s in srcs)
    assert all(g.path.is_file() for lk in d.links.values() for g in lk.visuals if g.kind == "mesh")


def test_mjcf_errors_cite_lines_of_the_users_file(tmp_path):
    """MuJoCo compiles a cleaned copy (dropped <option>/<actuator>, comments gone, re-indented); its error names
    the line of the user's file, not of that copy."""
    pytest.importorskip("mujoco")
    from intermash_hands.description import load_description

    text = """<mujoco model="bad">
  <!-- a comment
       over three lines -->
  <option timestep="0.002"/>
  <actuator>
    <motor joint="j" gear="1"/>
  </actuator>
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.04 0.04 0.01"/>
      <body name="finger" pos="0 0 0.02">
        <joint name="j" type="hinge"
               axis="1 0 0" range="0 1 2"/>
        <geom type="capsule" size="0.008 0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
    p = tmp_path / "bad.xml"
    p.write_text(text)
    with pytest.raises(HandAssetError) as err:
        load_description(p)
    msg = str(err.value)
    assert str(p) in msg and "too much data" in msg
    # the <joint> element starts on line 12 of the user's file (its cleaned copy puts it on line 5)
    assert "Element 'joint', line 12 of bad.xml" in msg, msg
