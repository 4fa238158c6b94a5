"""Contract tests every plugin of a kind must pass.

Subclass one in a test module and provide the factory; pytest collects the inherited tests::

    class TestAllegro(EmbodimentContract):
        hand_name = "allegro"

Each contract documents its tolerances. They use only the public interfaces.
"""

from __future__ import annotations

import pytest

__all__ = [
    "EmbodimentContract",
    "RepresentationContract",
    "GeneratorContract",
    "EvaluatorContract",
    "ObjectSetContract",
]


def _cuda():
    import torch

    return torch.cuda.is_available()


# ---------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------
class RepresentationContract:
    """What every :class:`~intermash_core.interfaces.Representation` guarantees.

    Provide :meth:`make_representation` and :meth:`make_inputs` returning ``(hand, grasps, objects)``.
    ``round_trip_tol_m`` is the allowed mean L1 Chamfer (m, sum of both directions) between the decoded
    hand points and the ground-truth hand surface. ``precision_tol_m`` is the allowed largest difference (m)
    between the points decoded from the same tokens in float32 and in float64, and between CUDA and the CPU.
    ``max_failed_fraction`` is the largest fraction of the (well-formed) inputs ``encode`` may report in
    ``EncodedTokens.failed``; the round trip checks every other grasp, so a representation cannot pass it by
    reporting grasps failed.
    """

    round_trip_tol_m = 0.01
    #: fraction of the well-formed inputs of :meth:`make_inputs` that encode may report failed (0: none)
    max_failed_fraction = 0.0
    #: float32 vs float64 and CUDA vs CPU decode agreement (m, largest difference of any decoded point)
    precision_tol_m = 1e-5

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        raise NotImplementedError

    @classmethod
    def make_inputs(cls):
        raise NotImplementedError

    def hand_truth(self, hand, grasps, n=4096):
        import torch

        s = hand.surface_samples(n, seed=123)
        q = torch.as_tensor(grasps.joints, dtype=hand.dtype)
        root = torch.as_tensor(grasps.root_pose, dtype=hand.dtype)
        return hand.surface_points(q, s, root)  # (N, n, 3)

    @pytest.fixture(scope="class")
    @classmethod
    def encoded(cls):
        rep = cls.make_representation()
        hand, grasps, objects = cls.make_inputs()
        return rep, hand, grasps, objects, rep.encode(hand, grasps, objects)

    def test_layout(self, encoded):
        rep, *_ = encoded
        lay = rep.layout
        assert lay.n_tokens > 0 and lay.dim > 0
        covered = sorted(i for g in lay.groups for i in range(g.start, g.stop))
        assert covered == list(range(lay.dim)), "feature groups must tile the feature vector exactly"
        assert {g.role for g in lay.groups} <= {"generated", "condition"}
        assert lay.by_role("generated"), "some features must be generated"

    def test_shapes_and_finite(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        assert enc.tokens.shape == (len(grasps), rep.layout.n_tokens, rep.layout.dim)
        assert torch.isfinite(enc.tokens).all() and enc.loss.shape == (len(grasps),)

    def _allowed_failures(self, n: int) -> int:
        import math

        return math.floor(self.max_failed_fraction * n + 1e-9)

    def test_well_formed_grasps_are_not_reported_failed(self, encoded):
        """The inputs are well-formed grasps: ``encode`` reports at most ``max_failed_fraction`` of them in
        ``failed``, each at most once, by its index among the inputs."""
        rep, hand, grasps, objects, enc = encoded
        idx = [i for i, _ in enc.failed]
        assert len(set(idx)) == len(idx), f"a grasp is reported failed twice: {enc.failed}"
        assert all(0 <= i < len(grasps) for i in idx), f"failed indices out of range: {enc.failed}"
        allowed = self._allowed_failures(len(grasps))
        assert len(idx) <= allowed, (
            f"{len(idx)} of {len(grasps)} well-formed grasps reported failed (at most {allowed} allowed, "
            f"max_failed_fraction={self.max_failed_fraction}): {enc.failed}"
        )

    def test_round_trip(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        dec = rep.decode(enc.tokens, resolution=64, hand=hand)
        truth = self.hand_truth(hand, grasps).to(dec.hand_points)
        failed = {i for i, _ in enc.failed}
        checked = 0
        for i in range(len(grasps)):
            if i in failed:
                continue
            pts = dec.hand_points[i][dec.hand_valid[i]]
            d = torch.cdist(pts, truth[i])
            cd = d.min(1).values.mean() + d.min(0).values.mean()
            assert cd.item() < self.round_trip_tol_m, f"grasp {i}: L1 Chamfer {cd.item():.4f} m"
            checked += 1
        # the skipped (failed) grasps are not a way around the check
        need = len(grasps) - self._allowed_failures(len(grasps))
        assert checked >= max(need, 1), f"the round trip checked {checked} of {len(grasps)} grasps"

    def test_deterministic(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        again = self.make_representation().encode(hand, grasps, objects)
        assert torch.allclose(again.tokens, enc.tokens, atol=1e-5)

    def _assert_same_geometry(self, a, b, what):
        """Two decodings of the same tokens agree: validity exactly, points (and contact) to ``precision_tol_m``."""
        import torch

        tol = self.precision_tol_m
        assert torch.equal(a.hand_valid.cpu(), b.hand_valid.cpu()), f"{what}: hand_valid differs"
        pairs = [("hand_points", a.hand_points, b.hand_points)]
        if a.object_points is not None or b.object_points is not None:
            assert a.object_points is not None and b.object_points is not None, f"{what}: object_points"
            pairs.append(("object_points", a.object_points, b.object_points))
        if a.contact is not None or b.contact is not None:
            assert a.contact is not None and b.contact is not None, f"{what}: contact"
            pairs.append(("contact", a.contact, b.contact))
        for name, x, y in pairs:
            assert x.shape == y.shape, f"{what}: {name} shapes {tuple(x.shape)} != {tuple(y.shape)}"
            d = (x.detach().double().cpu() - y.detach().double().cpu()).abs().max().item()
            assert d <= tol, f"{what}: {name} differ by up to {d:.3g} (tolerance {tol:g})"

    def test_dtype(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        r32, r64 = self.make_representation(dtype="float32"), self.make_representation(dtype="float64")
        d32 = r32.decode(enc.tokens.float(), resolution=16, hand=hand)
        d64 = r64.decode(enc.tokens.double(), resolution=16, hand=hand)
        assert d64.hand_points.dtype == torch.float64 and d32.hand_points.dtype == torch.float32
        assert torch.isfinite(d64.hand_points).all()
        self._assert_same_geometry(d32, d64, "float32 vs float64 decode")

    def test_decode_is_differentiable_in_the_tokens_only(self, encoded):
        """A generator's physics loss backpropagates through ``decode`` to the tokens; a plain decode (tokens
        that need no gradient) carries no autograd graph (no representation weights train through it)."""
        import torch

        rep, hand, grasps, objects, enc = encoded
        plain = rep.decode(enc.tokens[:2].float(), resolution=16, hand=hand)
        assert not plain.hand_points.requires_grad, "decode of plain tokens built an autograd graph"
        tok = enc.tokens[:2].float().clone().requires_grad_(True)
        dec = rep.decode(tok, resolution=16, hand=hand)
        pts = dec.hand_points[dec.hand_valid]  # (V, 3)
        assert pts.requires_grad, "decoded hand points are not differentiable in the tokens"
        (g,) = torch.autograd.grad(pts.sum(), tok)
        gen = rep.layout.indices("generated")
        assert torch.isfinite(g).all() and float(g[..., gen].abs().sum()) > 0
        torch.testing.assert_close(dec.hand_points.detach(), plain.hand_points, rtol=0, atol=1e-6)

    @pytest.mark.gpu
    def test_cuda(self, encoded):
        if not _cuda():
            pytest.skip("no CUDA device on this machine")
        rep, hand, grasps, objects, enc = encoded
        cpu = self.make_representation().decode(enc.tokens.float(), resolution=16, hand=hand)
        rc = self.make_representation(device="cuda")
        dec = rc.decode(enc.tokens.float().cuda(), resolution=16, hand=hand)
        assert dec.hand_points.is_cuda
        self._assert_same_geometry(dec, cpu, "CUDA vs CPU decode")


# ---------------------------------------------------------------------------------------------------
class GeneratorContract:
    """What every :class:`~intermash_core.interfaces.Generator` guarantees.

    Provide :meth:`make_generator` (a small trained or untrained instance) and :meth:`make_condition` returning
    ``(condition (B, n, Dc), hand_condition (n, Dt))`` in raw units for that generator's layout.
    :meth:`reference_stats` gives the per-channel statistics of the tokens it models (default: the generator's
    ``stats``); samples must be in those raw units: every generated channel spreads by about the same number of
    its own standard deviations (``spread_ratio_tol``, the largest over the smallest such spread).
    """

    #: largest / smallest per-channel sample spread, each in units of its channel's std (1 when every channel
    #: is scaled by its own statistics; a generated channel left normalised or scaled by another channel's
    #: statistics gives hundreds)
    spread_ratio_tol = 4.0

    def make_generator(self):
        raise NotImplementedError

    def make_condition(self):
        raise NotImplementedError

    def reference_stats(self, gen):
        """``(mean, std)``, (D,) or (n, D), in raw units of the tokens ``gen`` models; default: ``gen.stats``."""
        stats = getattr(gen, "stats", None)
        if stats is None:
            pytest.skip(f"{type(gen).__name__} has no stats: override reference_stats to check sample units")
        return stats.mean, stats.std

    def _sample(self, gen, seed, s=2):
        import torch

        cond, tpl = self.make_condition()
        return cond, gen.sample(cond, tpl, s, generator=torch.Generator().manual_seed(seed))

    def test_sample_layout_determinism_and_seed(self):
        import torch

        gen = self.make_generator()
        lay = gen.layout
        cond, a = self._sample(gen, 0)
        _, b = self._sample(gen, 0)
        _, c = self._sample(gen, 1)
        assert a.shape == (cond.shape[0], 2, lay.n_tokens, lay.dim)
        assert torch.equal(a, b), "equal generator states must give bit-identical samples"
        gi = lay.indices("generated")
        assert not torch.allclose(a[..., gi], c[..., gi]), "a different seed must give a different sample"
        # two samples of one condition differ; the condition groups are the condition, copied
        assert not torch.allclose(a[:, 0][..., gi], a[:, 1][..., gi])
        ci = lay.indices("condition")
        torch.testing.assert_close(a[..., ci], cond[:, None].expand(-1, 2, -1, -1).to(a), rtol=0, atol=1e-5)
        assert torch.isfinite(a).all()

    def test_samples_are_in_the_raw_units_of_each_channel(self):
        """Sampled generated channels are scaled by their own statistics: measured over every sample and token,
        each channel's spread in units of its std is the same within ``spread_ratio_tol``."""
        import torch

        gen = self.make_generator()
        gi = gen.layout.indices("generated")
        mean, std = (torch.as_tensor(v, dtype=torch.float64) for v in self.reference_stats(gen))
        # (D,) pooled per channel, or (n, D) per token and channel
        assert mean.shape == std.shape and mean.shape[-1] == gen.layout.dim and torch.all(std > 0)
        _, a = self._sample(gen, 5)
        z = ((a.double().cpu() - mean) / std)[..., gi].reshape(-1, len(gi))  # (B S n, Dg) in channel stds
        assert torch.isfinite(z).all()
        spread = z.std(0)
        ratio = float(spread.max() / spread.min())
        names = [g.name for g in gen.layout.groups for _ in range(g.start, g.stop)]
        lo, hi = (names[gi[int(i)]] for i in (spread.argmin(), spread.argmax()))
        assert ratio < self.spread_ratio_tol, (
            f"channel spreads differ {ratio:.3g}x in units of their std (smallest in {lo}, largest in {hi}): "
            f"are the samples denormalised with their own channels' statistics?"
        )

    def test_checkpoint_round_trip_reproduces_samples(self, tmp_path):
        import torch

        gen = self.make_generator()
        path = gen.save(tmp_path / "gen.ckpt")
        again = type(gen).from_checkpoint(path)
        _, a = self._sample(gen, 3)
        _, b = self._sample(again, 3)
        assert torch.equal(a, b), "a saved and reopened generator must sample bit for bit the same"
        assert again.layout == gen.layout and again.hands == gen.hands

    def test_damaged_checkpoint_is_a_clear_error(self, tmp_path):
        import pytest

        from intermash_core.errors import DataFormatError

        gen = self.make_generator()
        bad = tmp_path / "bad.ckpt"
        bad.write_bytes(b"not a checkpoint")
        with pytest.raises(DataFormatError, match="bad.ckpt"):
            type(gen).from_checkpoint(bad)
        with pytest.raises(DataFormatError, match="missing.ckpt"):
            type(gen).from_checkpoint(tmp_path / "missing.ckpt")


# ---------------------------------------------------------------------------------------------------
class EvaluatorContract:
    """What every :class:`~intermash_core.interfaces.Evaluator` guarantees.

    Provide :meth:`make_evaluator` and :meth:`make_inputs` returning ``(hand, grasps, objects)``: grasps that
    cannot hold their object (e.g. the hand 8-10 cm away from it), which every evaluator must evaluate without
    error and report as failures; and :meth:`make_holding_inputs`, grasps known to hold their object (e.g.
    accepted grasps of a shipped dataset, checked with the same protocol), which it must report as successes, so
    an evaluator that always answers "fail" cannot pass.
    """

    def make_evaluator(self):
        raise NotImplementedError

    def make_inputs(self):
        raise NotImplementedError

    def make_holding_inputs(self):
        raise NotImplementedError(
            "EvaluatorContract needs make_holding_inputs() -> (hand, grasps, objects): grasps known to hold"
        )

    def test_grasps_known_to_hold_pass(self, tmp_path):
        import json

        ev = self.make_evaluator()
        hand, grasps, objects = self.make_holding_inputs()
        assert len(grasps) > 0
        rep = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path))
        got = [(r.index, r.success, r.error) for r in rep.results]
        assert got == [(i, True, None) for i in range(len(grasps))], f"grasps known to hold: {got}"
        assert rep.summary.n == len(grasps) and rep.summary.success_rate == 1 and rep.summary.errors == 0
        rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines() if line]
        assert sorted((r["index"], r["success"]) for r in rows) == [(i, True) for i in range(len(grasps))]

    def test_results_per_grasp_and_summary(self, tmp_path):
        ev = self.make_evaluator()
        hand, grasps, objects = self.make_inputs()
        rep = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path))
        assert len(rep.results) == len(grasps)
        assert [r.index for r in rep.results] == list(range(len(grasps)))
        s = rep.summary
        assert s.n == len(grasps) and s.spec_hash
        # the hands do not touch their objects: each grasp is evaluated (no error) and fails
        assert [(r.success, r.error) for r in rep.results] == [(False, None)] * len(grasps), [
            (r.index, r.success, r.error) for r in rep.results
        ]
        assert s.success_rate == 0 and s.errors == 0, s
        assert (tmp_path / "results.jsonl").is_file() and (tmp_path / "summary.json").is_file()
        import json

        rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines() if line]
        assert sorted((r["index"], r["success"]) for r in rows) == [(i, False) for i in range(len(grasps))]

    def test_same_inputs_same_summary(self, tmp_path):
        ev = self.make_evaluator()
        hand, grasps, objects = self.make_inputs()
        a = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path / "a")).summary
        b = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path / "b")).summary
        import json

        assert json.dumps(a.results_json(), sort_keys=True) == json.dumps(b.results_json(), sort_keys=True)


# ---------------------------------------------------------------------------------------------------
class ObjectSetContract:
    """What every :class:`~intermash_core.interfaces.ObjectSet` guarantees. Provide :meth:`make_object_set`."""

    def make_object_set(self):
        raise NotImplementedError

    def test_ids_split_and_meshes(self):
        import numpy as np

        s = self.make_object_set()
        ids = s.ids()
        assert ids and len(set(ids)) == len(ids) and ids == s.ids()
        assert set(s.ids("train")) | set(s.ids("test")) == set(ids)
        assert not set(s.ids("train")) & set(s.ids("test"))
        for oid in ids[:5]:
            o = s.get_object(oid)
            assert o.id == oid and o.vertices.ndim == 2 and o.faces.shape[1] == 3
            assert np.isfinite(o.vertices).all()
            m = o.to_trimesh()
            assert m.is_watertight, f"object {oid!r} is not watertight"

    def test_unknown_id_lists_known(self):
        from intermash_core.errors import UnknownComponentError

        s = self.make_object_set()
        with pytest.raises(UnknownComponentError) as e:
            s.get_object("no-such-object-id")
        msg = str(e.value)
        assert "'no-such-object-id'" in msg, msg
        # UnknownComponentError lists the known names, sorted and comma-separated, then maybe a hint:
        # "object 'x' is not registered; known objects: a, b. Did you mean 'y'?"
        head = f"; known {e.value.kind}s: "
        assert head in msg, msg
        listed = msg.split(head, 1)[1].split(". Did you mean", 1)[0].removesuffix(".").split(", ")
        # exactly the known ids, each once, sorted: none missing, none invented, none repeated
        missing, extra = sorted(set(s.ids()) - set(listed)), sorted(set(listed) - set(s.ids()))
        assert not missing, f"known ids missing from the message: {missing[:10]} (message: {msg[:300]})"
        assert not extra, f"the message lists ids the set does not have: {extra[:10]} (message: {msg[:300]})"
        assert listed == sorted(s.ids()), f"listed {len(listed)} ids, the set has {len(s.ids())}"
        assert e.value.known == sorted(s.ids())
