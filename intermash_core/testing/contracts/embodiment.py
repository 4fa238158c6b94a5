"""``EmbodimentContract``: the contract of :mod:`intermash_core.interfaces.embodiment`."""

from __future__ import annotations

import pytest

from ._cuda import cuda_available as _cuda

__all__ = ["EmbodimentContract"]


class EmbodimentContract:
    """What every :class:`~intermash_core.interfaces.HandEmbodiment` guarantees.

    Set ``hand_name`` (a registered hand) or override :meth:`make_hand`.
    """

    hand_name: str = ""
    #: FK agreement between float32 and float64 (metres)
    fk_tol32 = 2e-5

    @classmethod
    def make_hand(cls, dtype="float64", device="cpu"):
        from intermash_core import create

        return create("hands", cls.hand_name, {"dtype": dtype, "device": device})

    @pytest.fixture(scope="class")
    @classmethod
    def hand(cls):
        return cls.make_hand()

    def test_joint_vectors(self, hand):
        import torch

        J, D = len(hand.joint_names), len(hand.dof_names)
        assert len(set(hand.joint_names)) == J > 0
        assert set(hand.dof_names) <= set(hand.joint_names) and 0 < D <= J
        assert hand.lower.shape == hand.upper.shape == (J,)
        assert torch.all(hand.lower <= hand.upper)
        t = hand.template_q
        assert t.shape == (J,) and torch.all(t >= hand.lower - 1e-9) and torch.all(t <= hand.upper + 1e-9)
        # the template is a valid configuration: its mimic joints follow their leaders, and it survives reduce/expand
        res = hand.mimic_residual(t[None])
        assert res.numel() == 0 or float(res.abs().max()) < 1e-9
        torch.testing.assert_close(hand.expand(hand.reduce(t[None]))[0], t, rtol=0, atol=1e-9)

    def test_expand_reduce_round_trip(self, hand):
        import torch

        g = torch.Generator().manual_seed(0)
        q = hand.random_q(16, generator=g)  # (16, J), mimic-consistent
        assert torch.allclose(hand.expand(hand.reduce(q)), q, atol=1e-12)
        qd = hand.reduce(q)
        assert torch.allclose(hand.reduce(hand.expand(qd)), qd, atol=1e-12)

    def test_fk_shapes_and_rigidity(self, hand):
        import torch

        q = hand.random_q(8, generator=torch.Generator().manual_seed(1))
        T = hand.link_poses(q)
        assert T.shape == (8, len(hand.link_names), 4, 4)
        R = T[..., :3, :3]
        eye = torch.eye(3, dtype=T.dtype).expand_as(R)
        assert torch.allclose(R.transpose(-1, -2) @ R, eye, atol=1e-9)
        assert torch.allclose(torch.det(R), torch.ones_like(torch.det(R)), atol=1e-9)
        base = T[:, hand.link_names.index(hand.base_link)]
        assert torch.allclose(base, torch.eye(4, dtype=T.dtype).expand_as(base), atol=1e-9)

    def test_root_pose_is_applied(self, hand):
        import torch

        q = hand.random_q(4, generator=torch.Generator().manual_seed(2))
        root = torch.eye(4, dtype=q.dtype).repeat(4, 1, 1)
        c, s = 0.6, 0.8
        root[:, :3, :3] = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=q.dtype)
        root[:, :3, 3] = torch.tensor([0.1, -0.2, 0.3], dtype=q.dtype)
        assert torch.allclose(hand.link_poses(q, root), root[:, None] @ hand.link_poses(q), atol=1e-12)

    def test_fk_float32_matches_float64(self, hand):
        import torch

        h32 = hand.to(dtype="float32")
        q = hand.random_q(32, generator=torch.Generator().manual_seed(3))
        d = (h32.link_poses(q.float()).double() - hand.link_poses(q)).abs().max().item()
        assert d < self.fk_tol32

    def test_float32_and_back_is_the_float64_hand_bit_for_bit(self, hand):
        """A hand moved to float32 and back equals the one built in float64 (limits, template, FK): the values
        come from the float64 originals, not from a cast of float32's rounding (a simulator amplifies 1e-8 into
        other outcomes for marginal grasps: docs/evaluation.md, "Float precision")."""
        import torch

        back = hand.to(dtype="float32").to(dtype="float64")
        assert back.dtype == torch.float64
        for name in ("lower", "upper", "template_q"):
            assert torch.equal(getattr(back, name), getattr(hand, name)), name
        q = hand.random_q(8, generator=torch.Generator().manual_seed(4))
        assert torch.equal(back.link_poses(q), hand.link_poses(q))

    def test_fk_is_differentiable(self, hand):
        import torch

        q = hand.random_q(2, generator=torch.Generator().manual_seed(4)).requires_grad_(True)
        s = hand.surface_samples(256, seed=0)
        hand.surface_points(q, s).square().sum().backward()
        assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0

    def test_surface_samples_deterministic_and_follow_fk(self, hand):
        import torch

        a, b = hand.surface_samples(500, seed=7), hand.surface_samples(500, seed=7)
        c = hand.surface_samples(500, seed=8)
        assert torch.equal(a.local, b.local) and torch.equal(a.link_index, b.link_index)
        assert not torch.equal(a.local, c.local)
        assert a.local.shape == (500, 3) and a.barycentric.shape == (500, 3)
        assert torch.allclose(a.barycentric.sum(-1), torch.ones(500, dtype=a.barycentric.dtype), atol=1e-9)
        assert torch.allclose(a.normal.norm(dim=-1), torch.ones(500, dtype=a.normal.dtype), atol=1e-6)
        q = hand.random_q(3, generator=torch.Generator().manual_seed(5))
        if not getattr(hand, "rigid_surface", True):
            q = hand.template_q[None]  # skinned surfaces are rigid in their rest pose only
        T = hand.link_poses(q)[:, a.link_index]  # (B, P, 4, 4)
        manual = torch.einsum("bpij,pj->bpi", T[..., :3, :3], a.local) + T[..., :3, 3]
        assert torch.allclose(hand.surface_points(q, a), manual, atol=1e-12)

    def test_keypoints_and_annotations(self, hand):
        import torch

        from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

        q = hand.template_q[None]
        kp = hand.keypoints(q)
        assert kp.shape == (1, len(KEYPOINT_NAMES), 3) and torch.isfinite(kp).all()
        # keypoints follow the root pose: with a root pose T they are T applied to the root-frame keypoints
        from intermash_core.geometry.rotations import axis_angle_to_matrix

        T = torch.eye(4, dtype=q.dtype, device=q.device)
        T[:3, :3] = axis_angle_to_matrix(torch.tensor([0.3, -0.5, 0.9], dtype=q.dtype, device=q.device))
        T[:3, 3] = torch.tensor([0.1, -0.2, 0.05], dtype=q.dtype, device=q.device)
        moved = hand.keypoints(q, T[None])
        torch.testing.assert_close(moved, kp @ T[:3, :3].T + T[:3, 3], rtol=0, atol=1e-5)
        assert hand.keypoint_mask.shape == (len(KEYPOINT_NAMES),) and bool(hand.keypoint_mask[0])
        assert int(hand.keypoint_mask.sum()) >= 1 + 4 * 2  # wrist and at least two fingers
        # the present keypoints are distinct points on the hand: each within 6 cm of a link origin or a contact
        # candidate (FK), no two within 1 mm, and they follow the joints (a random pose moves them)
        m = hand.keypoint_mask.bool()
        on_hand = torch.cat([hand.link_poses(q)[0, :, :3, 3], hand.contact_candidates(q)[0]])  # (L + C, 3)
        near = torch.cdist(kp[0, m], on_hand).min(-1).values  # (K',)
        assert float(near.max()) < 0.06, f"a keypoint is {float(near.max()) * 1000:.1f} mm away from the hand"
        pair = torch.cdist(kp[0, m], kp[0, m]) + torch.eye(int(m.sum()), dtype=kp.dtype, device=kp.device)
        assert float(pair.min()) > 1e-3, "two present keypoints coincide"
        q2 = hand.random_q(1, generator=torch.Generator().manual_seed(21))
        assert float((hand.keypoints(q2) - kp)[0, m].norm(dim=-1).max()) > 1e-3, "keypoints ignore the joints"
        assert len(hand.fingertip_links) >= 2
        cc = hand.contact_candidates(q)
        assert cc.ndim == 3 and cc.shape[1] >= 10
        centres, radii, links = hand.collision_proxies(q)
        assert centres.shape[1] == radii.shape[0] == links.shape[0] > 0 and torch.all(radii > 0)

    def test_template_has_no_self_penetration(self, hand):
        assert float(hand.self_penetration(hand.template_q[None])[0]) < 1e-6

    # -- every declared member, with value checks ---------------------------------------------------
    @staticmethod
    def _root_poses(n, like):
        """(n, 4, 4) a fixed rotation about z plus a translation, in ``like``'s dtype and device."""
        import torch

        root = torch.eye(4, dtype=like.dtype, device=like.device).repeat(n, 1, 1)
        c, s = 0.6, 0.8
        root[:, :3, :3] = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=like.dtype)
        root[:, :3, 3] = torch.tensor([0.1, -0.2, 0.3], dtype=like.dtype)
        return root

    def test_sizes_device_and_dtype(self, hand):
        import torch

        assert hand.num_joints == len(hand.joint_names) and hand.num_dof == len(hand.dof_names)
        assert isinstance(hand.dtype, torch.dtype) and hand.dtype.is_floating_point
        assert isinstance(hand.device, torch.device)
        for t in (
            hand.lower,
            hand.upper,
            hand.template_q,
            hand.palm_normal,
            hand.link_poses(hand.template_q[None]),
        ):
            assert t.dtype == hand.dtype and t.device.type == hand.device.type
        h32 = hand.to(dtype="float32")
        assert h32.dtype == torch.float32 and h32.random_q(2).dtype == torch.float32
        assert h32.link_poses(h32.template_q[None]).dtype == torch.float32
        assert [hand.link_index(n) for n in hand.link_names] == list(range(len(hand.link_names)))

    def test_random_q_inside_limits_mimic_consistent_and_seeded(self, hand):
        import torch

        q = hand.random_q(64, generator=torch.Generator().manual_seed(10))
        assert q.shape == (64, hand.num_joints) and q.dtype == hand.dtype
        assert torch.all(q >= hand.lower - 1e-9) and torch.all(q <= hand.upper + 1e-9)
        res = hand.mimic_residual(q)
        assert res.shape == (64, hand.num_joints - hand.num_dof)
        assert res.numel() == 0 or float(res.abs().max()) < 1e-9
        assert torch.equal(q, hand.random_q(64, generator=torch.Generator().manual_seed(10)))
        assert not torch.equal(q, hand.random_q(64, generator=torch.Generator().manual_seed(11)))
        assert float(q.std(0).max()) > 0

    def test_clamp_is_idempotent_and_inside_limits(self, hand):
        import torch

        g = torch.Generator().manual_seed(12)
        q = hand.random_q(32, generator=g)
        span = (hand.upper - hand.lower).clamp_max(10.0)
        noise = (torch.rand(q.shape, generator=g, dtype=torch.float64) - 0.5).to(q)  # (32, J) in [-0.5, 0.5)
        wild = q + 4 * noise * span
        c = hand.clamp(wild)
        assert c.shape == wild.shape and c.dtype == wild.dtype
        torch.testing.assert_close(
            c, torch.minimum(torch.maximum(wild, hand.lower), hand.upper), rtol=0, atol=0
        )
        assert torch.all(c >= hand.lower) and torch.all(c <= hand.upper)
        assert torch.equal(hand.clamp(c), c)
        inside = (wild >= hand.lower) & (wild <= hand.upper)
        assert torch.equal(c[inside], wild[inside]) and torch.equal(hand.clamp(q), q)

    def test_joint_frames_unit_axes_at_links_and_root_pose(self, hand):
        import torch

        q = hand.random_q(4, generator=torch.Generator().manual_seed(13))
        pos, axes = hand.joint_frames(q)
        assert pos.shape == axes.shape == (4, hand.num_joints, 3)
        torch.testing.assert_close(axes.norm(dim=-1), torch.ones_like(axes[..., 0]), rtol=0, atol=1e-9)
        T = hand.link_poses(q)
        gap = (pos[:, :, None] - T[:, None, :, :3, 3]).norm(dim=-1).min(-1).values  # (4, J)
        assert float(gap.max()) < 1e-9, "every joint sits at the origin of a link"
        root = self._root_poses(4, q)
        pr, ar = hand.joint_frames(q, root)
        R, t = root[:, :3, :3], root[:, :3, 3]
        torch.testing.assert_close(pr, pos @ R.transpose(1, 2) + t[:, None], rtol=0, atol=1e-9)
        torch.testing.assert_close(ar, axes @ R.transpose(1, 2), rtol=0, atol=1e-9)

    def test_joint_frames_are_the_motion_axes(self, hand):
        """Moving joint j alone (finite difference at the template) turns links about ``axes[j]`` through
        ``positions[j]`` or slides them along it; every joint moves some link."""
        import torch

        J, h, tol = hand.num_joints, 1e-6, 1e-4
        q = hand.template_q[None].repeat(J + 1, 1)  # (J + 1, J): the template, then one joint moved each
        q[1:] += h * torch.eye(J, dtype=q.dtype, device=q.device)
        T = hand.link_poses(q)  # (J + 1, L, 4, 4)
        pos, axes = hand.joint_frames(q[:1])
        dR = T[1:, :, :3, :3] @ T[:1, :, :3, :3].transpose(-1, -2)  # (J, L, 3, 3)
        w = torch.stack(
            [dR[..., 2, 1] - dR[..., 1, 2], dR[..., 0, 2] - dR[..., 2, 0], dR[..., 1, 0] - dR[..., 0, 1]], -1
        )
        w = w / (2 * h)  # (J, L, 3) angular velocity of each link
        v = (T[1:, :, :3, 3] - T[:1, :, :3, 3]) / h  # (J, L, 3) velocity of each link origin
        a, r = axes[0][:, None].expand_as(v), T[:1, :, :3, 3] - pos[0][:, None]  # (J, L, 3)
        turns = ((w - a).norm(dim=-1) < tol) & ((v - torch.linalg.cross(a, r, dim=-1)).norm(dim=-1) < tol)
        slides = (w.norm(dim=-1) < tol) & ((v - a).norm(dim=-1) < tol)
        still = (w.norm(dim=-1) < tol) & (v.norm(dim=-1) < tol)
        bad = ~(turns | slides | still)
        assert not bad.any(), f"joints {sorted({hand.joint_names[j] for j in bad.nonzero()[:, 0].tolist()})}"
        idle = ~(turns | slides).any(-1)
        assert not idle.any(), (
            f"joints moving no link: {[n for n, i in zip(hand.joint_names, idle.tolist()) if i]}"
        )

    def test_posed_equals_the_individual_methods(self, hand):
        import torch

        q = hand.random_q(3, generator=torch.Generator().manual_seed(14))
        root = self._root_poses(3, q)
        s = hand.surface_samples(200, seed=1)
        p = hand.posed(q, root, s)
        close = dict(rtol=0, atol=1e-12)
        torch.testing.assert_close(p.link_poses, hand.link_poses(q, root), **close)
        torch.testing.assert_close(p.surface, hand.surface_points(q, s, root), **close)
        torch.testing.assert_close(p.contact_candidates, hand.contact_candidates(q, root), **close)
        c, r, _ = hand.collision_proxies(q, root)
        torch.testing.assert_close(p.proxy_centres, c, **close)
        assert torch.equal(p.proxy_radii, r) and hand.posed(q, root).surface is None

    def test_self_penetration_is_the_sum_over_proxy_pairs(self, hand):
        import torch

        q = hand.random_q(8, generator=torch.Generator().manual_seed(15))
        sp = hand.self_penetration(q)
        assert sp.shape == (8,) and torch.isfinite(sp).all() and torch.all(sp >= 0)
        c, r, _ = hand.collision_proxies(q)
        pairs = hand.proxy_pairs
        assert pairs.ndim == 2 and pairs.shape[1] == 2 and pairs.dtype == torch.long
        if len(pairs) == 0:
            assert torch.equal(sp, torch.zeros_like(sp))
            return
        assert int(pairs.max()) < r.shape[0] and torch.all(pairs[:, 0] != pairs[:, 1])
        d = (c[:, pairs[:, 0]] - c[:, pairs[:, 1]]).norm(dim=-1)  # (8, P)
        expected = torch.relu(r[pairs[:, 0]] + r[pairs[:, 1]] - d).sum(-1)
        torch.testing.assert_close(sp, expected, rtol=0, atol=1e-12)

    def test_fingers_and_palm_normal(self, hand):
        from intermash_core.interfaces.embodiment import FINGER_NAMES

        assert len(hand.finger_names) == len(hand.fingertip_links) == len(set(hand.finger_names))
        assert set(hand.finger_names) <= set(FINGER_NAMES) and set(hand.fingertip_links) <= set(
            hand.link_names
        )
        n = hand.palm_normal
        assert n.shape == (3,) and abs(float(n.norm()) - 1) < 1e-6

    def test_palm_normal_points_to_the_side_the_fingers_curl_to(self, hand):
        """The normal is across the palm (perpendicular to wrist -> finger bases and to the row of finger bases);
        where the template pose curls the fingers, every non-thumb tip lies on the normal's side of its base.

        Measured on every built-in and ../shared/assets hand: tips 30-109 mm ahead of their bases along the normal,
        |cos(palm axis, normal)| at most 0.24 (Barrett's tilted palm); a flipped normal gives -30 mm or less. A
        template with straight fingers (MANO's flat rest pose: tips within 5 mm of the palm plane) has no side to
        check, only the perpendicularity.
        """
        import torch

        from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

        names = list(KEYPOINT_NAMES)
        n = hand.palm_normal
        with torch.no_grad():
            kp = hand.keypoints(hand.template_q[None])[0]  # (K, 3) in the base frame
        have = {k for k, m in zip(names, hand.keypoint_mask.tolist(), strict=True) if m}
        fingers = [f for f in ("index", "middle", "ring", "little") if {f"{f}_base", f"{f}_tip"} <= have]
        assert fingers, f"{hand.name}: no finger with both a base and a tip keypoint"
        bases = [kp[names.index(f"{f}_base")] for f in fingers]
        axes = []
        if "wrist" in have:
            axes.append(("wrist -> finger base", bases[0] - kp[names.index("wrist")]))
        if len(bases) > 1:
            axes.append(("the row of finger bases", bases[-1] - bases[0]))
        for what, axis in axes:
            cos = float(axis @ n / axis.norm())
            assert abs(cos) < 0.5, f"{hand.name}: the palm normal is along {what} (cos {cos:.2f})"
        ahead = {f: float((kp[names.index(f"{f}_tip")] - b) @ n) for f, b in zip(fingers, bases, strict=True)}
        if max(abs(v) for v in ahead.values()) < 0.005:
            return  # straight fingers at the template pose: no side to compare
        for f, v in ahead.items():
            assert v > 0.005, f"{hand.name}: the {f} tip is {v * 1000:.1f} mm along the palm normal"

    def test_info_has_the_declared_keys(self, hand):
        import json

        from intermash_core.interfaces.embodiment import HAND_INFO_KEYS

        info = hand.info()
        assert set(HAND_INFO_KEYS) <= set(info)
        assert info["name"] == hand.name and info["base_link"] == hand.base_link
        assert info["dof"] == hand.num_dof and info["num_joints"] == hand.num_joints
        assert list(info["joint_names"]) == list(hand.joint_names)
        assert list(info["fingertips"]) == list(hand.fingertip_links)
        json.dumps(info)

    def test_capabilities_and_require(self, hand):
        from intermash_core.errors import UsageError
        from intermash_core.interfaces.embodiment import HAND_CAPABILITIES

        caps = hand.capabilities
        assert isinstance(caps, frozenset) and caps <= set(HAND_CAPABILITIES)
        for c in caps:
            assert hand.require(c, "the embodiment contract") is not None
        for c in sorted(set(HAND_CAPABILITIES) - caps):
            with pytest.raises(UsageError) as e:
                hand.require(c, "the embodiment contract")
            assert repr(hand.name) in str(e.value) and repr(c) in str(e.value), str(e.value)
            assert "the embodiment contract" in str(e.value)
        with pytest.raises(UsageError, match="not a hand capability"):
            hand.require("no_such_capability", "the embodiment contract")
        for c in {"surface_meshes", "collision_meshes"} & caps:
            assert set(hand.require(c)) <= set(hand.link_names)
        if "kinematic_tree" in caps:
            self._check_kinematic_tree(hand, hand.require("kinematic_tree"))
        if "vertices" in caps:
            v = hand.vertices(hand.template_q[None])
            assert v.ndim == 3 and v.shape[0] == 1 and int(hand.faces.max()) < v.shape[1]

    @staticmethod
    def _check_kinematic_tree(hand, tree):
        """A tree of the hand's links, parents first, holding every joint of the joint vector."""
        from intermash_core.interfaces.embodiment import FINGER_NAMES

        assert tree.links[0] == tree.root and tree.parent_joint(tree.root) is None
        assert set(tree.links) <= set(hand.link_names) and hand.base_link in tree.links
        seen = set()
        for ln in tree.links:
            j = tree.parent_joint(ln)
            assert ln == tree.root or (j is not None and j.child == ln and j.parent in seen), ln
            seen.add(ln)
        in_tree = {j.name: j for j in tree.joints.values()}
        for n, lo, hi in zip(hand.joint_names, hand.lower.tolist(), hand.upper.tolist()):
            j = in_tree[n]
            assert j.type in ("revolute", "continuous", "prismatic"), (n, j.type)
            if j.type != "continuous":
                assert abs(j.lower - lo) < 1e-6 and abs(j.upper - hi) < 1e-6, (n, j.lower, j.upper, lo, hi)
        assert set(tree.fingers) <= set(FINGER_NAMES)
        assert all(ln in tree.links for links in tree.fingers.values() for ln in links)
        assert set(tree.mimic) <= set(hand.joint_names) and set(tree.collision_meshes) <= set(tree.links)

    @pytest.mark.gpu
    def test_cuda(self, hand):
        if not _cuda():
            pytest.skip("no CUDA device on this machine")
        import torch

        hc = hand.to(device="cuda", dtype="float32")
        q = hand.random_q(4, generator=torch.Generator().manual_seed(6))
        d = (hc.link_poses(q.float().cuda()).double().cpu() - hand.link_poses(q)).abs().max().item()
        assert d < self.fk_tol32
