"""The generator-quality levers: classifier-free guidance, the anchor condition, the guided step against a planted
penetration, and the geometric validation metrics against independently computed values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from intermash_core import create
from intermash_dit.diffusion import DDIMScheduler, DiffusionConfig, Guidance, NoiseSchedule, sample
from intermash_dit.generator import denoiser
from intermash_dit.geometry_metrics import decoded_hand, hand_geometry, nearest_grasp
from intermash_dit.model import PRESETS, GraspDiT

from .test_dit import pushed_into_box
from .test_model import INTERMASH, _one_thread, inputs, perturbed  # noqa: F401 (the autouse fixture)

TINY_CFG = dataclasses.replace(PRESETS["tiny"], null_object=True, anchor_condition=True)


# -- classifier-free guidance ------------------------------------------------------------------------------


def test_cfg_weight_zero_equals_the_unconditional_model():
    model = perturbed(INTERMASH, TINY_CFG)
    x, t, cond, tmpl, pts = inputs(model, 3)
    with torch.no_grad():
        ctx = model.encode_condition(cond, tmpl, pts)
        null = model.encode_condition(cond, tmpl, pts, drop_object=True)
        uncond = model(x, t, null)
        cond_out = model(x, t, ctx)
        torch.testing.assert_close(denoiser(model, ctx, null, 0.0)(x, t), uncond, rtol=0, atol=0)
        torch.testing.assert_close(denoiser(model, ctx, null, 1.0)(x, t), cond_out, rtol=0, atol=0)
        # the batched pair (conditional and null halves in one forward pass) equals the separate passes
        w = 2.5
        torch.testing.assert_close(
            denoiser(model, ctx, null, w)(x, t), uncond + w * (cond_out - uncond), rtol=1e-3, atol=5e-4
        )  # float32: one batch of 2 B rounds differently from two batches of B
        # the null condition carries nothing of the object: another object (tokens and NEA points) gives the
        # same output; the conditional output does change
        pts2 = [pts[0], pts[1] + 0.03]
        null2 = model.encode_condition(cond + 1.0, tmpl, pts2, drop_object=True)
        torch.testing.assert_close(model(x, t, null2), uncond, rtol=0, atol=1e-6)
        assert (model(x, t, model.encode_condition(cond + 1.0, tmpl, pts2)) - cond_out).abs().max() > 1e-3
        # but it still depends on the hand
        assert (
            model(x, t, model.encode_condition(cond, tmpl + 0.5, pts, drop_object=True)) - uncond
        ).abs().max() > 1e-3


def test_drop_object_per_sample_and_without_a_null_object():
    model = perturbed(INTERMASH, TINY_CFG)
    x, t, cond, tmpl, pts = inputs(model, 2)
    with torch.no_grad():
        mixed = model(x, t, model.encode_condition(cond, tmpl, pts, drop_object=torch.tensor([True, False])))
        null = model(x, t, model.encode_condition(cond, tmpl, pts, drop_object=True))
        full = model(x, t, model.encode_condition(cond, tmpl, pts))
    torch.testing.assert_close(mixed[0], null[0])
    torch.testing.assert_close(mixed[1], full[1])
    plain = GraspDiT(INTERMASH, PRESETS["tiny"])
    with pytest.raises(ValueError, match="null_object"):
        plain.encode_condition(cond, tmpl, pts, drop_object=True)


def test_anchor_condition_starts_as_the_identity_and_then_reads_its_own_anchor():
    model = perturbed(INTERMASH, TINY_CFG)
    x, t, cond, tmpl, pts = inputs(model, 2)
    with torch.no_grad():
        model.anchor_proj.weight.zero_()
        model.anchor_proj.bias.zero_()
        ctx = model.encode_condition(cond, tmpl, pts)
        base = model(x, t, ctx)
        torch.testing.assert_close(model(x, t, dataclasses.replace(ctx, anchor=None)), base, rtol=0, atol=0)
        model.anchor_proj.weight.normal_(0, 0.1, generator=torch.Generator().manual_seed(3))
        ctx = model.encode_condition(cond, tmpl, pts)
        assert ctx.anchor.shape == (2, model.n_tokens, model.cfg.hidden)
        # anchor i's input term is a function of condition token i (object half) and n + i (template half)
        n = model.n_tokens
        torch.testing.assert_close(
            ctx.anchor, model.anchor_proj(torch.cat([ctx.tokens[:, :n], ctx.tokens[:, n:]], dim=-1))
        )
        assert (model(x, t, ctx) - base).abs().max() > 1e-3


# -- the guided step reduces a planted penetration -----------------------------------------------------------


def _planted():
    """Encoded tokens of an allegro hand pushed 1.4 cm into box_02, and the box's SDF (4 rows)."""
    from intermash_core.geometry.sdf_grid import SdfStack, build_sdf_grid

    rep, tok, o = pushed_into_box()
    grid = build_sdf_grid(o.vertices, o.faces, resolution=32)
    return rep, tok, SdfStack.stack([grid] * 4).to(dtype=torch.float64)


def test_normalized_guidance_reduces_a_planted_penetration():
    """The exact denoiser of a narrow Gaussian around the penetrating grasp (x0 prediction): unguided samples stay
    inside like it; the normalised guided step with the dense penetration term on t <= 400 pulls them out."""
    from intermash_dit.physics import PhysicsConfig, PhysicsLoss

    rep, tok, sdf = _planted()
    gen_idx = torch.as_tensor(rep.layout.indices("generated"))
    mean = tok[0][:, gen_idx].mean(0)
    std = tok[0][:, gen_idx].std(0).clamp_min(1e-3)
    x0 = ((tok[..., gen_idx] - mean) / std).expand(4, -1, -1)  # (4, n, Dg) normalised

    def raw(xn):
        full = tok.expand(xn.shape[0], -1, -1).clone()
        full[..., gen_idx] = xn * std + mean
        return full

    phys = PhysicsLoss(rep, PhysicsConfig(penetration=0.0, penetration_mean=1.0, contact=0.0, self=0.0))
    sched = NoiseSchedule(DiffusionConfig(prediction="x0", beta_schedule="cosine"))
    sch = DDIMScheduler(sched)
    sch.set_timesteps(16)

    s2 = 0.05**2  # the prior's variance around the planted grasp (normalised units)

    def model_fn(x_t, t):  # E[x0 | x_t] for x0 ~ N(planted, s2 I)
        a = sched.abar(t, x_t)
        return (a.sqrt() * s2 * x_t + (1 - a) * x0.to(x_t)) / (a * s2 + 1 - a)

    def terms(xn):
        pts = decoded_hand(rep, raw(xn), 16)  # (4, n, R, 3)
        d = sdf(pts.reshape(4, -1, 3))  # (4, n R)
        return float((-d).clamp_min(0).amax(-1).mean()), float((d < 0).double().mean())

    def loss_fn(x0_hat, t):
        return phys(raw(x0_hat), sdf)  # (4,)

    plain = sample(model_fn, x0.shape, sch, torch.Generator().manual_seed(0), dtype=torch.float64)
    assert (
        plain - x0
    ).abs().max() < 0.3  # the unguided samples are the planted grasp up to the prior's spread
    guided = sample(
        model_fn,
        x0.shape,
        sch,
        torch.Generator().manual_seed(0),
        Guidance(loss_fn, 0.1, t_min=0, t_max=400, mode="normalized"),
        dtype=torch.float64,
    )
    deep0, inside0 = terms(plain)
    deep1, inside1 = terms(guided)
    assert deep0 > 0.01 and inside0 > 0.02, (deep0, inside0)  # the planted grasp is 1 cm+ deep
    assert deep1 < 0.5 * deep0 and inside1 < 0.5 * inside0, (deep0, deep1, inside0, inside1)


# -- geometric validation metrics on encoded grasps ---------------------------------------------------------


def test_geometric_metrics_of_encoded_grasps_equal_their_ground_truth():
    """On encoded grasps, the metrics equal values computed another way: the radius by numpy from the decoded
    points, the inside fraction by trimesh's exact inside test (the SDF grid is trilinear, so points within a
    grid cell of the surface may differ: at most 1 of the 2048 points here, so 4 are allowed), the deepest point by exact mesh distances; the
    nearest-grasp distance is 0 against the grasps themselves and the shift against a shifted copy."""
    import trimesh

    from intermash_core.geometry.sdf_grid import SdfStack, build_sdf_grid

    from ..representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 4)
    g.root_pose[:, :3, 3] += 0.07 * np.einsum("bij,j->bi", g.root_pose[:, :3, :3], hand.palm_normal.numpy())
    rep = create("representations", "intermash")
    tok = rep.encode(hand, g, objects).tokens.double()  # (4, n, D)
    grids = [build_sdf_grid(objects[o].vertices, objects[o].faces, resolution=48) for o in g.object_ids]
    sdf = SdfStack.stack(grids).to(dtype=torch.float64)
    pts = decoded_hand(rep, tok, 16)  # (4, n, R, 3)
    geo = hand_geometry(pts, sdf)
    P = pts.numpy()
    for k, oid in enumerate(g.object_ids):
        mesh = trimesh.Trimesh(objects[oid].vertices, objects[oid].faces, process=False)
        flat = P[k].reshape(-1, 3)
        radius = np.linalg.norm(P[k].mean(1), axis=-1).mean()
        assert float(geo["radius"][k]) == pytest.approx(radius, abs=1e-12)
        inside = mesh.contains(flat)
        assert abs(float(geo["inside"][k]) - inside.mean()) <= 4 / flat.shape[0], (
            oid,
            float(geo["inside"][k]),
        )
        depth = np.abs(trimesh.proximity.signed_distance(mesh, flat[inside])).max() if inside.any() else 0.0
        assert float(geo["deepest"][k]) == pytest.approx(depth, abs=1.5e-3), oid
    assert float(geo["inside"].max()) > 0.01  # the pushed-in hands really penetrate: the check is not vacuous
    c = geo["centres"]
    torch.testing.assert_close(nearest_grasp(c, c), torch.zeros(4, dtype=c.dtype), rtol=0, atol=0)
    shift = torch.tensor([0.003, -0.004, 0.0], dtype=c.dtype)  # 5 mm
    torch.testing.assert_close(nearest_grasp(c + shift, c), torch.full((4,), 0.005, dtype=c.dtype))


def test_training_logs_the_geometric_validation_and_keeps_the_best(tmp_path):
    """A short run with held-out objects logs the geometric metrics and writes model_best.ckpt at its best step."""
    import csv
    import json

    from intermash_core import save_grasps
    from intermash_core.cli import main
    from intermash_dit.lit import TrainConfig, train

    from .test_dit import _grasps

    d = tmp_path
    save_grasps(d / "allegro.grasps.safetensors", _grasps(2))
    assert main(["encode", "--data", str(d / "allegro.grasps.safetensors"), "--out", str(d / "tok")]) == 0
    cfg = TrainConfig(
        data=[str(d / "tok")], out=str(d / "run"), preset="tiny", batch_size=8, max_steps=6, holdout=2,
        val_every=3, checkpoint_every=3, progress=False, threads=1, val_t=[300], val_sample_steps=2,
        cond_dropout=0.2, model={"null_object": True, "self_condition": True}, diffusion=DiffusionConfig(prediction="v"), normalization="anchor",
        geometry_weight=0.01,
    )  # fmt: skip
    train(cfg)
    rows = list(csv.DictReader(open(d / "run" / "logs" / "metrics.csv")))
    keys = set(rows[0])
    for k in (
        "val/sample/nearest_mm", "val/sample/inside", "val/sample/radius_bias_mm", "val/x0_t300/inside",
        "val/x0_t300/object_sensitivity", "val/eps_mse",
    ):  # fmt: skip
        assert k in keys, k
    vals = [
        (int(r["step"]), float(r["val/sample/nearest_mm"])) for r in rows if r.get("val/sample/nearest_mm")
    ]
    assert len(vals) >= 2  # (the tiny train split is one batch an epoch: it validates every step)
    best = json.loads((d / "run" / "best.json").read_text())
    assert best["value"] == pytest.approx(min(v for _, v in vals), rel=1e-6)
    assert (d / "run" / "model_best.ckpt").is_file()


# -- per-anchor normalisation ---------------------------------------------------------------------------------


def test_per_token_statistics_standardise_each_anchor_and_the_codec_inverts_them():
    """``TokenStats.fit(per_token=True)``: each (anchor, channel) has mean 0 and std 1 after normalising (numpy's
    mean and ddof-1 std as the expectation); a channel that is constant at one anchor is floored at 0.1 x its
    pooled std instead of exploding; the DiT codec's encode/decode invert each other with such statistics."""
    from intermash_core.tokens import TokenStats
    from intermash_dit.generator import TokenCodec

    g = np.random.default_rng(0)
    tok = g.normal(size=(50, 128, 48)) * g.uniform(0.1, 3.0, size=(128, 48)) + g.normal(size=(128, 48))
    tok[:, 5, 2] = 7.0  # constant at anchor 5
    st = TokenStats.fit(tok, per_token=True)
    assert st.per_token and np.asarray(st.mean).shape == (128, 48)
    z = st.normalize(torch.as_tensor(tok)).numpy()
    keep = np.ones((128, 48), bool)
    keep[5, 2] = False
    np.testing.assert_allclose(z.mean(0)[keep], 0.0, atol=1e-9)
    s_anchor = tok.std(0, ddof=1)  # (n, D)
    floor = 0.1 * tok.reshape(-1, 48).std(0, ddof=1)  # (D,)
    assert (s_anchor > floor).mean() > 0.9  # most (anchor, channel) pairs are not floored here
    np.testing.assert_allclose(
        z.std(0, ddof=1)[keep], (s_anchor / np.maximum(s_anchor, floor))[keep], atol=1e-9
    )
    assert np.asarray(st.std)[5, 2] == pytest.approx(floor[2], rel=1e-9)
    pooled = TokenStats.fit(tok)
    assert not pooled.per_token and np.asarray(pooled.mean).shape == (48,)
    codec = TokenCodec(INTERMASH, st)
    raw = torch.as_tensor(tok[:4])
    x = codec.encode_x(raw)  # (4, n, Dg)
    gi = INTERMASH.indices("generated")
    np.testing.assert_allclose(x.numpy(), z[:4][..., gi], atol=1e-12)
    back = codec.decode(x, codec.condition_of(raw))
    torch.testing.assert_close(back, raw, rtol=0, atol=1e-12)


# -- self-conditioning --------------------------------------------------------------------------------------


def test_sampling_feeds_each_step_the_previous_clean_estimate():
    """``sample(self_condition=True)`` calls the model with zeros first and then with the previous step's x0_hat;
    ``training_loss`` gives half the batch the model's own gradient-free estimate and the rest zeros."""
    from intermash_dit.diffusion import DDPMScheduler, training_loss

    sched = NoiseSchedule(DiffusionConfig(prediction="v", beta_schedule="cosine"))
    sch = DDPMScheduler(sched)
    sch.set_timesteps(5)
    seen, x0s = [], []

    def model_fn(x, t, x_self):
        seen.append(x_self.clone())
        out = 0.3 * x + 0.1 * x_self
        x0s.append(sched.split_output(out, x, t)[0])
        return out

    sample(model_fn, (6, 4), sch, torch.Generator().manual_seed(0), dtype=torch.float64, self_condition=True)
    assert len(seen) == 5 and torch.equal(seen[0], torch.zeros(6, 4, dtype=torch.float64))
    for k in range(1, 5):
        torch.testing.assert_close(seen[k], x0s[k - 1], rtol=0, atol=0)

    calls = []

    def fn(x, t, x_self):
        calls.append((torch.is_grad_enabled(), x_self.clone()))
        return x * 0.5

    x0 = torch.randn(200, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    training_loss(fn, sched, x0, generator=torch.Generator().manual_seed(2), self_condition=True)
    (g0, first), (g1, second) = calls
    assert not g0 and g1  # the estimate pass runs without gradients, the trained pass with
    assert torch.equal(first, torch.zeros_like(first))
    used = (second != 0).any(-1)
    assert 0.35 < used.double().mean().item() < 0.65  # about half (200 draws)


def test_self_condition_input_starts_at_zero_and_changes_the_output_once_trained():
    cfg = dataclasses.replace(PRESETS["tiny"], self_condition=True)
    model = perturbed(INTERMASH, cfg)
    x, t, cond, tmpl, pts = inputs(model, 2)
    with torch.no_grad():
        for lin in model.self_embed.proj:
            lin.weight.zero_()
            lin.bias.zero_()
        ctx = model.encode_condition(cond, tmpl, pts)
        base = model(x, t, ctx)
        torch.testing.assert_close(model(x, t, ctx, torch.randn_like(x)), base, rtol=0, atol=0)
        model.self_embed.proj[0].weight.normal_(0, 0.1, generator=torch.Generator().manual_seed(0))
        assert (model(x, t, ctx, torch.randn_like(x)) - base).abs().max() > 1e-3
    with pytest.raises(ValueError, match="self_condition"):
        GraspDiT(INTERMASH, PRESETS["tiny"])(x, t, ctx, x)
