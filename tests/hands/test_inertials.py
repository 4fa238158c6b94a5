"""A hand description's declared mass properties reach the kinematic tree and, on request, the simulated links.

Expected values are computed here from the file's numbers (the inertia tensor rotated into the link frame with
SciPy's rotations, hull volumes with trimesh), not by the readers under test. float64 throughout.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from intermash_core.errors import HandAssetError

XYZ, RPY, MASS = (0.01, 0.002, 0.03), (0.3, -0.2, 0.5), 0.05
# a tensor with products of inertia, positive definite (eigenvalues 0.9e-5 .. 2.2e-5)
TENSOR = np.array([[2.0e-5, 3.0e-6, -1.0e-6], [3.0e-6, 1.5e-5, 2.0e-6], [-1.0e-6, 2.0e-6, 1.0e-5]])

INERTIAL = (
    f'<inertial><origin xyz="{" ".join(map(str, XYZ))}" rpy="{" ".join(map(str, RPY))}"/>'
    f'<mass value="{MASS}"/><inertia ixx="2e-5" ixy="3e-6" ixz="-1e-6" iyy="1.5e-5" iyz="2e-6" izz="1e-5"/>'
    "</inertial>"
)

HAND = """<robot name="two">
  <link name="base"><collision><geometry><box size="0.05 0.05 0.02"/></geometry></collision>{base}</link>
  <link name="f1"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.016 0.016 0.04"/></geometry></collision>{f1}</link>
  <link name="f2"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.016 0.016 0.04"/></geometry></collision></link>
  <link name="t1"><collision><origin xyz="0 0 0.015"/><geometry><box size="0.014 0.014 0.03"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="f1"/><origin xyz="0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="base"/><child link="f2"/><origin xyz="-0.02 0 0.01"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1"/></joint>
  <joint name="j3" type="revolute"><parent link="base"/><child link="t1"/><origin xyz="0 -0.03 0.0" rpy="1.2 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-1.2" upper="0.2" effort="1"/></joint>
</robot>
"""


def _tensor_in_link(inertial) -> np.ndarray:
    """(3, 3) the inertia tensor about the centre of mass, link axes, from a LinkInertial."""
    R = np.asarray(inertial.frame)[:3, :3]
    return R @ np.diag(inertial.principal) @ R.T


def _load(tmp_path, text, name="two.urdf"):
    from intermash_hands.description import load_description

    p = tmp_path / name
    p.write_text(text)
    return load_description(p)


def test_urdf_inertial_keeps_mass_centre_and_tensor_in_the_link_frame(tmp_path):
    d = _load(tmp_path, HAND.format(base="", f1=INERTIAL))
    i = d.links["f1"].inertial
    assert d.links["base"].inertial is None and d.links["f2"].inertial is None
    assert i.mass == MASS
    np.testing.assert_allclose(np.asarray(i.frame)[:3, 3], XYZ, rtol=0, atol=1e-15)
    R = np.asarray(i.frame)[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)  # a proper rotation, not a reflection
    # URDF rpy: fixed-axis roll, pitch, yaw (R = Rz Ry Rx), i.e. SciPy's extrinsic "xyz"
    Ro = Rotation.from_euler("xyz", RPY).as_matrix()
    np.testing.assert_allclose(_tensor_in_link(i), Ro @ TENSOR @ Ro.T, rtol=0, atol=1e-17)
    np.testing.assert_allclose(np.sort(i.principal), np.sort(np.linalg.eigvalsh(TENSOR)), rtol=1e-12)


def test_urdf_zero_mass_means_none_and_negative_mass_names_the_link(tmp_path):
    zero = INERTIAL.replace(f'<mass value="{MASS}"/>', '<mass value="0"/>')
    assert _load(tmp_path, HAND.format(base="", f1=zero)).links["f1"].inertial is None
    neg = INERTIAL.replace(f'<mass value="{MASS}"/>', '<mass value="-0.1"/>')
    with pytest.raises(HandAssetError) as err:
        _load(tmp_path, HAND.format(base="", f1=neg), "neg.urdf")
    assert "neg.urdf" in str(err.value) and "'f1'" in str(err.value) and "negative" in str(err.value)


def test_urdf_tensor_that_is_not_positive_semidefinite_is_noted_and_dropped(tmp_path):
    bad = INERTIAL.replace('ixx="2e-5"', 'ixx="-2e-5"')
    d = _load(tmp_path, HAND.format(base="", f1=bad))
    assert d.links["f1"].inertial is None
    assert any("'f1'" in n and "positive semi-definite" in n for n in d.notes)
    # a zero tensor is a point mass (real hands declare them on fingertip frames): kept, without a note
    point = INERTIAL.split("<inertia ")[0] + (
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
    )
    d = _load(tmp_path, HAND.format(base="", f1=point), "point.urdf")
    assert d.links["f1"].inertial.mass == MASS
    assert not np.asarray(d.links["f1"].inertial.principal).any()
    assert not any("semi-definite" in n for n in d.notes)


def test_mjcf_inertial_is_the_compiled_one(tmp_path):
    pytest.importorskip("mujoco")
    q = (0.9, 0.1, -0.3, 0.2)  # w x y z (MuJoCo normalises it)
    text = f"""<mujoco model="m">
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.04 0.04 0.01"/>
      <body name="finger" pos="0 0 0.02">
        <joint name="j" type="hinge" axis="1 0 0" range="0 1"/>
        <inertial pos="0.001 0.002 0.015" quat="{" ".join(map(str, q))}" mass="0.02" diaginertia="1e-6 2e-6 3e-6"/>
        <geom type="capsule" size="0.008 0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
    d = _load(tmp_path, text, "m.xml")
    i = d.links["finger"].inertial
    assert i.mass == pytest.approx(0.02, rel=1e-12)
    np.testing.assert_allclose(np.asarray(i.frame)[:3, 3], (0.001, 0.002, 0.015), rtol=0, atol=1e-15)
    w, x, y, z = q
    Rq = Rotation.from_quat([x, y, z, w]).as_matrix()  # SciPy: scalar last; it normalises too
    np.testing.assert_allclose(
        _tensor_in_link(i), Rq @ np.diag([1e-6, 2e-6, 3e-6]) @ Rq.T, rtol=0, atol=1e-15
    )
    # the palm declares none: MuJoCo infers it from its box at density 1000
    assert d.links["palm"].inertial.mass == pytest.approx(1000 * 0.08 * 0.08 * 0.02, rel=1e-9)


def test_mirrored_inertial_is_the_reflected_tensor(tmp_path):
    from intermash_hands.mirror import mirror_description

    d = _load(tmp_path, HAND.format(base="", f1=INERTIAL))
    m = mirror_description(d, "y").links["f1"].inertial
    S = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(np.asarray(m.frame)[:3, 3], S @ np.asarray(XYZ), atol=1e-15)
    np.testing.assert_allclose(
        _tensor_in_link(m), S @ _tensor_in_link(d.links["f1"].inertial) @ S, atol=1e-17
    )
    assert np.linalg.det(np.asarray(m.frame)[:3, :3]) == pytest.approx(1.0, abs=1e-12)


def test_simulated_links_take_the_declared_inertials_only_when_the_spec_asks(tmp_path, fresh_registry):
    """``physics.hand_inertia: description`` gives the link its declared mass, centre and moments; the default
    (``density``) and links without an inertial keep hand_density over the collision hulls."""
    trimesh = pytest.importorskip("trimesh")
    pytest.importorskip("sapien")
    from intermash_hands.cli import add_hand
    from intermash_sapien.scene import HandPhysics, build_scene
    from intermash_sapien.spec import load_spec

    p = tmp_path / "two.urdf"
    p.write_text(HAND.format(base="", f1=INERTIAL))
    _, emb = add_hand(p, "inertial_test_hand", out=tmp_path / "hands")
    hp = HandPhysics.from_embodiment(emb)
    spec = load_spec("dro")
    assert (
        "hand_inertia" not in spec["physics"]
    )  # optional: the built-in dro spec (and its hash) is unchanged
    far = [np.asarray(trimesh.creation.box([0.02] * 3).vertices + [0.0, 0.0, 0.5], dtype=np.float32)]
    rho = float(spec["physics"]["hand_density"])
    links = {}
    for mode in (None, "density", "description"):
        if mode is not None:
            spec["physics"]["hand_inertia"] = mode
        hs = build_scene(hp, np.eye(4), far, spec)
        links[mode] = {c.name: c for c in hs.link_bodies}
    box_f1 = 0.016 * 0.016 * 0.04 * rho
    box_f2 = box_f1
    for mode in (None, "density"):
        assert links[mode]["f1"].mass == pytest.approx(box_f1, rel=1e-5)
    d = links["description"]["f1"]
    assert d.mass == pytest.approx(MASS, rel=1e-6)
    np.testing.assert_allclose(np.sort(d.inertia), np.sort(np.linalg.eigvalsh(TENSOR)), rtol=1e-5)
    pose = d.cmass_local_pose
    np.testing.assert_allclose(pose.p, XYZ, atol=1e-7)
    R = Rotation.from_quat(np.r_[pose.q[1:], pose.q[0]]).as_matrix()
    Ro = Rotation.from_euler("xyz", RPY).as_matrix()
    np.testing.assert_allclose(R @ np.diag(d.inertia) @ R.T, Ro @ TENSOR @ Ro.T, atol=1e-10)
    # f2 declares nothing: the same as under density
    assert links["description"]["f2"].mass == pytest.approx(box_f2, rel=1e-5)


def test_spec_rejects_an_unknown_hand_inertia(tmp_path):
    import yaml

    from intermash_core.errors import ConfigError
    from intermash_sapien.spec import SPEC_DIR, load_spec

    d = yaml.safe_load((SPEC_DIR / "dexgraspnet.yaml").read_text())
    assert d["physics"]["hand_inertia"] == "description"
    d["physics"]["hand_inertia"] = "urdf"
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError) as err:
        load_spec(str(p))
    assert "physics.hand_inertia" in str(err.value) and "description" in str(err.value)


def test_principal_frames_are_right_handed_and_rebuild_the_tensor():
    """eigh returns eigenvectors of either handedness; a reflection as a body frame would be wrong in a simulator."""
    from intermash_hands.robot_model import principal_inertial

    rng = np.random.default_rng(0)
    for _ in range(32):
        A = rng.normal(size=(3, 3)) * 1e-3
        T = A @ A.T + 1e-7 * np.eye(3)
        origin = np.eye(4)
        origin[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        i = principal_inertial(0.1, origin, T)
        assert np.linalg.det(np.asarray(i.frame)[:3, :3]) == pytest.approx(1.0, abs=1e-12)
        Ro = origin[:3, :3]
        np.testing.assert_allclose(_tensor_in_link(i), Ro @ T @ Ro.T, rtol=0, atol=1e-18)
