"""Built-in hands: twins of the standard models, golden FK values, mimic relations, annotations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from intermash_core import create


def hand(name, dtype="float64"):
    return create("hands", name, {"dtype": dtype})


def test_joint_counts_and_names():
    assert hand("shadow").joint_names == (
        "WRJ2", "WRJ1", "FFJ4", "FFJ3", "FFJ2", "FFJ1", "MFJ4", "MFJ3", "MFJ2", "MFJ1", "RFJ4", "RFJ3", "RFJ2", "RFJ1",
        "LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1", "THJ5", "THJ4", "THJ3", "THJ2", "THJ1")  # fmt: skip
    assert hand("allegro").joint_names == tuple(f"joint_{i}.0" for i in range(16))
    b = hand("barrett")
    assert b.joint_names == (
        "bh_j32_joint",
        "bh_j33_joint",
        "bh_j11_joint",
        "bh_j12_joint",
        "bh_j13_joint",
        "bh_j21_joint",
        "bh_j22_joint",
        "bh_j23_joint",
    )
    assert b.num_dof == 4 and set(b.dof_names) == {
        "bh_j32_joint",
        "bh_j11_joint",
        "bh_j12_joint",
        "bh_j22_joint",
    }
    h = hand("human")
    assert h.num_joints == 20 and int(h.keypoint_mask.sum()) == 21


def test_barrett_mimic_round_trip():
    b = hand("barrett")
    g = torch.Generator().manual_seed(0)
    qd = (
        b.lower[b._dof_idx]
        + torch.rand(64, 4, generator=g, dtype=torch.float64) * (b.upper - b.lower)[b._dof_idx]
    )
    q = b.expand(qd)
    idx = {n: i for i, n in enumerate(b.joint_names)}
    for child, src, mult in [
        ("bh_j33_joint", "bh_j32_joint", 0.344262295082),
        ("bh_j13_joint", "bh_j12_joint", 0.344262295082),
        ("bh_j23_joint", "bh_j22_joint", 0.344262295082),
        ("bh_j21_joint", "bh_j11_joint", 1.0),
    ]:
        torch.testing.assert_close(q[:, idx[child]], mult * q[:, idx[src]], rtol=0, atol=1e-15)
    torch.testing.assert_close(b.reduce(q), qd, rtol=0, atol=0)
    assert b.mimic_residual(q).abs().max() == 0


# Golden fingertip positions (base frame, metres), derived by hand from the published joint origins:
#  Allegro index at q = 0: the finger base (0, 0.0435, -0.001542) is rolled by -5 deg about x, and the tip is
#  0.0164 + 0.054 + 0.0384 + 0.0387 = 0.1475 m along that rolled z axis.
#  With joint_1.0 = pi/2 the last 0.1311 m point along +x.
_S5, _C5 = math.sin(0.08726646255), math.cos(0.08726646255)
_S90, _C90 = math.sin(1.57079), math.cos(1.57079)
_SA, _CA, _SB, _CB = math.sin(-1.570796327), math.cos(-1.570796327), math.sin(1.5708), math.cos(1.5708)
GOLDEN = [
    ("allegro", {}, "link_3.0_tip", (0.0, 0.0435 + 0.1475 * _S5, -0.001542 + 0.1475 * _C5)),
    (
        "allegro",
        {"joint_1.0": math.pi / 2},
        "link_3.0_tip",
        (0.1311, 0.0435 + 0.0164 * _S5, -0.001542 + 0.0164 * _C5),
    ),
    # Shadow middle finger at q = 0: the MF tip is at palm (0.011, 0, 0.099 + 0.045 + 0.025 + 0.026); the palm sits at
    # (0, -0.01, 0.21301 + 0.034) in the forearm frame, which the world joint yaws by 1.57079 rad.
    (
        "shadow",
        {},
        "mftip",
        (_C90 * 0.011 + _S90 * 0.01, _S90 * 0.011 - _C90 * 0.01, 0.21301 + 0.034 + 0.195),
    ),
    # Barrett finger 3 at q = 0: the fixed knuckle at (0, 0, 0.0252) is yawed by -1.570796327; in its frame the flexion
    # joint sits at (-0.05, 0, 0.0339) and, rolled by +1.5708, the distal joint 0.069936 further (0.003 offset).
    (
        "barrett",
        {},
        "bh_finger_33_link",
        (
            -0.119936 * _CA - 0.003 * _CB * _SA,
            -0.119936 * _SA + 0.003 * _CB * _CA,
            0.0252 + 0.0339 + 0.003 * _SB,
        ),
    ),
]


@pytest.mark.parametrize("name,q,link,expected", GOLDEN)
def test_fk_golden_values_float64(name, q, link, expected):
    h = hand(name)
    qv = torch.zeros(1, h.num_joints, dtype=torch.float64)
    for k, v in q.items():
        qv[0, h.joint_names.index(k)] = v
    T = h.link_poses(qv)
    p = T[0, h.link_index(link), :3, 3].numpy()
    np.testing.assert_allclose(p, expected, atol=1e-9)


def test_torch_fk_matches_numpy_fk():
    from intermash_hands.kinematics_np import link_transforms_np

    for name in ("shadow", "allegro", "barrett", "human", "allegro_left"):
        h = hand(name)
        q = h.random_q(5, generator=torch.Generator().manual_seed(1))
        T = h.link_poses(q)
        for b in range(5):
            Tn = link_transforms_np(h.description, dict(zip(h.joint_names, q[b].tolist())))
            inv = np.linalg.inv(Tn[h.base_link])
            for i, ln in enumerate(h.link_names):
                np.testing.assert_allclose(T[b, i].numpy(), inv @ Tn[ln], atol=1e-12)


def test_left_allegro_is_the_mirror_image():
    r, left = hand("allegro"), hand("allegro_left")
    q = r.random_q(10, generator=torch.Generator().manual_seed(2))
    S = torch.diag(torch.tensor([1.0, -1.0, 1.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(left.link_poses(q), S @ r.link_poses(q) @ S, rtol=0, atol=1e-12)


def test_derived_annotations_are_sane():
    for name in ("shadow", "allegro", "barrett", "human"):
        h = hand(name)
        q = h.template_q[None]
        kp = h.keypoints(q)[0]
        wrist = kp[0]
        # fingertips are farther from the wrist than the finger bases
        from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

        for f in ("thumb", "index", "middle"):
            b, t = KEYPOINT_NAMES.index(f"{f}_base"), KEYPOINT_NAMES.index(f"{f}_tip")
            assert (kp[t] - wrist).norm() > (kp[b] - wrist).norm(), (name, f)
        # contact candidates lie on the palm side: their mean is on the palm-normal side of the hand centre
        s = h.surface_samples(4000, seed=0)
        centre = h.surface_points(q, s)[0].mean(0)
        cc = h.contact_candidates(q)[0]
        assert ((cc - centre) @ h.palm_normal).mean() > -0.01, name
    assert "forearm" not in hand("shadow").representation_links


BUILTIN_HANDS = sorted(
    p.parent.name for p in (Path(__file__).resolve().parents[2] / "hands").glob("*/hand.yaml")
)


@pytest.mark.parametrize("name", BUILTIN_HANDS)
def test_contact_candidates_lie_on_their_hands_surface(name):
    """Posed by forward kinematics (the template and two seeded random poses), every contact candidate lies on
    the hand's posed link meshes: the exact trimesh distance to the union of the visual meshes and to the union
    of the collision meshes, each link's mesh moved by that link's pose, is under 1 mm.

    Measured: at most 7.5e-4 mm (the manifest's 1e-6 m rounding) for every built-in hand. Candidates posed by
    the previous link in link order: up to 51 mm off (allegro 51 mm, barrett 47 mm, shadow 37 mm, human 42 mm).
    """
    import trimesh

    h = hand(name)
    q = torch.cat([h.template_q[None], h.random_q(2, generator=torch.Generator().manual_seed(0))])
    T = h.link_poses(q).numpy()
    cc = h.contact_candidates(q).numpy()  # (3, C, 3)
    assert cc.shape[1] > 0
    for kind, meshes in (("visual", h.surface_meshes), ("collision", h.collision_meshes)):
        for b in range(len(q)):
            parts = []
            for ln, m in meshes.items():
                for piece in m if isinstance(m, (list, tuple)) else [m]:
                    piece = piece.copy()
                    piece.apply_transform(T[b, h.link_index(ln)])
                    parts.append(piece)
            _, d, _ = trimesh.proximity.closest_point(trimesh.util.concatenate(parts), cc[b])
            assert d.max() < 0.001, (
                f"{name}, pose {b}, {kind} meshes: a contact candidate is {d.max() * 1000:.1f} mm off the surface "
                f"(candidate {int(d.argmax())})"
            )
