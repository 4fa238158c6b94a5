"""``RepresentationContract``: the contract of :mod:`intermash_core.interfaces.representation`."""

from __future__ import annotations

import pytest

from ._cuda import cuda_available as _cuda

__all__ = ["RepresentationContract"]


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
