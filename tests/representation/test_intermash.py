"""InterMASH specifics: anchors, SH basis, patch maths, correspondence, contact, layout, failure reporting."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from intermash_core import create

from .conftest import grasp_like


def test_fibonacci_anchors_are_fixed_and_on_the_sphere():
    from intermash_core.geometry.sampling import fibonacci_sphere

    a = fibonacci_sphere(128, 0.2)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 0.2, atol=1e-12)
    np.testing.assert_array_equal(a, fibonacci_sphere(128, 0.2))
    d = np.linalg.norm(a[:, None] - a[None], axis=-1) + np.eye(128)
    assert d.min(1).std() / d.min(1).mean() < 0.1  # evenly spread
    rep = create("representations", "intermash", {"n_anchors": 64, "radius": 0.25})
    assert rep.anchors.shape == (64, 3) and torch.allclose(
        rep.anchors.norm(dim=-1), torch.full((64,), 0.25, dtype=torch.float64)
    )


def test_real_sh_is_orthonormal():
    from intermash_mash.sh import real_sh

    n = 200000
    g = torch.Generator().manual_seed(0)
    z = torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1
    phi = torch.rand(n, generator=g, dtype=torch.float64) * 2 * math.pi
    Y = real_sh(torch.acos(z), phi, 4)  # (n, 25)
    G = (Y.T @ Y) * (4 * math.pi / n)
    torch.testing.assert_close(G, torch.eye(25, dtype=torch.float64), atol=0.02, rtol=0)


def test_constant_sh_inverted_patch_is_a_flat_disc():
    """MASH's check: with inversion, a constant-SH patch is a disc of radius 2 r tan(theta_b / 2) in the plane z = r."""
    from intermash_mash.patches import Y00, PatchSpec, decode_patches, patch_grid

    spec = PatchSpec(inversion=True, stretch=False)
    r, tb = 0.03, 0.6
    logit = math.log(tb / math.pi) - math.log1p(-tb / math.pi)
    params = torch.zeros(spec.size, dtype=torch.float64)
    params[0], params[4] = 1.0, 1.0  # identity rotation (6-D)
    params[6] = r / Y00
    params[6 + 9] = logit
    u, phi = patch_grid(200, dtype=torch.float64)
    p = decode_patches(params, torch.zeros(3, dtype=torch.float64), u, phi, spec)
    torch.testing.assert_close(p[:, 2], torch.full_like(p[:, 2], r), atol=1e-12, rtol=0)
    rim = p[u == 1.0, :2].norm(dim=-1)
    torch.testing.assert_close(rim, torch.full_like(rim, 2 * r * math.tan(tb / 2)), atol=1e-12, rtol=0)


def test_fitting_recovers_a_known_patch():
    from intermash_core.geometry.chamfer import chamfer_l1
    from intermash_mash.fit import FitConfig, fit_patches
    from intermash_mash.patches import PatchSpec, decode_patches, patch_grid

    spec = PatchSpec()
    g = torch.Generator().manual_seed(1)
    true = torch.zeros(8, spec.size, dtype=torch.float64)
    true[:, 0], true[:, 4] = 1.0, 1.0
    true[:, 6] = 0.15 / 0.2820948 + 0.01 * torch.randn(8, generator=g, dtype=torch.float64)
    true[:, 7:15] = 0.004 * torch.randn(8, 8, generator=g, dtype=torch.float64)
    true[:, 15] = -3.0
    true[:, 16:] = 0.3 * torch.randn(8, 6, generator=g, dtype=torch.float64)
    anchors = torch.zeros(8, 3, dtype=torch.float64)
    u, phi = patch_grid(256, dtype=torch.float64)
    pts = decode_patches(true, anchors, u, phi, spec)[
        :, torch.randperm(256, generator=g)
    ]  # (8, 256, 3), unordered
    mask = torch.ones(pts.shape[:-1], dtype=torch.bool)
    params, loss = fit_patches(pts, mask, anchors, spec, FitConfig(), dtype=torch.float64)
    closed, _ = fit_patches(
        pts, mask, anchors, spec, FitConfig(refine=False, schedule="direct"), dtype=torch.float64
    )
    cd = chamfer_l1(decode_patches(params, anchors, u, phi, spec), pts)
    cd_closed = chamfer_l1(decode_patches(closed, anchors, u, phi, spec), pts)
    # ~4.5 cm wide patches with wavy boundaries: recovered to a few per cent of their size. The points come from
    # the model family itself, so the closed form (all 256 points) is already near exact and the refinement
    # (a 64-point subset) must not lose more than a little of it
    assert torch.isfinite(params).all() and cd.median() < 0.003 and cd.max() < 0.006, cd
    assert cd.mean() <= 1.1 * cd_closed.mean()


def test_refinement_beats_the_closed_form_on_shapes_outside_the_model_family():
    import trimesh

    from intermash_core.geometry.chamfer import chamfer_l1
    from intermash_mash.fit import FitConfig, fit_patches
    from intermash_mash.patches import PatchSpec, decode_patches, patch_grid

    spec = PatchSpec()
    pts, _ = trimesh.sample.sample_surface(trimesh.creation.box((0.06, 0.04, 0.03)), 20000, seed=0)
    pts = torch.as_tensor(pts)
    anchors = torch.tensor(
        [[0, 0, 0.015], [0.03, 0, 0], [0.03, 0.02, 0.015], [0, 0.02, 0], [0.02, 0, -0.015]],
        dtype=torch.float64,
    )
    # each patch: the 256 surface points nearest its anchor (faces, edges and corners of the box), shuffled
    patch = pts[torch.cdist(anchors, pts).topk(256, largest=False).indices]  # (5, 256, 3)
    patch = patch[:, torch.randperm(256, generator=torch.Generator().manual_seed(0))]
    mask = torch.ones(patch.shape[:-1], dtype=torch.bool)
    u, phi = patch_grid(256, dtype=torch.float64)
    cds = []
    for cfg in (FitConfig(), FitConfig(refine=False, schedule="direct")):
        params, _ = fit_patches(patch, mask, anchors, spec, cfg, dtype=torch.float64)
        cds.append(chamfer_l1(decode_patches(params, anchors, u, phi, spec), patch))
    refined, closed = cds
    assert (refined <= closed).all() and refined.mean() < 0.8 * closed.mean(), (refined, closed)


def test_correspondence_is_cached_and_consistent(tmp_path, monkeypatch):
    from intermash_mash.correspondence import build_correspondence

    rep = create("representations", "intermash")
    h = create("hands", "barrett", {"dtype": "float64"})
    a = build_correspondence(h, rep.anchors.numpy())
    b = build_correspondence(h, rep.anchors.numpy())
    np.testing.assert_array_equal(a.labels, b.labels)
    assert set(np.unique(a.labels)) == set(range(128)), "every anchor has a patch"
    # a changed hand (different cache key) is rebuilt
    monkeypatch.setenv("INTERMASH_CACHE_DIR", str(tmp_path))
    c = build_correspondence(h, rep.anchors.numpy(), normal_weight=0.01)
    assert c.key != a.key and (tmp_path / "correspondence").is_dir()


def test_same_anchor_means_the_same_region_across_hands():
    """Thumb-tip patches of every hand go to anchors whose human patches are near the human thumb tip."""
    from intermash_core.interfaces.embodiment import KEYPOINT_NAMES
    from intermash_mash.correspondence import build_correspondence

    rep = create("representations", "intermash")
    tip = KEYPOINT_NAMES.index("thumb_tip")
    near = {}
    for name in ("human", "shadow", "allegro", "barrett"):
        h = create("hands", name, {"dtype": "float64"})
        c = build_correspondence(h, rep.anchors.numpy())
        T = torch.as_tensor(c.canonical)[None]
        kp = h.keypoints(h.template_q[None], T)[0, tip].numpy()
        near[name] = set(np.argsort(np.linalg.norm(c.centres - kp, axis=1))[:3].tolist())
    h = create("hands", "human", {"dtype": "float64"})
    c = build_correspondence(h, rep.anchors.numpy())
    kp = h.keypoints(h.template_q[None], torch.as_tensor(c.canonical)[None])[0, tip].numpy()
    human_anchor_dist = np.linalg.norm(c.centres - kp, axis=1)
    for name in ("shadow", "allegro", "barrett"):
        # the anchors nearest each robot's thumb tip hold human patches within 4 cm of the human thumb tip
        assert min(human_anchor_dist[list(near[name])]) < 0.04, name


def test_contact_descriptor_is_one_at_contact_and_vanishes_far_away():
    rep = create("representations", "intermash")
    hand_pts = torch.zeros(1, 3, dtype=torch.float64)
    obj = torch.tensor([[[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.2, 0.0, 0.0]]], dtype=torch.float64)
    k = rep.contact_values(obj, hand_pts)[0]
    assert abs(float(k[0]) - 1.0) < 1e-12 and 0.1 < float(k[1]) < 0.3 and float(k[2]) < 1e-7


def test_layout_names_slices_and_roles():
    rep = create("representations", "intermash")
    lay = rep.layout
    assert lay.dim == 48 and lay.n_tokens == 128
    assert [g.name for g in lay.by_role("generated")] == [
        "hand.rotation",
        "hand.sh",
        "hand.mask",
        "contact.sh",
    ]
    assert lay.group("hand.sh").slice == slice(6, 15) and lay.group("hand.sh").unit == "m"
    assert rep.floats_per_grasp() == 128 * 48
    import json

    json.dumps(lay.to_json())


def test_failed_grasps_are_reported_with_index_and_loss():
    rep = create("representations", "intermash", {"max_loss_m": 0.0001})  # nothing can fit this well
    hand, grasps, objects = grasp_like("barrett", 2)
    enc = rep.encode(hand, grasps, objects)
    assert [i for i, _ in enc.failed] == [0, 1] and all(loss > 0.0001 for _, loss in enc.failed)


def test_token_stats_normalise_and_round_trip(tmp_path):
    from intermash_core.tokens import TokenStats

    t = torch.randn(10, 128, 48, dtype=torch.float64) * 3 + 1
    s = TokenStats.fit(t)
    n = s.normalize(t)
    assert abs(float(n.mean())) < 1e-6 and abs(float(n.std()) - 1) < 0.05
    torch.testing.assert_close(s.denormalize(n), t)
    s.save(tmp_path / "stats.json")
    assert TokenStats.load(tmp_path / "stats.json") == s


@pytest.mark.parametrize("name", ["human", "allegro"])
def test_template_tokens(name):
    rep = create("representations", "intermash")
    t = rep.template_tokens(create("hands", name, {"dtype": "float64"}))
    assert t.shape == (128, 22) and torch.isfinite(t).all()


def test_hand_patches_png(tmp_path, capsys):
    from intermash_core.cli import main

    assert main(["hand", "patches", "barrett", "allegro", "--png", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 10000
