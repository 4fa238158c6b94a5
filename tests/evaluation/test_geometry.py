"""Penetration and contact checks without a simulator, on cases with known answers."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from intermash_core import GraspBatch, ObjectMesh, create
from intermash_core.geometry.mesh_query import MeshQuery, point_triangle_distance, winding_number


def test_point_triangle_distance_matches_brute_force():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    tris = torch.as_tensor(np.array(m.triangles))
    p = torch.as_tensor(np.random.default_rng(0).normal(size=(300, 3)) * 0.06)
    d, c, f = point_triangle_distance(p, tris, k=8)
    from intermash_core.geometry.mesh_query import _closest_on_triangles

    a, b, cc = tris[:, 0], tris[:, 1], tris[:, 2]
    bf = (
        ((_closest_on_triangles(p[:, None], a, b, cc, b - a, cc - a) - p[:, None]) ** 2)
        .sum(-1)
        .min(1)
        .values.sqrt()
    )
    torch.testing.assert_close(d, bf, rtol=0, atol=1e-12)
    torch.testing.assert_close((c - p).norm(dim=-1), d, rtol=0, atol=1e-12)


def test_point_triangle_distance_up_to_a_bound_is_exact_within_it_and_inf_beyond():
    # 1280 triangles (the pruned path), points from inside to 4 cm out; the reference tests every triangle
    # (trimesh's closest_point is not exact here: it misses the nearest triangle by 1.8 um for one point)
    from intermash_core.geometry.mesh_query import _brute_force

    m = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(600, 3))
    p = u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(0.03, 0.09, (600, 1))
    bound = 0.01
    tris, pt = torch.as_tensor(np.array(m.triangles)), torch.as_tensor(p)
    ref = _brute_force(pt, tris)[0].numpy()  # (600,)
    d, c, f = point_triangle_distance(pt, tris, max_distance=bound)
    d0, c0, f0 = point_triangle_distance(pt, tris)
    near, far = ref <= bound - 1e-9, ref > bound + 1e-9
    assert near.sum() > 100 and far.sum() > 100
    np.testing.assert_allclose(d.numpy()[near], ref[near], rtol=0, atol=1e-9)
    assert (
        torch.equal(d[near], d0[near]) and torch.equal(c[near], c0[near]) and torch.equal(f[near], f0[near])
    )
    assert torch.isinf(d[far]).all() and torch.isnan(c[far]).all() and (f[far] == -1).all()
    # a 1 m box beside the sphere: its 12 triangles have the smallest bounds for every point, so with k=2 the
    # first pass tests only the box and the sphere's triangles come from the re-test, which the bound may cut
    big = trimesh.creation.box(extents=[1.0, 1.0, 1.0]).apply_translation([0.0, 0.0, 0.7])
    both = torch.as_tensor(np.concatenate([np.array(m.triangles), np.array(big.triangles)]))
    ref2 = _brute_force(pt, both)[0].numpy()
    d2, _, _ = point_triangle_distance(pt, both, k=2, max_distance=bound)
    np.testing.assert_allclose(
        d2.numpy()[ref2 <= bound - 1e-9], ref2[ref2 <= bound - 1e-9], rtol=0, atol=1e-12
    )
    assert torch.isinf(d2[torch.as_tensor(ref2 > bound + 1e-9)]).all()
    q = MeshQuery(m.vertices, m.faces)
    dq, _, nq = q.closest(p, max_distance=bound)
    assert np.isinf(dq[far]).all() and np.isnan(nq[far]).all()
    np.testing.assert_allclose(nq[near], np.asarray(m.face_normals)[f0.numpy()[near]], rtol=0, atol=0)
    # a box (12 triangles: every triangle is tested) keeps the same contract
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    db, _, fb = point_triangle_distance(pt, torch.as_tensor(np.array(box.triangles)), max_distance=bound)
    rb = trimesh.proximity.closest_point(box, p)[1]  # exact for a box (12 triangles)
    np.testing.assert_allclose(db.numpy()[rb <= bound - 1e-9], rb[rb <= bound - 1e-9], rtol=0, atol=1e-9)
    assert torch.isinf(db[torch.as_tensor(rb > bound + 1e-9)]).all()


def test_inside_tests_agree_with_winding_numbers():
    box = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
    parts = trimesh.util.concatenate(
        [box, box.copy().apply_translation([0.08, 0, 0])]
    )  # two overlapping boxes
    q = MeshQuery(parts.vertices, parts.faces)
    p = np.random.default_rng(1).uniform([-0.06, -0.04, -0.03], [0.14, 0.04, 0.03], (2000, 3))
    w = np.maximum(*[winding_number(torch.as_tensor(p), t).numpy() for t in q._part_tris])
    assert (q.contains(p) == (w > 0.5)).all()
    torus = trimesh.creation.torus(0.04, 0.012)
    qt = MeshQuery(torus.vertices, torus.faces)
    pt = np.random.default_rng(2).uniform(-0.06, 0.06, (2000, 3))
    wt = winding_number(torch.as_tensor(pt), qt._part_tris[0]).numpy()
    assert (qt.contains(pt) == (wt > 0.5)).mean() > 0.999


def test_penetration_depth_of_a_known_overlap():
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    q = MeshQuery(box.vertices, box.faces)
    d = q.penetration_depth(np.array([[0.05 - 0.003, 0.0, 0.0], [0.0, 0.0, 0.0], [0.06, 0.0, 0.0]]))
    np.testing.assert_allclose(d, [0.003, 0.05, 0.0], atol=1e-12)


def test_geometric_evaluator_measures_penetration():
    hand = create("hands", "barrett", {"dtype": "float64"})
    box = trimesh.creation.box(extents=[0.2, 0.2, 0.1])
    objects = {"slab": ObjectMesh("slab", box.vertices, box.faces)}
    q = np.zeros((2, hand.num_joints))
    pose = np.tile(np.eye(4), (2, 1, 1))
    # the palm's flat bottom (z = 0 of the base) sits 4 mm inside / 10 mm above the slab's top face (z = 0.05)
    pose[0, 2, 3] = 0.05 - 0.004
    pose[1, 2, 3] = 0.06
    g = GraspBatch("barrett", hand.joint_names, ["slab", "slab"], np.ones(2), pose, q)
    rep = create("evaluators", "geometric").evaluate(hand, g, objects)
    assert abs(rep.results[0].penetration_mm - 4.0) < 0.2
    assert rep.results[1].penetration_mm == 0.0 and rep.results[1].contacts == 0
