"""The built-in robot hands are kinematic twins of the standard models in ../shared/assets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from intermash_core import create

CASES = [
    ("allegro", "hands/allegro/allegro_hand_right.urdf"),
    ("shadow", "hands/shadowhand/shadow_hand_right.urdf"),
    ("barrett", "hands/barrett/model.urdf"),
]


@pytest.mark.parametrize("name,ref", CASES)
def test_fingertips_within_3mm_over_100_configs(name, ref, shared_assets):
    from intermash_hands.description import load_description
    from intermash_hands.kinematics_np import link_transforms_np

    ours = create("hands", name, {"dtype": "float64"})
    desc = load_description(shared_assets / ref)
    ref_joints = [j.name for j in desc.movable_joints()]
    assert sorted(ref_joints) == sorted(ours.joint_names)
    assert desc.dfs_joint_order() == list(ours.joint_names), "same joint order (pytorch-kinematics DFS)"
    for n in ours.joint_names:
        j = desc.joint(n)
        i = ours.joint_names.index(n)
        assert abs(float(ours.lower[i]) - j.lower) < 1e-9 and abs(float(ours.upper[i]) - j.upper) < 1e-9, n
    q = ours.random_q(100, generator=torch.Generator().manual_seed(0))
    T = ours.link_poses(q)
    worst = 0.0
    for b in range(100):
        Tn = link_transforms_np(desc, dict(zip(ours.joint_names, q[b].tolist())))
        inv = np.linalg.inv(Tn[desc.root])
        for tip in ours.fingertip_links:
            ref_p = (inv @ Tn[tip])[:3, 3]
            worst = max(worst, float(np.linalg.norm(T[b, ours.link_index(tip), :3, 3].numpy() - ref_p)))
    assert worst < 0.003, f"{name}: fingertip deviates {worst * 1000:.3f} mm from the reference"
    # the zero pose is the same for every shared link frame
    Tz = ours.link_poses(torch.zeros(1, ours.num_joints, dtype=torch.float64))
    Tn = link_transforms_np(desc, {})
    for ln in set(ours.link_names) & set(desc.links):
        np.testing.assert_allclose(
            Tz[0, ours.link_index(ln)].numpy(), np.linalg.inv(Tn[desc.root]) @ Tn[ln], atol=1e-9
        )
