"""DexGraspNet's acceptance energy E_pen (the sum of object-point depths inside the hand) as the optional
``success.max_e_pen`` rule of the ``dexgraspnet`` spec."""

from __future__ import annotations

from pathlib import Path

import pytest

from intermash_core import create, load_grasps
from intermash_core.errors import ConfigError
from intermash_core.interfaces import resolve_object_set

DATA = Path(__file__).resolve().parents[2] / "data/intermash-synth-v1"


def _box_grasp():
    g = load_grasps(DATA / "allegro" / "grasps.grasps.safetensors")
    g = g.select([list(g.object_ids).index("box_00")])
    return create("hands", "allegro", {"dtype": "float64"}), g, resolve_object_set(None, g.meta)


def test_e_pen_is_zero_away_from_the_object_and_grows_as_the_object_grows_into_the_hand():
    from intermash_core.geometry.mesh_query import MeshQuery
    from intermash_sapien.controls import moved_away
    from intermash_sapien.protocols import hand_penetration_energy
    from intermash_sapien.scene import HandPhysics

    hand, g, objects = _box_grasp()
    h = hand.to(dtype="float64")
    hp = HandPhysics.from_embodiment(h)
    o = objects["box_00"]
    s0 = float(g.object_scales[0])

    def e_pen(grasps, scale):
        q = MeshQuery(o.vertices * scale, o.faces)
        return hand_penetration_energy(h, hp, grasps.joints[0], grasps.root_pose[0], q, 2000, seed=0)

    far = moved_away(h, g, 0.3, objects)
    assert e_pen(far, s0) == 0.0  # 30 cm out: no object point inside the hand
    e = [e_pen(g, s0 * f) for f in (1.0, 1.1, 1.2)]
    assert e[0] < e[1] < e[2] and e[1] > 1e-3, e  # the box grows into the fingers: more points, deeper


def test_max_e_pen_fails_a_hand_pushed_into_the_object(tmp_path):
    from intermash_sapien.spec import SPEC_DIR, load_spec

    text = (SPEC_DIR / "dexgraspnet.yaml").read_text()
    with_e_pen = tmp_path / "dgn_e_pen.yaml"
    with_e_pen.write_text(
        text.replace("  min_contacts: 1", "  max_e_pen: 0.001\n  e_pen_points: 2000\n  min_contacts: 1")
    )
    half = tmp_path / "dgn_half.yaml"
    half.write_text(text.replace("  min_contacts: 1", "  max_e_pen: 0.001\n  min_contacts: 1"))
    with pytest.raises(ConfigError, match="'success.max_e_pen' and 'success.e_pen_points' go together"):
        load_spec(str(half))
    hand, g, objects = _box_grasp()
    deep = g.select([0])
    deep.object_scales = deep.object_scales * 1.2  # the box grows into the fingers
    ev = create("evaluators", "sapien", {"protocol": str(with_e_pen), "workers": 0})
    r = ev.evaluate(hand, deep, objects).results[0]
    assert r.metrics["e_pen"] > 1e-3 and r.metrics["penetration_valid"] == 0.0 and r.success is False


def test_presqueeze_picks_each_links_deepest_point_within_the_threshold_and_skips_the_far_ones_exactly():
    """The pre-squeeze computes exact distances only for points that can be a contact (inside, or within the
    1 mm threshold). A sphere sized from the hand's own points puts its nearest point 0.75 mm out (one
    contact link, found from the analytic distances |p| - R), then 15 mm in; both give, to the bit, what the
    full distance query gives."""
    import numpy as np
    import torch
    import trimesh

    from intermash_core.geometry.mesh_query import MeshQuery
    from intermash_sapien import protocols
    from intermash_sapien.spec import load_spec

    hand, g, _ = _box_grasp()
    h = hand.to(dtype="float64")
    spec = load_spec("dexgraspnet")
    ps = spec["presqueeze"]
    thr = float(ps["contact_threshold"])
    q, root = g.joints[0].astype(np.float64), g.root_pose[0].astype(np.float64)
    hh, s, rt, qd = protocols._squeeze_inputs(h, q, root, int(ps["links_points"]), 0)
    with torch.no_grad():
        r = hh.surface_points(hh.expand(qd), s, rt)[0].norm(dim=-1).numpy()  # (P,) distance to the centre
    link = s.link_index.numpy()

    class Full(MeshQuery):  # every near point's exact distance, whatever bound is asked for
        def closest(self, points, max_distance=None):
            return super().closest(points)

    for out in (0.75e-3, -15e-3):  # nearest point 0.75 mm outside, then 15 mm inside
        R = float(r.min()) - out
        sph = trimesh.creation.icosphere(subdivisions=6, radius=R)  # faces within 2 um of the sphere
        q1, n1 = protocols.presqueeze(h, q, root, MeshQuery(sph.vertices, sph.faces), spec)
        q2, n2 = protocols.presqueeze(h, q, root, Full(sph.vertices, sph.faces), spec)
        assert np.array_equal(q1, q2) and n1 == n2
        expected = sum(bool((r[link == lk] - R).min() < thr) for lk in np.unique(link))
        assert n1 == expected >= 1, (out, n1, expected)
        assert not np.array_equal(q1, q)  # the step moved the joints
    assert expected > 1  # 15 mm inside: several links
