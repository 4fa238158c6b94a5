"""``intermash_core.perturb``: seeded perturbed copies of grasps, at the requested scales, inside the limits."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from intermash_core import GraspBatch, create
from intermash_core.perturb import Perturbation, perturb_grasps


def _grasps(hand, n=5):
    q = hand.random_q(n, generator=torch.Generator().manual_seed(1)).double().numpy()
    root = np.tile(np.eye(4), (n, 1, 1))
    root[:, :3, 3] = np.linspace(-0.1, 0.1, 3 * n).reshape(n, 3)
    return GraspBatch(hand.name, hand.joint_names, [f"o{i}" for i in range(n)], np.ones(n), root, q)


@pytest.mark.parametrize("name", ["shadow", "barrett"])  # barrett: 8 joints, 4 of them mimic joints
def test_copies_are_seeded_at_their_scales_inside_the_limits_with_mimic_joints_following(name):
    hand = create("hands", name, {"dtype": "float64"})
    g = _grasps(hand)
    s = Perturbation(root_m=0.003, root_rad=0.02, joint_rad=0.05)
    p = perturb_grasps(g, hand, 400, s, seed=7)
    assert len(p) == 400 * len(g) and list(p.extras["perturbed_from"][:5]) == [0, 1, 2, 3, 4]
    src = p.extras["perturbed_from"]
    dt = p.root_pose[:, :3, 3] - g.root_pose[src, :3, 3]
    assert np.std(dt) == pytest.approx(0.003, rel=0.05)
    R = np.einsum("nji,njk->nik", g.root_pose[src, :3, :3], p.root_pose[:, :3, :3])  # source^T copy
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)  # still a rotation
    ang = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    # the angle of a rotation by N(0, s) about a random axis is |N(0, s)|: its mean is s * sqrt(2 / pi)
    assert ang.mean() == pytest.approx(0.02 * np.sqrt(2 / np.pi), rel=0.05)
    lo, hi = hand.lower.numpy(), hand.upper.numpy()
    assert (p.joints >= lo - 1e-12).all() and (p.joints <= hi + 1e-12).all()
    assert (
        np.abs(hand.mimic_residual(torch.as_tensor(p.joints)).numpy()).sum() < 1e-9
    )  # (barrett's 4 mimic joints)
    inner = (g.joints[src] > lo + 0.3) & (g.joints[src] < hi - 0.3)  # far from the limits: not clamped
    dof = np.isin(np.arange(len(hand.joint_names)), [hand.joint_names.index(n) for n in hand.dof_names])
    d = (p.joints - g.joints[src])[:, dof][inner[:, dof]]
    assert np.std(d) == pytest.approx(0.05, rel=0.05)
    again = perturb_grasps(g, hand, 400, s, seed=7)
    assert np.array_equal(again.joints, p.joints) and np.array_equal(again.root_pose, p.root_pose)
    assert not np.array_equal(perturb_grasps(g, hand, 400, s, seed=8).joints, p.joints)


def test_zero_scales_copy_the_grasps_and_bad_arguments_are_refused():
    hand = create("hands", "allegro", {"dtype": "float64"})
    g = _grasps(hand, 3)
    p = perturb_grasps(g, hand, 2, Perturbation(0.0, 0.0, 0.0))
    assert np.allclose(p.root_pose, np.concatenate([g.root_pose] * 2), atol=1e-15)
    assert np.allclose(p.joints, np.concatenate([g.joints] * 2), atol=1e-15)
    with pytest.raises(ValueError, match="copies"):
        perturb_grasps(g, hand, 0)
    with pytest.raises(ValueError, match="root_m"):
        Perturbation(root_m=-1.0)
