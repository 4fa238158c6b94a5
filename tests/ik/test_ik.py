"""Patch-wise IK recovers grasps from their tokens."""

from __future__ import annotations

import numpy as np
import torch

from intermash_core import create, load_grasps, save_grasps
from intermash_core.cli import main


def _away_from_template(hand, g, seed):
    """``g`` with its joints halfway between the template pose (where IK starts) and random joints within the
    limits (seeded), so that a solver which never moves the joints cannot pass."""
    from intermash_core import GraspBatch

    q = 0.5 * hand.random_q(len(g), generator=torch.Generator().manual_seed(seed)).numpy() + 0.5 * g.joints
    return GraspBatch(g.hand, g.joint_names, g.object_ids, g.object_scales, g.root_pose, q, meta=g.meta)


def _surface_error(hand, joints, root_pose, g):
    """(B, P) distance of each of 2048 fixed hand-surface samples at (joints, root_pose) to the same sample on
    the hand of the grasps ``g`` (float64 forward kinematics of the hand; no IK or representation code)."""
    s = hand.surface_samples(2048, seed=5)
    got = hand.surface_points(torch.as_tensor(joints), s, torch.as_tensor(root_pose)).numpy()
    want = hand.surface_points(torch.as_tensor(g.joints), s, torch.as_tensor(g.root_pose)).numpy()
    return np.linalg.norm(got - want, axis=-1)


def test_ik_recovers_encoded_grasps():
    """Targets whose joints are away from the template: the default patch fit recovers the hand itself.

    Measured (allegro, 4 grasps, seed 1, default 90 iterations): the same hand-surface sample of the solved and
    the true hand are 0.8-1.2 mm apart on average (95th percentile 2.1-2.6 mm), the mean joint error falls from
    0.14-0.32 rad at the start (the template) to 0.03-0.06 rad, the root is within 0.5-0.8 mm and the residual is
    5.2-5.3 mm (the decoded patches' own error). With the patch-fit loss switched off the hand stays at the
    template: 11-17 mm mean surface error.
    """
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 4)
    g = _away_from_template(hand, g, seed=1)
    err_start = np.abs(hand.template_q.numpy() - g.joints).mean(1)
    assert (err_start > 0.1).all(), err_start  # the start is not the answer
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    assert not enc.failed
    ik = PatchIK(create("hands", "allegro", {"dtype": "float32"}), rep, IKConfig())
    res = ik.solve(enc.tokens)
    assert res.success.all() and (res.residual_m < 0.008).all(), res.residual_m
    d = _surface_error(hand, res.joints, res.root_pose, g)
    assert (d.mean(1) < 0.0025).all() and (np.percentile(d, 95, axis=1) < 0.005).all(), (
        d.mean(1),
        np.percentile(d, 95, axis=1),
    )
    err = np.abs(res.joints - g.joints).mean(1)
    assert (err < 0.1).all() and (err < 0.5 * err_start).all(), (err_start, err)
    # the root is found from the closed-form start (the hands were placed anywhere around the objects)
    assert np.linalg.norm(res.root_pose[:, :3, 3] - g.root_pose[:, :3, 3], axis=1).max() < 0.002


def test_global_ik_lowers_the_fitting_error():
    """``method="global"`` (one Chamfer, no correspondence) fits hands whose joints are away from the template:
    from the closed-form start (the template pose at the Umeyama root) it brings the residual down to the
    decoding error and the joints toward the truth.

    Measured (allegro, joints halfway between the template and random limits, 60 iterations, 8 points per
    patch): residual 15.6 / 18.6 mm -> 5.8 / 5.8 mm (the encoded hands themselves: 5.1 mm), mean joint error
    0.25 -> 0.09 rad, root 9-10 mm -> 2-3 mm.
    """
    from intermash_core import GraspBatch
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 2)
    q = 0.5 * hand.random_q(2, generator=torch.Generator().manual_seed(0)).numpy() + 0.5 * g.joints
    g = GraspBatch(g.hand, g.joint_names, g.object_ids, g.object_scales, g.root_pose, q)
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    assert not enc.failed
    h = create("hands", "allegro", {"dtype": "float32"})
    opts = dict(method="global", template_points=8, decoded_points=8)
    start = PatchIK(h, rep, IKConfig(iterations=0, **opts)).solve(enc.tokens)
    glob = PatchIK(h, rep, IKConfig(iterations=60, **opts)).solve(enc.tokens)
    assert (start.residual_m > 0.012).all(), start.residual_m  # the start is not already the answer
    assert (glob.residual_m < 0.5 * start.residual_m).all() and (glob.residual_m < 0.008).all(), (
        start.residual_m,
        glob.residual_m,
    )
    err_start, err = np.abs(start.joints - q).mean(), np.abs(glob.joints - q).mean()
    assert err < 0.5 * err_start, (err_start, err)
    assert np.linalg.norm(glob.root_pose[:, :3, 3] - g.root_pose[:, :3, 3], axis=1).max() < 0.006
    assert glob.success.all()


def test_ik_respects_limits_and_mimic_joints():
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("barrett", 2)
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    h = create("hands", "barrett", {"dtype": "float32"})
    res = PatchIK(h, rep, IKConfig(iterations=30)).solve(enc.tokens)
    q = torch.as_tensor(res.joints)
    assert (q >= h.lower.double() - 1e-6).all() and (q <= h.upper.double() + 1e-6).all()
    assert h.to(dtype="float64").mimic_residual(q).abs().max() < 1e-6


def test_ik_cli(tmp_path):
    """``intermash encode`` then ``intermash ik`` on grasps away from the template pose: the written hands are the
    source hands (surface error measured with the hand's own forward kinematics) and the reported residual is the
    decoding error, not merely under the 0.1 m success threshold.

    Measured (allegro, 3 grasps, seed 2): residual 5.2-5.3 mm, mean surface error 1.0-1.1 mm, mean joint error
    0.05-0.09 rad (0.23-0.25 rad at the template).
    """
    from tests.representation.conftest import grasp_like

    hand, g, _ = grasp_like("allegro", 3)
    g = _away_from_template(hand, g, seed=2)
    save_grasps(tmp_path / "g.grasps.safetensors", g)
    assert (
        main(["encode", "--data", str(tmp_path / "g.grasps.safetensors"), "--out", str(tmp_path / "tok")])
        == 0
    )
    assert main(["ik", str(tmp_path / "tok"), "--out", str(tmp_path / "ik.grasps.safetensors")]) == 0
    out = load_grasps(tmp_path / "ik.grasps.safetensors")
    assert len(out) == 3 and out.extras["ik_success"].all() and out.hand == "allegro"
    assert list(out.object_ids) == list(g.object_ids)
    r = out.extras["ik_residual_m"]
    assert (r < 0.008).all(), r
    d = _surface_error(hand, out.joints, out.root_pose, g)
    assert (d.mean(1) < 0.0025).all(), d.mean(1)
    err, err_start = np.abs(out.joints - g.joints).mean(1), np.abs(hand.template_q.numpy() - g.joints).mean(1)
    assert (err < 0.5 * err_start).all(), (err_start, err)


def test_the_object_aware_phase_pulls_a_penetrating_hand_out():
    """Target patches posed 15 mm inside the object (a shipped grasp pushed along its palm normal): the plain fit
    reproduces the penetration; with the objects' SDF and a penetration weight the last phase pushes it out."""
    from pathlib import Path

    from intermash_core.geometry.sdf_grid import SdfBank
    from intermash_core.interfaces import resolve_object_set
    from intermash_ik.ik import IKConfig, PatchIK

    src = (
        Path(__file__).resolve().parents[2]
        / "data"
        / "intermash-synth-v1"
        / "allegro"
        / "grasps.grasps.safetensors"
    )
    g = load_grasps(src)
    g = g.select(np.arange(0, 40, 10))  # 4 grasps
    objects = resolve_object_set(None, g.meta)
    h = create("hands", "allegro", {"dtype": "float32"})
    rep = create("representations", "intermash")
    root = torch.as_tensor(g.root_pose, dtype=torch.float32).clone()
    root[:, :3, 3] += 0.015 * root[:, :3, :3] @ h.palm_normal.float()
    cfg = dict(iterations=60, physics_iterations=40)
    ik = PatchIK(h, rep, IKConfig(penetration=300.0, **cfg))
    target = ik.template_patches(
        torch.as_tensor(g.joints, dtype=torch.float32), root
    ).detach()  # (4, n, k, 3)
    sdf = SdfBank(objects, list(g.object_ids), 48).stack(list(g.object_ids))
    probe = h.surface_samples(2048, seed=11)

    def depth(res):  # (4,) deepest hand point inside the object (m)
        pts = h.surface_points(
            torch.as_tensor(res.joints, dtype=torch.float32), probe, torch.as_tensor(res.root_pose).float()
        )
        return torch.relu(-sdf(pts)).amax(-1).numpy()

    plain = ik.solve_points(target)  # a physics weight but no SDF: the plain fit (the phase does not run)
    assert np.median(depth(plain)) > 0.008, depth(plain)
    assert plain.residual_m.mean() < 0.012  # it found the (penetrating) target
    out = ik.solve_points(target, sdf)
    assert np.median(depth(out)) < 0.5 * np.median(depth(plain)), (depth(plain), depth(out))
    assert out.residual_m.mean() < 0.03  # still near the target patches


def test_a_warm_start_begins_at_the_given_pose():
    """``init_root`` / ``init_joints``: with no iterations the solver returns the start itself (the grasp), and
    from it the default fit stays closer to the grasp than the fit from the template does."""
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 4)
    g = _away_from_template(hand, g, seed=2)
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    h64 = create("hands", "allegro", {"dtype": "float64"})
    still = PatchIK(h64, rep, IKConfig(iterations=0, dtype="float64")).solve(
        enc.tokens, init_root=g.root_pose, init_joints=g.joints
    )
    assert np.allclose(still.joints, g.joints, atol=1e-6) and np.allclose(
        still.root_pose, g.root_pose, atol=1e-9
    )
    ik = PatchIK(h64, rep, IKConfig(dtype="float64"))
    warm = ik.solve(enc.tokens, init_root=g.root_pose, init_joints=g.joints)
    cold = ik.solve(enc.tokens)
    e_warm = _surface_error(hand, warm.joints, warm.root_pose, g).mean()
    e_cold = _surface_error(hand, cold.joints, cold.root_pose, g).mean()
    assert e_warm < e_cold, (e_warm, e_cold)
