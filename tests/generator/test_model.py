"""GraspDiT: built from a layout, zero at init, conditioned, rotary and neighbourhood attention, caching."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from intermash_core.geometry.sampling import fibonacci_sphere
from intermash_core.interfaces.representation import FeatureGroup, TokenLayout
from intermash_dit.model import (
    PRESETS,
    DiTConfig,
    GraspDiT,
    apply_rope,
    condition_groups,
    gather_groups,
    generated_groups,
    generated_slices,
    join_tokens,
    neighbour_bias,
    rope_tables,
    template_groups,
    template_slices,
)

# the tiny preset with NEA on cross-attention too (the presets leave it off for speed; the tests cover both)
TINY = dataclasses.replace(PRESETS["tiny"], nea_cross=True)


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny tensors: a second OpenMP thread only adds overhead (and stalls on a shared machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def make_layout(specs, n):
    groups, start = [], 0
    for name, size, role in specs:
        groups.append(FeatureGroup(name, start, start + size, "1", role))
        start += size
    return TokenLayout(n, tuple(groups), tuple(map(tuple, fibonacci_sphere(n, 0.2).tolist())))


INTERMASH = make_layout(
    [
        ("hand.rotation", 6, "generated"),
        ("hand.sh", 9, "generated"),
        ("hand.mask", 7, "generated"),
        ("contact.sh", 4, "generated"),
        ("object.rotation", 6, "condition"),
        ("object.sh", 9, "condition"),
        ("object.mask", 7, "condition"),
    ],
    128,
)
BPS = make_layout([("hand.bps", 3, "generated"), ("object.bps", 3, "condition")], 64)


def inputs(model: GraspDiT, b: int, seed: int = 0, dtype: torch.dtype = torch.float32):
    """Random (x, t, cond, template, nea_points) of batch ``b`` for ``model``."""
    g = torch.Generator().manual_seed(seed)
    n, dims = model.n_tokens, model.dims
    x = torch.randn(b, n, dims["generated"], generator=g, dtype=dtype)
    t = torch.randint(0, 1000, (b,), generator=g)
    cond = torch.randn(b, n, dims["condition"], generator=g, dtype=dtype)
    tmpl = torch.randn(b, n, dims["template"], generator=g, dtype=dtype)
    anchors = model.positions.to(dtype)  # (n, 3): patch centres scattered around half-radius anchors
    pts = [anchors * 0.5 + 0.02 * torch.randn(b, n, 3, generator=g, dtype=dtype) for _ in range(2)]
    return x, t, cond, tmpl, pts


def perturbed(layout, cfg=TINY, seed=1, std=0.2) -> GraspDiT:
    """A model whose zero-initialised parts are made non-zero (as after some training)."""
    model = GraspDiT(layout, cfg)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(std * torch.randn(p.shape, generator=g))
    return model.eval()


# -- layout helpers --------------------------------------------------------------------------------------


def test_group_helpers_follow_the_layout():
    assert [g.name for g in template_groups(INTERMASH)] == ["hand.rotation", "hand.sh", "hand.mask"]
    assert generated_slices(INTERMASH) == {
        "hand.rotation": slice(0, 6),
        "hand.sh": slice(6, 15),
        "hand.mask": slice(15, 22),
        "contact.sh": slice(22, 26),
    }
    assert template_slices(BPS) == {"hand.bps": slice(0, 3)}
    tokens = torch.arange(2 * 128 * 48, dtype=torch.float32).reshape(2, 128, 48)
    x = gather_groups(tokens, generated_groups(INTERMASH))  # (2, 128, 26)
    cond = gather_groups(tokens, condition_groups(INTERMASH))  # (2, 128, 22)
    assert torch.equal(x, tokens[..., :26]) and torch.equal(cond, tokens[..., 26:])
    assert torch.equal(join_tokens(x, cond, INTERMASH), tokens)


# -- construction ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", [INTERMASH, BPS], ids=["intermash", "bps"])
def test_output_shape_and_exact_zero_at_init(layout):
    model = GraspDiT(layout, TINY)
    x, t, cond, tmpl, pts = inputs(model, 3)
    out = model.forward_full(x, t, cond, tmpl, pts)
    dg = sum(g.size for g in generated_groups(layout))
    assert out.shape == (3, layout.n_tokens, dg)
    assert torch.equal(out, torch.zeros_like(out))  # zero output layer (adaLN-Zero)
    assert model.dims == {
        "generated": dg,
        "condition": sum(g.size for g in condition_groups(layout)),
        "template": sum(g.size for g in template_groups(layout)),
    }


def test_one_input_and_output_linear_per_group():
    model = GraspDiT(INTERMASH, TINY)
    assert [p.in_features for p in model.x_embed.proj] == [6, 9, 7, 4]
    assert [p.in_features for p in model.cond_embed.proj] == [6, 9, 7]
    assert [p.in_features for p in model.tmpl_embed.proj] == [6, 9, 7]
    assert [p.out_features for p in model.final_layer.proj] == [6, 9, 7, 4]


def test_dict_layout_builds_the_same_model():
    as_dict = {**INTERMASH.to_json(), "positions": [list(p) for p in INTERMASH.positions]}
    a, b = GraspDiT(INTERMASH, TINY), GraspDiT(as_dict, TINY)
    assert a.layout == b.layout
    for (na, pa), (nb, pb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert na == nb and torch.equal(pa, pb)  # deterministic init (seed-0 generator)


def test_bad_configs_raise():
    with pytest.raises(ValueError, match=r"hidden = 128, heads = 4 give head_dim = 32"):
        GraspDiT(INTERMASH, DiTConfig(hidden=128, heads=4))
    GraspDiT(INTERMASH, DiTConfig(hidden=128, heads=4, rope=False, depth=1))  # fine without rope
    with pytest.raises(ValueError, match="'robot.'"):
        GraspDiT(INTERMASH, dataclasses.replace(TINY, template_prefix="robot."))
    for preset in PRESETS.values():
        assert (preset.hidden // preset.heads) % 6 == 0 and preset.hidden % preset.heads == 0


# -- conditioning ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", [INTERMASH, BPS], ids=["intermash", "bps"])
def test_output_depends_on_condition_template_and_t(layout):
    model = perturbed(layout)
    x, t, cond, tmpl, pts = inputs(model, 2)
    with torch.no_grad():
        base = model.forward_full(x, t, cond, tmpl, pts)
        assert torch.equal(base, model.forward_full(x, t, cond, tmpl, pts))
        assert base.abs().mean().item() > 1e-2
        for changed in (
            model.forward_full(x, t, cond + 0.5, tmpl, pts),
            model.forward_full(x, t, cond, tmpl + 0.5, pts),
            model.forward_full(x, t + 100, cond, tmpl, pts),
        ):
            assert (changed - base).abs().max().item() > 1e-3


def test_encode_then_forward_equals_forward_full():
    model = perturbed(INTERMASH)
    x, t, cond, tmpl, pts = inputs(model, 2)
    with torch.no_grad():
        ctx = model.encode_condition(cond, tmpl, pts)
        assert torch.equal(model(x, t, ctx), model.forward_full(x, t, cond, tmpl, pts))


def test_context_broadcasts_to_samples_per_condition():
    """A context of 2 conditions serves 6 samples: sample i * 3 + s uses condition i (float64: exact)."""
    model = perturbed(INTERMASH).double()
    x, t, cond, tmpl, pts = inputs(model, 6, dtype=torch.float64)
    with torch.no_grad():
        ctx = model.encode_condition(cond[:2], tmpl[:2], [p[:2] for p in pts])
        out = model(x, t, ctx)
        rep = model.forward_full(
            x, t, cond[:2].repeat_interleave(3, 0), tmpl[:2].repeat_interleave(3, 0),
            [p[:2].repeat_interleave(3, 0) for p in pts],
        )  # fmt: skip
        torch.testing.assert_close(out, rep, rtol=1e-12, atol=1e-12)
        one = model.encode_condition(cond[:1], tmpl[:1], [p[:1] for p in pts])  # batch 1 -> 4 samples
        full = model.forward_full(x[:4], t[:4], cond[:1].expand(4, -1, -1), tmpl[:1], [p[:1] for p in pts])
        torch.testing.assert_close(model(x[:4], t[:4], one), full, rtol=1e-12, atol=1e-12)
        with pytest.raises(ValueError, match="batch 2 to 5"):
            model(x[:5], t[:5], ctx)


# -- rotary embeddings -----------------------------------------------------------------------------------


def test_rope_rotates_pairs_by_the_stated_angles():
    pos = torch.tensor([[0.1, -0.04, 0.02]], dtype=torch.float64)  # (1, 3) metres
    cos, sin = rope_tables(pos, 12, scale=50.0, base=100.0)  # 2 pairs per axis, freqs 1 and 0.1
    expected = torch.tensor([5.0, 0.5, -2.0, -0.2, 1.0, 0.1], dtype=torch.float64)
    torch.testing.assert_close(torch.atan2(sin, cos)[0], torch.atan2(expected.sin(), expected.cos()))
    e0 = torch.zeros(1, 12, dtype=torch.float64)
    e0[0, 0] = 1.0
    out = apply_rope(e0, cos, sin)
    assert out[0, 0].item() == pytest.approx(math.cos(5.0)) and out[0, 1].item() == pytest.approx(
        math.sin(5.0)
    )
    # the real (half / bfloat16) branch agrees with the complex one
    x = torch.randn(2, 1, 12, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    ref = apply_rope(x, cos, sin)
    low = apply_rope(x.to(torch.bfloat16), cos.to(torch.bfloat16), sin.to(torch.bfloat16))
    torch.testing.assert_close(low.double(), ref, rtol=0, atol=5e-2)


def test_rope_preserves_norms_and_scores_depend_on_relative_position():
    g = torch.Generator().manual_seed(0)
    p = 0.2 * torch.randn(5, 3, generator=g, dtype=torch.float64)
    p2 = 0.2 * torch.randn(7, 3, generator=g, dtype=torch.float64)
    d = torch.tensor([0.13, -0.4, 0.27], dtype=torch.float64)
    q = torch.randn(2, 5, 36, generator=g, dtype=torch.float64)
    k = torch.randn(2, 7, 36, generator=g, dtype=torch.float64)

    def scores(pq, pk):
        rq, rk = (
            apply_rope(q, *rope_tables(pq, 36, 50.0, 100.0)),
            apply_rope(k, *rope_tables(pk, 36, 50.0, 100.0)),
        )
        return rq @ rk.transpose(-1, -2), rq

    s0, rq = scores(p, p2)
    s1, _ = scores(p + d, p2 + d)
    torch.testing.assert_close(rq.norm(dim=-1), q.norm(dim=-1), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(s1, s0, rtol=1e-10, atol=1e-10)
    assert (s0 - q @ k.transpose(-1, -2)).abs().max().item() > 1.0  # positions do matter


# -- neighbourhood-enhanced attention --------------------------------------------------------------------


def test_neighbour_bias_on_a_ring_is_tridiagonal_circulant():
    n = 12
    ang = torch.arange(n, dtype=torch.float64) * 2 * math.pi / n
    ring = torch.stack([ang.cos(), ang.sin(), torch.zeros(n, dtype=torch.float64)], -1)[None]  # (1, n, 3)
    a = neighbour_bias([ring], k=2)  # (1, 1, n, n)
    eye = torch.eye(n, dtype=torch.float64)
    expected = eye + eye.roll(1, 0) + eye.roll(-1, 0)
    assert a.shape == (1, 1, n, n) and torch.equal(a[0, 0], expected)
    assert torch.equal(a.sum(-1), torch.full((1, 1, n), 3.0, dtype=torch.float64))


def test_neighbour_bias_matches_brute_force():
    g = torch.Generator().manual_seed(2)
    pts = [torch.randn(3, 40, 3, generator=g) for _ in range(2)]
    a = neighbour_bias(pts, k=5)  # (3, 2, 40, 40)
    for gi, p in enumerate(pts):
        for b in range(3):
            d = np.linalg.norm(p[b].numpy()[:, None] - p[b].numpy()[None], axis=-1)
            np.fill_diagonal(d, np.inf)
            knn = np.zeros((40, 40))
            for i in range(40):
                knn[i, np.argsort(d[i])[:5]] = 1
            expected = np.maximum(np.maximum(knn, knn.T), np.eye(40))
            np.testing.assert_array_equal(a[b, gi].numpy(), expected)
    assert torch.equal(a, a.transpose(-1, -2))
    assert bool((a.sum(-1) >= 6).all())  # k + 1 at least (self included)


def test_nea_bias_values_and_gradient():
    model = perturbed(INTERMASH)
    x, t, cond, tmpl, pts = inputs(model, 2)
    ctx = model.encode_condition(cond, tmpl, pts)
    adj = neighbour_bias(pts, model.cfg.nea_k)  # (2, 2, n, n)
    w = model.nea_self.detach()  # (H, G)
    expected = (w[None, :, :, None, None] * adj[:, None]).sum(2)  # (2, H, n, n)
    torch.testing.assert_close(ctx.self_bias.detach(), expected)
    wc = model.nea_cross.detach()
    cross = (wc[None, :, :, None, None] * adj[:, None]).sum(2)
    torch.testing.assert_close(ctx.cross_bias.detach(), torch.cat([cross, cross], -1))
    model(x, t, ctx).pow(2).sum().backward()
    assert model.nea_self.grad.abs().min().item() > 0 and model.nea_cross.grad.abs().min().item() > 0


def test_nea_changes_the_output_and_off_builds_nothing():
    model = perturbed(INTERMASH)
    x, t, cond, tmpl, pts = inputs(model, 2)
    shuffled = [p[:, torch.randperm(128, generator=torch.Generator().manual_seed(0))] for p in pts]
    with torch.no_grad():
        a = model.forward_full(x, t, cond, tmpl, pts)
        b = model.forward_full(x, t, cond, tmpl, shuffled)
    assert (a - b).abs().max().item() > 1e-3
    with pytest.raises(ValueError, match="nea_points"):
        model.encode_condition(cond, tmpl)

    off = GraspDiT(INTERMASH, dataclasses.replace(TINY, nea=False))
    assert not [name for name, _ in off.named_parameters() if "nea" in name]
    ctx = off.encode_condition(cond, tmpl)
    assert ctx.self_bias is None and ctx.cross_bias is None
    n_on = sum(p.numel() for p in GraspDiT(INTERMASH, TINY).parameters())
    assert n_on - sum(p.numel() for p in off.parameters()) == 2 * TINY.heads * TINY.nea_graphs

    const = GraspDiT(INTERMASH, dataclasses.replace(TINY, nea_form="constant", nea_init=0.5, nea_cross=False))
    assert not [name for name, _ in const.named_parameters() if "nea" in name]
    ctx = const.encode_condition(cond, tmpl, pts)
    expected = 0.5 * neighbour_bias(pts, TINY.nea_k).sum(1, keepdim=True).expand(-1, TINY.heads, -1, -1)
    torch.testing.assert_close(ctx.self_bias, expected)
    assert ctx.cross_bias is None


# -- training --------------------------------------------------------------------------------------------


def test_tiny_preset_overfits_eight_pairs():
    """200 Adam steps on 8 fixed (x_t, t, cond) -> eps pairs cut the MSE by more than 10x.

    x_t = sqrt(a) x0 + sqrt(1 - a) eps with x0 a fixed function of the condition, as in training. 16 tokens
    keep it to a few seconds (the cost here is per-op overhead, not arithmetic).
    """
    model = GraspDiT(make_layout([("hand.bps", 3, "generated"), ("object.bps", 3, "condition")], 16), TINY)
    x, _, cond, tmpl, pts = inputs(model, 8, seed=3)
    g = torch.Generator().manual_seed(4)
    t = torch.randint(0, 1000, (8,), generator=g)
    a = torch.cos(t / 1000 * math.pi / 2)[:, None, None] ** 2  # (8, 1, 1)
    eps = torch.randn(x.shape, generator=g)
    x0 = torch.tanh(cond[..., :3])
    xt = a.sqrt() * x0 + (1 - a).sqrt() * eps
    opt = torch.optim.Adam(model.parameters(), lr=3e-3, fused=True)
    model.train()
    losses = []
    for _ in range(200):
        loss = (model.forward_full(xt, t, cond, tmpl, pts) - eps).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[0] == pytest.approx(eps.pow(2).mean().item(), rel=1e-6)  # zero output at init
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])
