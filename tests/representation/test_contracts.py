"""InterMASH, BPS and VAE pass the shared representation contract."""

from __future__ import annotations

import pytest

from intermash_core import create
from intermash_core.testing import RepresentationContract

from .conftest import grasp_like


class TestInterMASH(RepresentationContract):
    round_trip_tol_m = 0.006  # 4096 ground-truth points vs 64 decoded points per patch

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "intermash", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 4)


class TestInterMASHBarrett(TestInterMASH):
    @classmethod
    def make_inputs(cls):
        return grasp_like("barrett", 3)


class TestBPS(RepresentationContract):
    round_trip_tol_m = 0.05  # one point per anchor: BPS is coarse by construction

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "bps", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 3)


class TestVAE(RepresentationContract):
    round_trip_tol_m = 0.03  # a small VAE trained for 300 steps in the test (measured 13-15 mm)

    weights = None

    @pytest.fixture(scope="class", autouse=True)
    @classmethod
    def _weights(cls, trained_vae):
        cls.weights = str(trained_vae)

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "vae", {"weights": cls.weights, "device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 3)

    @pytest.fixture(scope="class")
    @classmethod
    def encoded(cls, _weights):
        rep = cls.make_representation()
        hand, grasps, objects = cls.make_inputs()
        return rep, hand, grasps, objects, rep.encode(hand, grasps, objects)

    def test_decode_is_the_trained_decoder_on_the_exact_latents(self, encoded):
        """The decoded points are the trained MLP decoder applied to the tokens' latents as they are (no rounding),
        moved out of the anchor frames: a numpy forward pass from the weights file (its ``decoder.*`` layers,
        ReLU between them), each anchor's frame (z toward the centre, x from a fixed reference axis) and the unit
        of the weights' JSON. The float64 representation matches it to 1e-9 m (measured 3e-16 m), the float32
        one to ``precision_tol_m`` (measured 1.2e-7 m); latents rounded through bfloat16 move the decoded hand
        points by up to 1.0 mm and the object points by up to 0.3 mm."""
        import json
        from pathlib import Path

        import numpy as np
        import torch
        from safetensors.numpy import load_file

        rep, hand, grasps, objects, enc = encoded
        W = load_file(self.weights)
        unit = json.loads(Path(self.weights).with_suffix(".json").read_text())["unit"]
        layers = sorted({int(k.split(".")[1]) for k in W if k.startswith("decoder.")})
        a = np.asarray(rep.layout.positions, dtype=np.float64)  # (n, 3) anchors
        zax = -a / np.linalg.norm(a, axis=1, keepdims=True)
        ref = np.tile([0.0, 0.0, 1.0], (len(a), 1))
        ref[np.abs(zax[:, 2]) > 0.9] = [1.0, 0.0, 0.0]
        xax = np.cross(ref, zax)
        xax /= np.linalg.norm(xax, axis=1, keepdims=True)
        R = np.stack([xax, np.cross(zax, xax), zax], axis=-1)  # (n, 3, 3), columns x, y, z

        def reference(latent):  # (N, n, Z) -> (N, n, K, 3) world points
            x = latent
            for j, li in enumerate(layers):
                x = x @ W[f"decoder.{li}.weight"].astype(np.float64).T + W[f"decoder.{li}.bias"]
                if j < len(layers) - 1:
                    x = np.maximum(x, 0.0)
            loc = x.reshape(*latent.shape[:-1], -1, 3)
            return np.einsum("nij,bnkj->bnki", R, loc * unit) + a[:, None]

        z = rep.layout.group("hand.latent").stop
        tok = enc.tokens.double()
        want_hand, want_obj = reference(tok[..., :z].numpy()), reference(tok[..., z:].numpy())
        for dtype, tol in (("float64", 1e-9), ("float32", self.precision_tol_m)):
            dec = self.make_representation(dtype=dtype).decode(tok.to(getattr(torch, dtype)), hand=hand)
            for what, got, want in (
                ("hand", dec.hand_points, want_hand),
                ("object", dec.object_points, want_obj),
            ):
                d = float(np.abs(got.double().numpy() - want).max())
                assert d <= tol, f"{dtype} decode, {what} points: {d:.3g} m from the decoder on the latents"
