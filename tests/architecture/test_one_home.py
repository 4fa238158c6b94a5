"""One home per concept: the concepts that used to be written twice (issue 25) now live in one place, and each
behaves as its callers need (the copies that remain are thin adapters, e.g. the viewer's colours in bytes)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from intermash_core import GraspBatch, create


def test_the_dit_reads_layouts_with_the_core_parser_and_its_dim_check():
    from intermash_core.errors import DataFormatError
    from intermash_core.interfaces import TokenLayout
    from intermash_dit.model import as_layout, template_groups

    lay = create("representations", "intermash").layout
    d = lay.to_json()
    assert as_layout(d) == TokenLayout.from_json(d) == lay
    assert template_groups(lay) == lay.template_groups()
    with pytest.raises(DataFormatError, match="dim 99 does not match its groups"):
        as_layout({**d, "dim": 99})
    with pytest.raises(DataFormatError, match="lacks"):
        as_layout({"groups": d["groups"]})


def test_closest_points_on_triangles_takes_numpy_and_torch():
    from intermash_core.geometry.mesh_query import closest_points_on_triangles

    rng = np.random.default_rng(3)
    tri = rng.normal(size=(300, 3, 3))
    p = rng.normal(size=(300, 3)) * 1.5
    got = closest_points_on_triangles(p, tri)
    assert isinstance(got, np.ndarray)
    torch.testing.assert_close(
        torch.as_tensor(got), closest_points_on_triangles(torch.as_tensor(p), torch.as_tensor(tri))
    )
    # brute force: a dense barycentric grid on each triangle (edges and corners included)
    k = 60
    u, v = np.meshgrid(np.linspace(0, 1, k + 1), np.linspace(0, 1, k + 1))
    keep = u + v <= 1
    w = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], 1)  # (G, 3)
    grid = np.einsum("gk,mkd->mgd", w, tri)  # (M, G, 3)
    best = np.linalg.norm(grid - p[:, None], axis=-1).min(1)
    d = np.linalg.norm(got - p, axis=1)
    assert (d <= best + 1e-12).all()  # never farther than any grid point
    assert (best - d).max() < 0.05 * np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1).max() / k * 2


def test_the_geometric_evaluator_uses_the_core_closest_point():
    import intermash_sapien.geometric as geometric
    from intermash_core.geometry import mesh_query

    assert geometric.closest_points_on_triangles is mesh_query.closest_points_on_triangles
    assert not hasattr(geometric, "_closest_on_triangles")


def _batch(object_ids):
    n = len(object_ids)
    return GraspBatch(
        "h", ("j",), list(object_ids), np.ones(n), np.tile(np.eye(4), (n, 1, 1)), np.zeros((n, 1))
    )


def test_spread_over_objects_takes_turns_in_id_order():
    g = _batch(["b", "a", "b", "a", "a", "c"])  # a: 1, 3, 4; b: 0, 2; c: 5
    assert g.spread_over_objects(3) == [0, 1, 5]  # round 1: a1, b0, c5
    assert g.spread_over_objects(4) == [0, 1, 3, 5]  # round 2 starts with a3
    assert g.spread_over_objects(6) == list(range(6))
    first = np.array([False, False, True, False, True, False])  # accepted first within each object
    assert g.spread_over_objects(3, first=first) == [2, 4, 5]
    assert g.spread_over_objects(5, first=first) == [0, 1, 2, 4, 5]
    with pytest.raises(ValueError, match="asked for 7 grasps of a batch of 6"):
        g.spread_over_objects(7)


def test_bench_and_experiments_pick_with_the_core_round_robin(tmp_path, monkeypatch):
    from intermash_pipeline import experiments

    calls = []
    real = GraspBatch.spread_over_objects

    def spy(self, n, first=None):
        calls.append(n)
        return real(self, n, first)

    monkeypatch.setattr(GraspBatch, "spread_over_objects", spy)

    class Dataset:
        def load(self, hand):
            return _batch(["b", "a", "b", "a", "a", "c"])

    path = experiments._data_subset(Dataset(), "h", 3, tmp_path)
    from intermash_core import load_grasps

    assert load_grasps(path).object_ids == ["b", "a", "c"] and calls == [3]


def test_one_ik_option_declaration():
    from intermash_core.cli import build_parser

    parser = build_parser()
    helps = []
    for argv in (["sample", "--help"], ["experiment", "--help"]):
        sub = parser
        for word in argv[:-1]:
            sub = next(a for a in sub._actions if a.__class__.__name__ == "_SubParsersAction").choices[word]
        (act,) = [a for a in sub._actions if "--ik" in a.option_strings]
        assert act.default == [] and act.metavar == "KEY=VALUE" and act.__class__.__name__ == "_AppendAction"
        helps.append(act.help)
    assert all(h.startswith("an option of the patch IK solver (repeatable), ") for h in helps), helps


@pytest.fixture(scope="module")
def allegro():
    return create("hands", "allegro", {"dtype": "float64"})


def test_the_posed_hand_mesh_of_the_viewer_and_the_pictures_is_the_core_one(allegro):
    from scipy.spatial.transform import Rotation

    from intermash_core.geometry.hand_mesh import posed_hand_mesh
    from intermash_pipeline.render import posed_hand_mesh as picture_mesh
    from intermash_viewer.hand_view import posed_hand_mesh as viewer_mesh

    q = allegro.random_q(1, generator=torch.Generator().manual_seed(0))[0].numpy()
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.05]
    v, f, link = posed_hand_mesh(allegro, q, T)
    assert viewer_mesh is posed_hand_mesh
    pv, pf = picture_mesh(allegro, q, T)
    np.testing.assert_array_equal(pv, v)
    np.testing.assert_array_equal(pf, f)
    # every vertex sits where forward kinematics puts its link's mesh
    poses = allegro.link_poses(torch.as_tensor(q)[None], torch.as_tensor(T)[None])[0].numpy()
    for name, m in allegro.surface_meshes.items():
        i = allegro.link_index(name)
        Tl = poses[i]
        np.testing.assert_allclose(v[link == i], m.vertices @ Tl[:3, :3].T + Tl[:3, 3], atol=1e-12)
    assert f.max() == len(v) - 1


def test_a_hand_without_link_meshes_has_no_posed_mesh(allegro):
    from intermash_core.errors import UsageError
    from intermash_core.geometry.hand_mesh import posed_hand_mesh
    from intermash_core.testing.declared import declared_only_hand
    from intermash_pipeline.render import posed_hand_mesh as picture_mesh

    bare = declared_only_hand(allegro)
    assert posed_hand_mesh(bare, allegro.template_q.numpy()) is None
    with pytest.raises(UsageError, match="'surface_meshes'.*grasp pictures"):
        picture_mesh(bare, allegro.template_q.numpy(), np.eye(4))
    only_collision = declared_only_hand(allegro, ["collision_meshes"])
    v, f, _ = posed_hand_mesh(only_collision, allegro.template_q.numpy())
    assert len(v) == sum(len(m.vertices) for ms in allegro.collision_meshes.values() for m in ms)


def test_anchor_colours_have_one_rule():
    from intermash_core.interfaces.patches import anchor_colours
    from intermash_mash.cli import anchor_colours as patch_picture_colours
    from intermash_viewer.colours import anchor_colours as viewer_colours

    a = create("representations", "intermash").anchors.numpy()
    c = anchor_colours(a)
    d = a / np.linalg.norm(a, axis=1, keepdims=True)
    np.testing.assert_allclose(c, 0.15 + 0.7 * (d + 1) / 2, rtol=0, atol=0)
    assert patch_picture_colours is anchor_colours
    np.testing.assert_array_equal(viewer_colours(a), np.round(255 * c).astype(np.uint8))


def test_the_viewer_reads_token_headers_with_the_core_schema_reader(tmp_path, monkeypatch):
    from safetensors.torch import save

    from intermash_core import grasp_file
    from intermash_core.errors import DataFormatError, SchemaVersionError
    from intermash_core.token_file import TokenShard, save_tokens
    from intermash_viewer.sources import _token_meta

    shard = TokenShard(
        torch.zeros(2, 3, 4), torch.zeros(2), None, None, np.ones(2), np.arange(2), "bps", {}, {}, "allegro",
        ["j"], ["a", "b"],
    )  # fmt: skip
    good = save_tokens(tmp_path / "s.tokens.safetensors", shard)
    seen = []
    real = grasp_file.read_schema_file
    monkeypatch.setattr(grasp_file, "read_schema_file", lambda *a, **k: seen.append(k) or real(*a, **k))
    assert _token_meta(good)["object_ids"] == ["a", "b"]
    assert seen and seen[0]["tensors"] is False  # the header only, through the one reader
    (tmp_path / "v9.tokens.safetensors").write_bytes(
        save({"tokens": torch.zeros(1)}, metadata={"schema": "intermash.tokens", "schema_version": "9"})
    )
    with pytest.raises(SchemaVersionError, match="convert it with the intermash version that wrote it"):
        _token_meta(tmp_path / "v9.tokens.safetensors")
    with pytest.raises(DataFormatError, match="does not exist"):
        _token_meta(tmp_path / "none.tokens.safetensors")
