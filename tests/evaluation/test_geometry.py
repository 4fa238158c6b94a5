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
