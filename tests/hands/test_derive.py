"""Each step of the manifest derivation, alone: given the fields of the earlier steps, it reproduces the
field stored in the built-in manifests (which ``fill_manifest`` derived), leaves given fields alone and
touches nothing else."""

from __future__ import annotations

import copy

import pytest

from intermash_hands import derive
from intermash_hands.derive import DerivationContext, fill_manifest, virtual_root_joints
from intermash_hands.description import load_description
from intermash_hands.manifest import HandManifest, load_manifest
from intermash_hands.registry import builtin_hands_dir

from .tree_close import assert_tree_close

#: (step, the manifest field it derives), in pipeline order
STEP_FIELDS = [
    (derive.derive_fingers, "fingers"),
    (derive.derive_palm_normal, "palm_normal"),
    (derive.derive_template_pose, "template_q"),
    (derive.derive_keypoints, "keypoints"),
    (derive.derive_representation_links, "representation_links"),
    (derive.derive_contact_candidates, "contact_candidates"),
    (derive.derive_collision_proxies, "collision_proxies"),
]


def test_step_table_is_the_pipeline():
    assert tuple(s for s, _ in STEP_FIELDS) == derive.STEPS


def _empty(stored: HandManifest) -> HandManifest:
    return HandManifest(name=stored.name, model=stored.model, folder=stored.folder, format=stored.format)


@pytest.fixture(scope="module", params=["allegro", "shadow", "barrett", "human"])
def builtin(request):
    stored = load_manifest(builtin_hands_dir() / request.param)
    return stored, load_description(stored.model_path)


def test_structural_steps(builtin):
    stored, desc = builtin
    m = _empty(stored)
    virtual = virtual_root_joints(desc)
    derive.derive_base_link(m, desc, virtual)
    derive.derive_joint_order(m, desc, virtual)
    derive.derive_mimic(m, desc)
    assert (m.base_link, m.joint_names, m.mimic) == (stored.base_link, stored.joint_names, stored.mimic)


@pytest.mark.parametrize("k", range(len(STEP_FIELDS)), ids=[f for _, f in STEP_FIELDS])
def test_each_step_alone_reproduces_its_field(builtin, k):
    stored, desc = builtin
    step, field = STEP_FIELDS[k]
    m = _empty(stored)
    m.base_link, m.joint_names, m.mimic = stored.base_link, list(stored.joint_names), dict(stored.mimic)
    for _, earlier in STEP_FIELDS[:k]:  # from the stored manifest, not from running the earlier steps
        setattr(m, earlier, copy.deepcopy(getattr(stored, earlier)))
    ctx = DerivationContext.at_zero_pose(m, desc, virtual_root_joints(desc))
    step(m, ctx)
    # floats to 1e-12: a unit normal's zero component comes out as 1e-19 on one CPU and 1e-22 on another
    assert_tree_close(getattr(m, field), getattr(stored, field), field, atol=1e-12)
    empty = _empty(stored)
    for _, later in STEP_FIELDS[k + 1 :]:
        assert getattr(m, later) == getattr(empty, later), f"{step.__name__} changed {later}"
    assert set(m.notes) <= set(stored.notes)


@pytest.mark.parametrize("k", range(len(STEP_FIELDS)), ids=[f for _, f in STEP_FIELDS])
def test_a_given_field_is_kept(k):
    stored = load_manifest(builtin_hands_dir() / "allegro")
    desc = load_description(stored.model_path)
    step, field = STEP_FIELDS[k]
    m = copy.deepcopy(stored)
    ctx = DerivationContext.at_zero_pose(m, desc, virtual_root_joints(desc))
    before = copy.deepcopy(m)
    step(m, ctx)
    assert m == before


def test_fill_manifest_is_the_pipeline(builtin):
    stored, desc = builtin
    m = _empty(stored)
    m.description = stored.description
    fill_manifest(m, desc)
    assert_tree_close(m.to_yaml_dict(), stored.to_yaml_dict(), stored.name, atol=1e-12)


VIRTUAL = """<robot name="virtual">
  <link name="world"/><link name="virtual_x"/>
  <link name="base"><visual><geometry><box size="0.05 0.05 0.02"/></geometry></visual></link>
  <link name="f1"><visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></visual></link>
  <link name="f2"><visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></visual></link>
  <joint name="slide_x" type="prismatic"><parent link="world"/><child link="virtual_x"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1"/></joint>
  <joint name="to_base" type="fixed"><parent link="virtual_x"/><child link="base"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="f1"/><origin xyz="0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5"/></joint>
  <joint name="j2" type="revolute"><parent link="base"/><child link="f2"/><origin xyz="-0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5"/></joint>
</robot>
"""


def test_virtual_root_joints_are_skipped(tmp_path):
    from intermash_core.errors import HandAssetError

    p = tmp_path / "virtual.urdf"
    p.write_text(VIRTUAL)
    desc = load_description(p)
    virtual = virtual_root_joints(desc)
    assert virtual == ["slide_x"]
    m = HandManifest(name="v", model=str(p), folder=tmp_path)
    derive.derive_base_link(m, desc, virtual)
    derive.derive_joint_order(m, desc, virtual)
    assert m.base_link == "base" and m.joint_names == ["j1", "j2"]
    m2 = HandManifest(name="v", model=str(p), folder=tmp_path, joint_names=["j1"])
    with pytest.raises(HandAssetError, match=r"joint_names misses movable joints \['j2'\]"):
        derive.derive_joint_order(m2, desc, virtual)
    m3 = HandManifest(name="v", model=str(p), folder=tmp_path, base_link="nope")
    with pytest.raises(HandAssetError, match="base_link 'nope' is not a link of virtual.urdf"):
        derive.derive_base_link(m3, desc, virtual)
