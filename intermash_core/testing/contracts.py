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
        assert hand.keypoint_mask.shape == (len(KEYPOINT_NAMES),) and bool(hand.keypoint_mask[0])
        assert int(hand.keypoint_mask.sum()) >= 1 + 4 * 2  # wrist and at least two fingers
        assert len(hand.fingertip_links) >= 2
        cc = hand.contact_candidates(q)
        assert cc.ndim == 3 and cc.shape[1] >= 10
        centres, radii, links = hand.collision_proxies(q)
        assert centres.shape[1] == radii.shape[0] == links.shape[0] > 0 and torch.all(radii > 0)

    def test_template_has_no_self_penetration(self, hand):
        if not hasattr(hand, "self_penetration"):
            pytest.skip("embodiment has no self_penetration")
        assert float(hand.self_penetration(hand.template_q[None])[0]) < 1e-6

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
    hand points and the ground-truth hand surface.
    """

    round_trip_tol_m = 0.01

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

    def test_round_trip(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        dec = rep.decode(enc.tokens, resolution=64, hand=hand)
        truth = self.hand_truth(hand, grasps).to(dec.hand_points)
        failed = {i for i, _ in enc.failed}
        for i in range(len(grasps)):
            if i in failed:
                continue
            pts = dec.hand_points[i][dec.hand_valid[i]]
            d = torch.cdist(pts, truth[i])
            cd = d.min(1).values.mean() + d.min(0).values.mean()
            assert cd.item() < self.round_trip_tol_m, f"grasp {i}: L1 Chamfer {cd.item():.4f} m"

    def test_deterministic(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        again = self.make_representation().encode(hand, grasps, objects)
        assert torch.allclose(again.tokens, enc.tokens, atol=1e-5)

    def test_dtype(self, encoded):
        import torch

        rep, hand, grasps, objects, enc = encoded
        r64 = self.make_representation(dtype="float64")
        dec = r64.decode(enc.tokens.double(), resolution=16, hand=hand)
        assert dec.hand_points.dtype == torch.float64

    @pytest.mark.gpu
    def test_cuda(self, encoded):
        if not _cuda():
            pytest.skip("no CUDA device on this machine")
        rep, hand, grasps, objects, enc = encoded
        rc = self.make_representation(device="cuda")
        dec = rc.decode(enc.tokens.cuda(), resolution=16, hand=hand)
        assert dec.hand_points.is_cuda


# ---------------------------------------------------------------------------------------------------
class GeneratorContract:
    """What every :class:`~intermash_core.interfaces.Generator` guarantees.

    Provide :meth:`make_generator` (a small trained or untrained instance) and :meth:`make_condition`
    returning a (B, n, Dc) tensor and the expected ``(n, Dg)``.
    """

    def make_generator(self):
        raise NotImplementedError

    def make_condition(self):
        raise NotImplementedError

    def test_sample_shape_and_determinism(self):
        import torch

        gen = self.make_generator()
        cond, (n, dg) = self.make_condition()
        a = gen.sample(cond, 2, generator=torch.Generator().manual_seed(0))
        b = gen.sample(cond, 2, generator=torch.Generator().manual_seed(0))
        assert a.shape == (cond.shape[0], 2, n, dg)
        assert torch.isfinite(a).all() and torch.equal(a, b)


# ---------------------------------------------------------------------------------------------------
class EvaluatorContract:
    """What every :class:`~intermash_core.interfaces.Evaluator` guarantees.

    Provide :meth:`make_evaluator` and :meth:`make_inputs` returning ``(hand, grasps, objects)``.
    """

    def make_evaluator(self):
        raise NotImplementedError

    def make_inputs(self):
        raise NotImplementedError

    def test_results_per_grasp_and_summary(self, tmp_path):
        ev = self.make_evaluator()
        hand, grasps, objects = self.make_inputs()
        rep = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path))
        assert len(rep.results) == len(grasps)
        assert [r.index for r in rep.results] == list(range(len(grasps)))
        s = rep.summary
        assert s.n == len(grasps) and 0 <= s.success_rate <= 1 and s.spec_hash
        assert (tmp_path / "results.jsonl").is_file() and (tmp_path / "summary.json").is_file()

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
        with pytest.raises(UnknownComponentError):
            s.get_object("no-such-object-id")
