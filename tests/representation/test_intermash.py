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


def test_correspondence_is_cached_and_consistent():
    from intermash_mash.correspondence import build_correspondence

    rep = create("representations", "intermash")
    h = create("hands", "barrett", {"dtype": "float64"})
    a = build_correspondence(h, rep.anchors.numpy())
    b = build_correspondence(h, rep.anchors.numpy())
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.key == b.key and set(np.unique(a.labels)) == set(range(128)), "every anchor has a patch"
    from intermash_core.files import cache_dir

    with np.load(cache_dir("correspondence") / f"barrett_{a.key}.npz") as z:  # the entry at the key path
        np.testing.assert_array_equal(z["labels"], a.labels)


def _edit_manifest(path, old, new):
    text = path.read_text()
    assert old in text, f"{path} has no {old!r}"
    path.write_text(text.replace(old, new, 1))


def test_correspondence_cache_key_follows_the_hand_files(tmp_path, fresh_registry, monkeypatch):
    """A cache entry is found by its key alone, so the key must change when the hand or the reference hand
    changes: a stale entry (here: deliberately permuted labels) at the old key is then never read."""
    import dataclasses
    import shutil

    import intermash_hands.plugin as hands_plugin
    from intermash_core.geometry.sampling import fibonacci_sphere
    from intermash_core.plugins import reset_plugin_manager
    from intermash_hands.embodiment import load_embodiment
    from intermash_hands.registry import builtin_hands_dir
    from intermash_mash import correspondence as corr

    hands = tmp_path / "hands"
    shutil.copytree(builtin_hands_dir(), hands)  # the built-in hands, copied: edits stay in the test
    monkeypatch.setattr(hands_plugin, "builtin_hands_dir", lambda: hands)
    monkeypatch.setenv("INTERMASH_CACHE_DIR", str(tmp_path / "cache"))
    reset_plugin_manager()
    anchors = fibonacci_sphere(128, 0.2)  # the default representation's anchors
    opts = dict(n_samples=4096)  # a smaller template than the default: three fresh builds below

    def barrett():
        return create("hands", "barrett", {"dtype": "float64"})

    a = corr.build_correspondence(barrett(), anchors, **opts)
    path = tmp_path / "cache" / "correspondence" / f"barrett_{a.key}.npz"
    assert path.is_file()
    # the key hashes contents, not paths: the original files give the same key as their copies
    original = load_embodiment(builtin_hands_dir() / "barrett", dtype="float64")
    assert corr._hand_key(original, 128, 4096, 0, anchors, 0.02) == a.key
    # a stale entry at that key: with unchanged files it is what the cache returns (the path is the key path)
    perm = np.random.default_rng(0).permutation(128)
    corr._save(path, dataclasses.replace(a, labels=perm[a.labels]))
    stale = corr.build_correspondence(barrett(), anchors, **opts)
    np.testing.assert_array_equal(stale.labels, perm[a.labels])
    assert not np.array_equal(stale.labels, a.labels)
    # editing the reference hand's manifest changes every hand's key: the stale entry is not read
    _edit_manifest(hands / "human" / "hand.yaml", "description: Human", "description: Edited human")
    c = corr.build_correspondence(barrett(), anchors, **opts)
    assert c.key != a.key, "the key ignores the reference hand's files"
    np.testing.assert_array_equal(c.labels, a.labels)  # rebuilt: nothing geometric changed
    # editing the hand's own manifest changes its key too
    _edit_manifest(hands / "barrett" / "hand.yaml", "description: 'Barrett", "description: 'Edited Barrett")
    d = corr.build_correspondence(barrett(), anchors, **opts)
    assert d.key not in (a.key, c.key), "the key ignores the hand's own files"
    assert sorted(p.name for p in path.parent.iterdir()) == sorted(
        f"barrett_{k}.npz" for k in (a.key, c.key, d.key)
    )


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


def _touching(hand, grasps, objects, samples=4096):
    """``grasps`` with each hand translated so that its surface point nearest the object lies on the object
    (to the spacing of 20000 object surface samples, under a millimetre)."""
    from intermash_core import GraspBatch

    s = hand.surface_samples(samples, seed=123)
    poses = grasps.root_pose.copy()
    for i in range(len(grasps)):
        q, root = torch.as_tensor(grasps.joints[i : i + 1]), torch.as_tensor(poses[i : i + 1])
        pts = hand.surface_points(q, s, root)[0]
        obj, _ = objects[grasps.object_ids[i]].sample_points(
            20000, seed=0, scale=float(grasps.object_scales[i])
        )
        obj = torch.as_tensor(obj, dtype=pts.dtype)
        for _ in range(3):  # the nearest hand point changes as the hand moves: a few steps
            d = torch.cdist(pts, obj)
            j = int(d.min(1).values.argmin())
            step = obj[int(d[j].argmin())] - pts[j]
            poses[i, :3, 3] += step.numpy()
            pts = pts + step
    return GraspBatch(
        grasps.hand, grasps.joint_names, grasps.object_ids, grasps.object_scales, poses, grasps.joints
    )


def test_decoded_contact_is_high_where_the_hand_touches_and_vanishes_far_away():
    """The decoded contact descriptor (degree-1 SH per object patch) follows K(P) = 1 - 2 (sigmoid(100 D) - 0.5).

    Measured on these two touching allegro grasps: decoded contact 0.78-0.93 at object points within 2 mm of the
    hand (K there: 0.92-0.93), at most 0.016 beyond 5 cm, mean |decoded - K| 0.004-0.010.
    """
    rep = create("representations", "intermash")
    hand, g, objects = grasp_like("allegro", 2)
    g = _touching(hand, g, objects)
    enc = rep.encode(hand, g, objects)
    assert not enc.failed
    dec = rep.decode(enc.tokens, resolution=64, hand=hand)
    s = hand.surface_samples(4096, seed=123)
    for i in range(len(g)):
        hp = hand.surface_points(
            torch.as_tensor(g.joints[i : i + 1]), s, torch.as_tensor(g.root_pose[i : i + 1])
        )
        op = dec.object_points[i].double().reshape(-1, 3)
        dist = torch.cdist(op, hp[0]).min(1).values  # decoded object point -> hand surface
        k_true = 1 - 2 * (torch.sigmoid(100 * dist) - 0.5)
        k = dec.contact[i].double().reshape(-1)
        touch, far = dist < 0.002, dist > 0.05
        assert touch.sum() >= 1 and far.sum() > 1000, (int(touch.sum()), int(far.sum()))
        assert k[touch].min() > 0.6, f"grasp {i}: contact {k[touch].min():.2f} where the hand touches"
        assert k[far].max() < 0.05, f"grasp {i}: contact {k[far].max():.3f} 5 cm from the hand"
        assert (k - k_true).abs().mean() < 0.02, (k - k_true).abs().mean()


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

    from intermash_core.interfaces import TokenLayout

    d = json.loads(json.dumps(lay.to_json()))
    assert d["dim"] == 48 and d["n_tokens"] == 128 and len(d["groups"]) == 7
    assert TokenLayout.from_json(d) == lay
    np.testing.assert_allclose(np.array(d["positions"]), rep.anchors.numpy(), rtol=0, atol=1e-15)


def test_failed_grasps_are_reported_with_index_and_loss():
    rep = create("representations", "intermash", {"max_loss_m": 0.0001})  # nothing can fit this well
    hand, grasps, objects = grasp_like("barrett", 2)
    enc = rep.encode(hand, grasps, objects)
    assert [i for i, _ in enc.failed] == [0, 1] and all(loss > 0.0001 for _, loss in enc.failed)


def test_token_stats_normalise_and_round_trip(tmp_path):
    from intermash_core.tokens import TokenStats

    g = torch.Generator().manual_seed(0)
    t = torch.randn(10, 128, 48, dtype=torch.float64, generator=g) * 3 + 1
    s = TokenStats.fit(t)
    n = s.normalize(t)
    flat = n.reshape(-1, 48)  # every channel on its own has mean 0 and std 1
    torch.testing.assert_close(flat.mean(0), torch.zeros(48, dtype=torch.float64), rtol=0, atol=1e-12)
    torch.testing.assert_close(flat.std(0), torch.ones(48, dtype=torch.float64), rtol=0, atol=1e-12)
    torch.testing.assert_close(s.denormalize(n), t)
    # per channel: scaling one channel by 1000 changes neither the others' statistics nor their normalised
    # values (a global mean/std would change all of them), and that channel's normalised values stay the same
    t2 = t.clone()
    t2[..., 7] = t2[..., 7] * 1000 + 5
    s2 = TokenStats.fit(t2)
    n2 = s2.normalize(t2)
    others = [c for c in range(48) if c != 7]
    assert s2.mean[7] == pytest.approx(1000 * s.mean[7] + 5) and s2.std[7] == pytest.approx(1000 * s.std[7])
    assert [s2.mean[c] for c in others] == [s.mean[c] for c in others]
    assert [s2.std[c] for c in others] == [s.std[c] for c in others]
    torch.testing.assert_close(n2[..., others], n[..., others], rtol=0, atol=1e-12)
    torch.testing.assert_close(n2[..., 7], n[..., 7], rtol=0, atol=1e-9)
    s.save(tmp_path / "stats.json")
    assert TokenStats.load(tmp_path / "stats.json") == s


@pytest.mark.parametrize("name", ["human", "allegro"])
def test_template_tokens(name):
    """Template tokens decode onto the template hand in its canonical frame, each patch onto its own region.

    Measured (64 decoded points per patch vs the 192 template points of each patch): per-patch L1 Chamfer
    3.1 mm (human) / 4.4 mm (allegro) mean, 6.0 / 7.6 mm max; decoded points 1.5 / 2.1 mm from the surface on
    average. A patch compared with its neighbour's points (anchor order shifted by one): 185 / 276 mm.
    """
    from intermash_mash.patches import decode_patches, patch_grid

    rep = create("representations", "intermash")
    h = create("hands", name, {"dtype": "float64"})
    t = rep.template_tokens(h)
    assert t.shape == (128, 22) and torch.isfinite(t).all()
    c, _, _ = rep.correspondence(h)
    T = torch.as_tensor(c.canonical)[None]
    truth = rep.hand_patch_points(h, h.template_q[None], T)[0]  # (128, K, 3) each anchor's template points
    u, phi = patch_grid(64, dtype=torch.float64)
    dec = decode_patches(t, rep.anchors, u, phi, rep.spec)  # (128, 64, 3)
    d = torch.cdist(dec, truth)
    cd = d.min(2).values.mean(1) + d.min(1).values.mean(1)  # (128,) per-patch L1 Chamfer
    assert cd.mean() < 0.006 and cd.max() < 0.012, (cd.mean(), cd.max())
    surface = h.surface_points(h.template_q[None], h.surface_samples(8192, seed=5), T)[0]
    to_surface = torch.cdist(dec.reshape(-1, 3), surface).min(1).values
    assert to_surface.mean() < 0.003 and to_surface.quantile(0.95) < 0.006, to_surface.mean()


def test_hand_patches_png(tmp_path, capsys):
    import matplotlib.image as mpimg

    from intermash_core.cli import main
    from intermash_mash.cli import anchor_colours

    assert main(["hand", "patches", "barrett", "allegro", "--png", str(tmp_path / "p.png")]) == 0
    rgb = mpimg.imread(tmp_path / "p.png")[..., :3]
    assert rgb.shape == (506, 924, 3)  # figsize (4.2 x 2 hands, 4.6) in at 110 dpi
    cols = anchor_colours(create("representations", "intermash").anchors.numpy())  # (128, 3)
    for k, panel in enumerate((rgb[:, :462], rgb[:, 462:])):  # one hand per half
        px = panel.reshape(-1, 3).astype(np.float64)
        drawn = (px < 0.98).any(1)  # not the white background (measured: 27k / 36k pixels)
        d = np.linalg.norm(px[:, None] - cols[None], axis=-1)  # (pixels, 128)
        exact = d.min(1) < 0.02  # a patch's own colour, not blended with the background
        anchors_seen = np.unique(d.argmin(1)[exact])  # measured: 122 / 126 of 128
        assert drawn.sum() > 10000 and exact.sum() > 2000, (k, drawn.sum(), exact.sum())
        assert len(anchors_seen) >= 100, (k, len(anchors_seen))
