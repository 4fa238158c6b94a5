"""The MANO plugin on a structurally valid synthetic model file written by the test (no MANO data ships).

The synthetic model is built from the built-in human hand (same 16-joint topology): its link meshes become the
template mesh, each vertex skinned to its link's MANO joint, plus random shape and pose blend shapes. It is
saved both as a chumpy-style pickle (read without chumpy) and as an .npz conversion.
"""

from __future__ import annotations

import pickle
import sys
import types

import numpy as np
import pytest
import torch

from intermash_core.testing import EmbodimentContract

JOINTS = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "pinky1",
    "pinky2",
    "pinky3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
)


def synthetic_mano(seed=0) -> dict:
    from intermash_core import create

    h = create("hands", "human", {"dtype": "float64"})
    q = h.template_q[None] * 0
    T = h.link_poses(q)[0].numpy()
    verts, faces, owner = [], [], []
    for ln, mesh in h.surface_meshes.items():
        j = ln if ln in JOINTS else ("wrist" if ln == "wrist" else None)
        if j is None:
            continue
        v = mesh.vertices @ T[h.link_index(ln), :3, :3].T + T[h.link_index(ln), :3, 3]
        faces.append(mesh.faces + sum(len(x) for x in verts))
        verts.append(v)
        owner += [JOINTS.index(j)] * len(v)
    V0 = sum(len(v) for v in verts)
    joints = np.stack([T[h.link_index(j), :3, 3] for j in JOINTS])
    v_template = np.concatenate(verts + [joints])  # joint locations appended as unused vertices
    V = len(v_template)
    owner = np.array(owner + list(range(16)))
    weights = np.zeros((V, 16))
    weights[np.arange(V), owner] = 1.0
    J_reg = np.zeros((16, V))
    J_reg[np.arange(16), V0 + np.arange(16)] = 1.0
    rng = np.random.default_rng(seed)
    kintree = np.array(
        [[2**32 - 1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], list(range(16))], dtype=np.int64
    )
    return {
        "v_template": v_template,
        "f": np.concatenate(faces).astype(np.int64),
        "weights": weights,
        "J_regressor": J_reg,
        "kintree_table": kintree,
        "shapedirs": rng.normal(scale=1e-3, size=(V, 3, 10)),
        "posedirs": rng.normal(scale=1e-4, size=(V, 3, 135)),
        "hands_components": np.eye(45),
        "hands_mean": np.zeros(45),
    }


def write_chumpy_pickle(model: dict, path):
    """Write a pickle whose arrays are chumpy ``Ch`` objects and whose regressor is a scipy sparse matrix."""
    import scipy.sparse

    mod = types.ModuleType("chumpy")
    ch = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x

        def __reduce__(self):
            return (Ch, (None,), {"x": self.x})

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    ch.Ch = Ch
    mod.ch = ch
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = mod, ch
    try:
        d = dict(model)
        for k in ("v_template", "shapedirs", "posedirs", "hands_components"):
            d[k] = Ch(d[k])
        d["J_regressor"] = scipy.sparse.csc_matrix(d["J_regressor"])
        d["bs_style"], d["bs_type"] = "lbs", "lrotmin"
        with open(path, "wb") as f:
            pickle.dump(d, f, protocol=2)
    finally:
        del sys.modules["chumpy"], sys.modules["chumpy.ch"]


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mano")
    m = synthetic_mano()
    write_chumpy_pickle(m, d / "MANO_RIGHT.pkl")
    np.savez(d / "mano_right.npz", **m)
    return m, d / "MANO_RIGHT.pkl", d / "mano_right.npz"


def test_pickle_and_npz_give_the_same_model(model_files):
    from intermash_mano.model import load_mano_model

    m, pkl, npz = model_files
    a, b = load_mano_model(pkl), load_mano_model(npz)
    for k in ("v_template", "J_regressor", "weights", "shapedirs", "posedirs"):
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(a[k], m[k])


def test_foreign_pickles_are_refused(tmp_path):
    from intermash_core.errors import DataFormatError
    from intermash_mano.model import load_mano_model

    p = tmp_path / "evil.pkl"
    with open(p, "wb") as f:
        pickle.dump({"v_template": types.SimpleNamespace(a=1)}, f)
    with pytest.raises(DataFormatError, match="not allowed"):
        load_mano_model(p)


def test_rest_pose_and_shape(model_files):
    from intermash_mano.embodiment import ManoHand

    m, pkl, _ = model_files
    h = ManoHand.from_model_file(pkl, dtype="float64")
    v = h.vertices(torch.zeros(1, 45, dtype=torch.float64))[0].numpy()
    np.testing.assert_allclose(v, m["v_template"] - m["v_template"][-16], atol=1e-12)
    betas = [0.5] + [0.0] * 9
    hs = ManoHand.from_model_file(pkl, betas=betas, dtype="float64")
    vs = hs.vertices(torch.zeros(1, 45, dtype=torch.float64))[0].numpy()
    expected = m["v_template"] + 0.5 * m["shapedirs"][:, :, 0]
    np.testing.assert_allclose(vs, expected - expected[-16], atol=1e-12)


def test_skinning_rotates_a_finger_rigidly(model_files):
    from intermash_mano.embodiment import ManoHand

    m, pkl, _ = model_files
    h = ManoHand.from_model_file(pkl, dtype="float64")
    h._posedirs.zero_()  # pure LBS for this check
    q = torch.zeros(1, 45, dtype=torch.float64)
    q[0, 3 * 2 : 3 * 3] = torch.tensor([0.7, 0.0, 0.0], dtype=torch.float64)  # index3 (joint 3) about x
    v = h.vertices(q)[0].numpy()
    v0 = m["v_template"] - m["v_template"][-16]
    sel = np.argmax(m["weights"], 1) == 3
    J3 = v0[-16 + 3]
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    np.testing.assert_allclose(v[sel], (v0[sel] - J3) @ R.T + J3, atol=1e-12)
    others = np.argmax(m["weights"], 1) < 3
    np.testing.assert_allclose(v[others], v0[others], atol=1e-12)


def test_gradients_reach_pose(model_files):
    from intermash_mano.embodiment import ManoHand

    _, pkl, _ = model_files
    h = ManoHand.from_model_file(pkl, dtype="float64")
    q = (torch.rand(2, 45, dtype=torch.float64) * 0.4).requires_grad_(True)
    s = h.surface_samples(300, seed=0)
    h.surface_points(q, s).sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_registered_factory_needs_a_model_path(monkeypatch):
    from intermash_core import create
    from intermash_core.errors import MissingDependencyError

    monkeypatch.delenv("INTERMASH_MANO_MODEL", raising=False)
    with pytest.raises(MissingDependencyError, match="mano.is.tue.mpg.de"):
        create("hands", "mano")


class TestManoContract(EmbodimentContract):
    fk_tol32 = 5e-5

    @pytest.fixture(scope="class")
    @classmethod
    def hand(cls, tmp_path_factory):
        from intermash_core import create

        d = tmp_path_factory.mktemp("mano-contract")
        np.savez(d / "m.npz", **synthetic_mano(1))
        return create("hands", "mano", {"model_path": str(d / "m.npz"), "dtype": "float64"})

    def test_fk_shapes_and_rigidity(self, hand):  # link frames of MANO are rigid too
        super().test_fk_shapes_and_rigidity(hand)


def test_constructor_takes_a_derived_rig(model_files):
    from intermash_mano.embodiment import ManoHand
    from intermash_mano.model import load_mano_model
    from intermash_mano.rig import build_rig

    m, pkl, _ = model_files
    rig = build_rig(load_mano_model(pkl), betas=[0.2], source=str(pkl))
    a = ManoHand(rig, model_path=pkl, dtype="float64")
    b = ManoHand.from_model_file(pkl, betas=[0.2], dtype="float64")
    q = a.random_q(3, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(a.vertices(q), b.vertices(q), rtol=0, atol=0)
    assert a.info() == b.info()


def test_sixteen_joints_are_required(model_files, tmp_path):
    from intermash_core.errors import DataFormatError
    from intermash_mano.embodiment import ManoHand

    m = dict(model_files[0])
    m["kintree_table"] = m["kintree_table"][:, :15]
    m["weights"], m["J_regressor"] = m["weights"][:, :15], m["J_regressor"][:15]
    m["posedirs"] = m["posedirs"][:, :, : 9 * 14]
    np.savez(tmp_path / "m15.npz", **m)
    with pytest.raises(DataFormatError, match="m15.npz: MANO has 16 joints, this file has 15"):
        ManoHand.from_model_file(tmp_path / "m15.npz")


def test_rodrigues_matches_the_core_rotation_except_near_zero():
    """MANO keeps its own Rodrigues: equal to the core conversion (1e-12, float64) away from 0, but the core
    one is the constant identity below 1e-8 rad, so its gradient at the rest pose (MANO's template) is 0."""
    from intermash_core.geometry.rotations import axis_angle_to_matrix
    from intermash_mano.embodiment import _rodrigues

    g = torch.Generator().manual_seed(0)
    d = torch.randn(2000, 3, generator=g, dtype=torch.float64)
    d = d / d.norm(dim=-1, keepdim=True)
    for lo, hi in ((2e-8, 1e-6), (1e-6, 1e-3), (1e-3, 1.0), (1.0, 3.1)):
        theta = lo + (hi - lo) * torch.rand(2000, 1, generator=g, dtype=torch.float64)
        aa = d * theta
        torch.testing.assert_close(_rodrigues(aa), axis_angle_to_matrix(aa), rtol=0, atol=1e-12)
    zero = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    (ours,) = torch.autograd.grad(_rodrigues(zero)[0, 2, 1], zero)
    (core,) = torch.autograd.grad(axis_angle_to_matrix(zero)[0, 2, 1], zero)
    torch.testing.assert_close(
        ours, torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
    )  # d R_21 / d w_x = 1
    assert float(core.abs().max()) == 0.0


def test_joint_frames_axes_are_the_parent_frame_axes(model_files):
    from intermash_mano.embodiment import ManoHand

    _, pkl, _ = model_files
    h = ManoHand.from_model_file(pkl, dtype="float64")
    q = h.random_q(2, generator=torch.Generator().manual_seed(1))
    pos, axes = h.joint_frames(q)
    T = h.link_poses(q)
    for j, name in enumerate(h.joint_names):
        link = h.link_index(name[:-2])
        parent = h._parents[link]
        torch.testing.assert_close(pos[:, j], T[:, link, :3, 3], rtol=0, atol=0)
        torch.testing.assert_close(axes[:, j], T[:, parent, :3, "xyz".index(name[-1])], rtol=0, atol=0)


def test_capabilities(model_files):
    from intermash_core.errors import UsageError
    from intermash_mano.embodiment import ManoHand

    _, pkl, _ = model_files
    h = ManoHand.from_model_file(pkl, dtype="float64")
    assert h.capabilities == frozenset({"vertices"})
    with pytest.raises(UsageError, match="hand 'mano' does not provide 'description'.*the SAPIEN scene"):
        h.require("description", "the SAPIEN scene")


def _reference_mano(m: dict, pose: np.ndarray, betas: np.ndarray, pose_blend: bool = True) -> np.ndarray:
    """MANO's forward pass written out in numpy from the raw model arrays, independent of the plugin: scipy's
    rotation vectors, shape and pose blend shapes (``posedirs`` times the ``lrotmin`` feature: R_k - I of joints
    1-15, row-major), the regressed joints, the kinematic tree of ``kintree_table`` and linear blend skinning;
    the wrist joint is moved to the origin, as the plugin's base frame has it. ``pose`` (45,), ``betas`` (S,)."""
    from scipy.spatial.transform import Rotation

    S = len(betas)
    v_shaped = m["v_template"] + m["shapedirs"][:, :, :S] @ betas
    J = m["J_regressor"] @ v_shaped  # (16, 3)
    R = np.concatenate([np.eye(3)[None], Rotation.from_rotvec(pose.reshape(15, 3)).as_matrix()])  # (16, 3, 3)
    feat = (R[1:] - np.eye(3)).reshape(-1)  # (135,)
    v_posed = v_shaped + (np.einsum("vck,k->vc", m["posedirs"], feat) if pose_blend else 0.0)
    parent = m["kintree_table"][0].astype(np.int64)
    G = np.zeros((16, 4, 4))
    for k in range(16):
        local = np.eye(4)
        local[:3, :3] = R[k]
        local[:3, 3] = J[k] - (J[parent[k]] if k > 0 else 0.0)
        G[k] = local if k == 0 else G[parent[k]] @ local
    A = G.copy()
    A[:, :3, 3] -= np.einsum("kij,kj->ki", G[:, :3, :3], J)  # transforms of the rest-pose vertices
    T = np.einsum("vk,kij->vij", m["weights"], A)
    return np.einsum("vij,vj->vi", T[:, :3, :3], v_posed) + T[:, :3, 3] - J[0]


def test_posed_vertices_match_a_numpy_mano_with_pose_blend_shapes(model_files):
    """At non-zero poses the pose-corrective offsets matter: the plugin's vertices equal a numpy MANO written
    from the raw arrays (float64, 1e-10 m), while the same numpy MANO without the pose blend shapes is off by
    up to 1.2-1.3 mm on this model (its ``posedirs`` have std 0.1 mm), far above the tolerance (the plugin
    measured 1e-16 m from it)."""
    from intermash_mano.embodiment import ManoHand

    m, pkl, _ = model_files
    betas = np.array([0.4, -0.3, 0.2])
    h = ManoHand.from_model_file(pkl, betas=betas.tolist(), dtype="float64")
    q = h.random_q(3, generator=torch.Generator().manual_seed(4))
    assert float(q.abs().mean()) > 0.1  # a real pose, not the rest pose
    got = h.vertices(q).numpy()
    for i in range(3):
        want = _reference_mano(m, q[i].numpy(), betas)
        np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-10, err_msg=f"pose {i}")
        offset = np.abs(want - _reference_mano(m, q[i].numpy(), betas, pose_blend=False)).max()
        assert offset > 5e-4, offset  # the pose blend shapes are what this test checks
