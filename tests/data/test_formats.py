"""Public dataset importers/exporters: exact layouts, round trips, clear errors, pose conventions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from intermash_core import GraspBatch, create
from intermash_core.errors import DataFormatError


def _same(a, b):
    assert a.hand == b.hand and a.joint_names == b.joint_names and a.object_ids == b.object_ids
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-12)
    np.testing.assert_allclose(a.root_pose, b.root_pose, atol=1e-12)
    np.testing.assert_allclose(a.object_scales, b.object_scales, atol=1e-12)


def _random_q(hand_name, n, seed):
    h = create("hands", hand_name, {"dtype": "float64"})
    return h, h.random_q(n, generator=torch.Generator().manual_seed(seed)).numpy()


def write_dro_file(path, n=5, seed=0):
    """A filtered CMapDataset file in D(R,O)'s layout for barrett and shadowhand."""
    rng = np.random.default_rng(seed)
    meta, info = [], {}
    for robot, hand_name in (("barrett", "barrett"), ("shadowhand", "shadow")):
        _, q = _random_q(hand_name, n, seed)
        for i in range(n):
            head = np.concatenate([rng.normal(scale=0.1, size=3), rng.uniform(-np.pi, np.pi, 3)])
            meta.append((torch.as_tensor(np.concatenate([head, q[i]])), f"contactdb+obj{i % 2}", robot))
        info[robot] = {"robot_name": robot, "num_total": n, "num_upper_object": 3, "num_per_object": {}}
    torch.save({"info": info, "metadata": meta}, path)


def write_multidex_file(path, robot="allegro", hand_name="allegro", n=4, seed=0, cmap=False):
    rng = np.random.default_rng(seed)
    _, q = _random_q(hand_name, n, seed)
    meta = []
    for i in range(n):
        R = Rotation.random(random_state=seed + i).as_matrix()
        qq = torch.as_tensor(np.concatenate([rng.normal(scale=0.1, size=3), R[:, 0], R[:, 1], q[i]]))
        meta.append((torch.rand(2048, 1), qq, f"ycb+o{i}", robot) if cmap else (qq, f"ycb+o{i}", robot))
    torch.save({"info": {robot: {"robot_name": robot, "num_total": n}}, "metadata": meta}, path)


@pytest.mark.parametrize(
    "fmt,writer",
    [
        ("dro", write_dro_file),
        ("multidex", write_multidex_file),
        ("cmap", lambda p: write_multidex_file(p, cmap=True)),
    ],
)
def test_pt_formats_round_trip(fmt, writer, tmp_path):
    writer(tmp_path / "in.pt")
    f = create("grasp_formats", fmt)
    first = f.read(tmp_path / "in.pt")
    assert first and all(len(b) for b in first)
    f.write(first, tmp_path / "out.pt")
    again = f.read(tmp_path / "out.pt")
    for a, b in zip(first, again):
        _same(a, b)
    if fmt == "cmap":
        np.testing.assert_allclose(first[0].extras["cmap"], again[0].extras["cmap"])


@pytest.mark.parametrize("fmt", ["multidex", "cmap"])
def test_rot6d_is_the_first_two_columns_of_the_base_rotation(fmt, tmp_path):
    """q = [t, R[:, 0], R[:, 1], joints]: read, the base link lands at (R, t); written, q holds R's columns.

    The rotations are far from symmetric, so reading the six numbers as the first two rows (R transposed), or
    writing rows, breaks both checks; a reader and writer that both use rows would still round-trip."""
    write_multidex_file(tmp_path / "in.pt", n=4, seed=3, cmap=fmt == "cmap")
    f = create("grasp_formats", fmt)
    [b] = f.read(tmp_path / "in.pt")
    h = create("hands", "allegro", {"dtype": "float64"})  # GenDexGrasp's allegro: base link "base_link"
    T = h.link_poses(torch.as_tensor(b.joints), torch.as_tensor(b.root_pose))[:, h.link_index("base_link")]
    rng = np.random.default_rng(3)
    for i in range(4):  # the expected pose, rebuilt the way write_multidex_file drew it
        R = Rotation.random(random_state=3 + i).as_matrix()
        t = rng.normal(scale=0.1, size=3)
        assert np.abs(R - R.T).max() > 0.3, "a symmetric rotation cannot tell rows from columns"
        np.testing.assert_allclose(T[i, :3, :3].numpy(), R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(T[i, :3, 3].numpy(), t, rtol=0, atol=1e-12)
    # writing: the base link's rotation goes out as its first two columns, column after column
    root = np.tile(np.eye(4), (len(b), 1, 1))
    root[:, :3, :3] = Rotation.from_euler("XYZ", [0.3, -0.7, 1.1]).as_matrix()
    root[:, :3, 3] = [0.01, -0.02, 0.03]
    out = GraspBatch(b.hand, b.joint_names, b.object_ids, b.object_scales, root, b.joints, b.extras, b.meta)
    f.write([out], tmp_path / "out.pt")
    base = h.link_poses(torch.as_tensor(out.joints), torch.as_tensor(root))[
        :, h.link_index("base_link")
    ].numpy()
    for i, row in enumerate(torch.load(tmp_path / "out.pt", weights_only=True)["metadata"]):
        q = row[1 if fmt == "cmap" else 0].numpy()
        Rb = base[i, :3, :3]
        np.testing.assert_allclose(q[3:9], np.concatenate([Rb[:, 0], Rb[:, 1]]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(q[:3], base[i, :3, 3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(q[9:], out.joints[i], rtol=0, atol=1e-12)


def test_dro_rotation_and_base_link_conventions(tmp_path):
    """q = [xyz, roll, pitch, yaw] with R = Rx Ry Rz; the Shadow's pose is its forearm's (no world yaw)."""
    h = create("hands", "shadow", {"dtype": "float64"})
    q = np.zeros(h.num_joints)
    head = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    torch.save(
        {"info": {}, "metadata": [(torch.as_tensor(np.concatenate([head, q])), "o", "shadowhand")]},
        tmp_path / "s.pt",
    )
    [b] = create("grasp_formats", "dro").read(tmp_path / "s.pt")
    T = h.link_poses(torch.as_tensor(b.joints), torch.as_tensor(b.root_pose))[
        0, h.link_index("forearm")
    ].numpy()
    R = (
        Rotation.from_euler("x", 0.4).as_matrix()
        @ Rotation.from_euler("y", -0.5).as_matrix()
        @ Rotation.from_euler("z", 0.6).as_matrix()
    )
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], head[:3], atol=1e-12)


def test_wrong_layouts_name_the_field(tmp_path):
    f = create("grasp_formats", "dro")
    torch.save([1, 2, 3], tmp_path / "a.pt")
    with pytest.raises(DataFormatError, match="top level"):
        f.read(tmp_path / "a.pt")
    torch.save({"info": {}}, tmp_path / "b.pt")
    with pytest.raises(DataFormatError, match="'metadata'"):
        f.read(tmp_path / "b.pt")
    torch.save({"info": {}, "metadata": [("q", "o", "barrett")]}, tmp_path / "c.pt")
    with pytest.raises(DataFormatError, match=r"metadata\[0\]\[0\] \(q\)"):
        f.read(tmp_path / "c.pt")
    torch.save({"info": {}, "metadata": [(torch.zeros(9), "o", "barrett")]}, tmp_path / "d.pt")
    with pytest.raises(DataFormatError, match="9 entries, expected 6 \\+ 8"):
        f.read(tmp_path / "d.pt")
    write_dro_file(tmp_path / "e.pt")
    data = (tmp_path / "e.pt").read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError, match="not a readable"):
        f.read(tmp_path / "trunc.pt")


def test_grab_round_trip_and_errors(tmp_path, monkeypatch):
    from tests.mano.test_mano import synthetic_mano

    np.savez(tmp_path / "mano.npz", **synthetic_mano(2))
    monkeypatch.setenv("INTERMASH_MANO_MODEL", str(tmp_path / "mano.npz"))
    rng = np.random.default_rng(0)
    n = 6
    np.savez(
        tmp_path / "g.npz",
        global_orient=rng.normal(size=(n, 3)) * 0.5,
        hand_pose=rng.normal(size=(n, 45)) * 0.2,
        transl=rng.normal(size=(n, 3)) * 0.1,
        betas=np.zeros(10),
        object_name=np.array([f"o{i}" for i in range(n)]),
    )
    f = create("grasp_formats", "grab")
    [a] = f.read(tmp_path / "g.npz")
    f.write([a], tmp_path / "out.npz")
    [b] = f.read(tmp_path / "out.npz")
    _same(a, b)
    # MANO's convention: the skinned wrist joint lands at J0 + transl
    h = create("hands", "mano", {"dtype": "float64", "model_path": str(tmp_path / "mano.npz")})
    wrist = h.link_poses(torch.as_tensor(a.joints), torch.as_tensor(a.root_pose))[:, 0, :3, 3].numpy()
    z = np.load(tmp_path / "g.npz")
    np.testing.assert_allclose(wrist, h._J[0].numpy() + z["transl"], atol=1e-12)
    np.savez(
        tmp_path / "bad.npz",
        global_orient=np.zeros((2, 3)),
        hand_pose=np.zeros((2, 44)),
        transl=np.zeros((2, 3)),
        object_name=np.array(["a", "b"]),
    )
    with pytest.raises(DataFormatError, match="'hand_pose' has shape"):
        f.read(tmp_path / "bad.npz")


def test_dexgraspnet_import_pose_convention_and_round_trip(shared_assets, asset_hands, tmp_path):
    """DexGraspNet grasps: most put hand surface points within 3 mm of the object (both on the MJCF hand they were
    made for and on the built-in Shadow through the joint-name mapping); export -> import is identical."""
    from intermash_core.geometry.mesh_query import MeshQuery

    for hand_name in ("ref_shadow_mjcf", "shadow"):
        f = create(
            "grasp_formats",
            "dexgraspnet",
            {"hand": hand_name, "meshes": str(shared_assets / "objects/dexgraspnet_samples")},
        )
        [b] = f.read(shared_assets / "grasps/dexgraspnet_samples")
        assert len(b) == 1141 and b.hand == hand_name
        objects = create("object_sets", "mesh_folder", b.meta["objects"]["options"])
        hand = create("hands", hand_name, {"dtype": "float64"})
        s = hand.surface_samples(512, seed=0)
        sub = np.arange(0, len(b), 114)  # 11 grasps spread over the objects
        pts = hand.surface_points(
            torch.as_tensor(b.joints[sub]), s, torch.as_tensor(b.root_pose[sub])
        ).numpy()
        close = []
        for k, i in enumerate(sub):
            o = objects[b.object_ids[i]]
            d = MeshQuery(o.vertices * b.object_scales[i], o.faces).distance(pts[k])
            close.append((d < 0.003).sum() >= 5)
        assert np.mean(close) > 0.9, (hand_name, np.mean(close))
        f.write([b.select(sub)], tmp_path / hand_name)
        [again] = f.read(tmp_path / hand_name)
        order = np.argsort(np.array(b.object_ids)[sub], kind="stable")
        _same(b.select(sub[order]), again)
