"""The grasp denoiser: a DiT over anchor tokens, conditioned on object and template-hand tokens.

The network knows nothing about diffusion: ``forward(x, t, context)`` maps noisy generated features, a
timestep and an encoded condition to a tensor of the same shape as ``x`` (the caller trains it to predict
epsilon). Schedules, losses and samplers live in :mod:`intermash_dit.diffusion`.

Shapes: ``B`` samples, ``B_c`` conditions (``B = B_c * S``), ``n`` tokens (anchors), ``D`` hidden size,
``H`` heads, ``h_d = D / H`` head size, ``G`` neighbourhood graphs, ``Dg`` / ``Dc`` / ``Dt`` the summed
sizes of the generated / condition / template feature groups.

Sources: adaLN-Zero blocks, timestep embedding and initialisation follow DiT
(https://github.com/facebookresearch/DiT/blob/main/models.py, itself citing GLIDE and MAE); rotary
embeddings follow RoFormer (https://arxiv.org/abs/2104.09864), split over x, y, z for 3-D positions.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from intermash_core.interfaces.representation import FeatureGroup, TokenLayout

__all__ = [
    "DiTConfig",
    "PRESETS",
    "Context",
    "GraspDiT",
    "as_layout",
    "generated_groups",
    "condition_groups",
    "template_groups",
    "packed_slices",
    "generated_slices",
    "condition_slices",
    "template_slices",
    "gather_groups",
    "join_tokens",
    "rope_tables",
    "apply_rope",
    "neighbour_bias",
    "timestep_embedding",
]


# ----------------------------------------------------------------------------------------------------------
# Config
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class DiTConfig:
    """Hyper-parameters of :class:`GraspDiT` (the defaults are the ``"cpu"`` preset).

    Attributes
    ----------
    hidden : int
        Token width ``D``. With ``rope`` on, ``hidden / heads`` must be divisible by 6 (3 axes x pairs).
    depth : int
        Number of DiT blocks.
    heads : int
        Attention heads ``H``.
    mlp_ratio : float
        MLP width / ``hidden``.
    cond_layers : int
        Pre-norm transformer encoder layers over the ``2 n`` condition tokens before cross-attention
        (RoPE, no neighbourhood bias). 0 uses the embedded tokens directly.
    dropout : float
        Attention and MLP dropout, training only. Dropout draws from torch's global RNG (as every
        ``nn.Dropout`` does); the default 0.0 makes the network deterministic.
    rope : bool
        3-D rotary position embeddings on queries and keys (self- and cross-attention, condition encoder).
    rope_scale : float
        Multiplies positions in metres before the rotary angles: 50 maps the 0.2 m anchor sphere to
        coordinates in [-10, 10] and the ~6 cm anchor spacing to ~3 units.
    rope_base : float
        Frequency base: axis frequencies are ``rope_base ** (-k / f)``, ``k = 0..f-1``, ``f = h_d / 6``.
        With ``rope_scale = 50`` and ``h_d = 36`` the wavelengths run from 2 pi / 50 = 0.13 m (about two
        anchor spacings, so neighbours are told apart) to ~5.8 m (nearly linear across the 0.4 m
        sphere, so the coarse direction is unambiguous). 10000 (the text default) would waste most
        pairs on wavelengths of tens of metres.
    learned_token_embedding : bool
        A learned per-anchor embedding ``(n, D)`` added to the noisy tokens and to both halves of the
        condition tokens (anchor ``i`` shares one embedding across the three streams).
    nea : bool
        Neighbourhood-Enhanced Attention: additive attention-logit bias from kNN graphs of point sets.
    nea_k : int
        Neighbours per point in the kNN graphs.
    nea_form : {"learned", "constant"}
        ``"learned"``: one learnable scalar per (head, graph), initialised at ``nea_init``, times the 0/1
        adjacency; ``"constant"``: the fixed value ``nea_init`` (no parameters).
    nea_init : float
        Initial (or constant) bias weight, in logit units.
    nea_graphs : int
        Number of point sets passed as ``nea_points`` (2: template-hand and object patch centres).
    nea_cross : bool
        Also bias cross-attention (query anchor ``i``, key token ``j`` of anchor ``j mod n``).
    template_prefix : str
        Template groups = generated groups whose name starts with this prefix.
    null_object : bool
        Learn a "no object" condition (one (n, D) embedding that replaces the object tokens), so that
        :meth:`GraspDiT.encode_condition` can drop the object (``drop_object``): what classifier-free
        guidance on the object needs (train with condition dropout, sample with a guidance weight).
    self_condition : bool
        A second input, an estimate of the clean features (B, n, Dg) (``forward(..., x_self=...)``), embedded by its
        own per-group Linears (zero-initialised) and added to the tokens: the previous step's estimate when
        sampling (self-conditioning, Chen et al. 2022, https://arxiv.org/abs/2208.04202).
    anchor_condition : bool
        Also add, to the input of generated token ``i``, a linear map of the encoded object and template
        tokens of the same anchor ``i`` (zero-initialised, so the model starts as without it). Anchor ``i``'s
        hand patch, object patch and template patch are all seen from the same anchor point.
    """

    hidden: int = 96
    depth: int = 4
    heads: int = 4
    mlp_ratio: float = 2.0
    cond_layers: int = 1
    dropout: float = 0.0
    rope: bool = True
    rope_scale: float = 50.0
    rope_base: float = 100.0
    learned_token_embedding: bool = True
    nea: bool = True
    nea_k: int = 8
    nea_form: Literal["learned", "constant"] = "learned"
    nea_init: float = 1.0
    nea_graphs: int = 2
    nea_cross: bool = False
    template_prefix: str = "hand."
    null_object: bool = False
    anchor_condition: bool = False
    self_condition: bool = False


PRESETS: dict[str, DiTConfig] = {
    # tests and smoke runs: seconds on a CPU; head size 24 = 3 axes x 4 rotary pairs
    "tiny": DiTConfig(hidden=48, depth=2, heads=2, mlp_ratio=2.0, cond_layers=1, nea_cross=False),
    # the 2-core CPU budget (docs/generator.md: trains in < 1 h, DDIM sample + IK <= 0.25 s per grasp at
    # batch 64): head size 24; NEA on self-attention only (on cross-attention it doubles a CPU forward pass)
    "cpu": DiTConfig(hidden=96, depth=4, heads=4, mlp_ratio=2.0, nea_cross=False),
    # GPU runs: DiT-S width (384) at 8 blocks; 8 heads of 48 (DiT-S's 6 x 64 is not divisible by 6)
    "base": DiTConfig(hidden=384, depth=8, heads=8),
}


# ----------------------------------------------------------------------------------------------------------
# Layout helpers: feature groups <-> packed tensors
# ----------------------------------------------------------------------------------------------------------


def as_layout(layout: TokenLayout | Mapping[str, Any]) -> TokenLayout:
    """A :class:`TokenLayout` from itself or from its ``to_json()`` dict (:meth:`TokenLayout.from_json`, which
    checks the keys, the groups' fields and ``dim``; a ``DataFormatError`` otherwise)."""
    if isinstance(layout, TokenLayout):
        return layout
    if not isinstance(layout, Mapping):
        raise ValueError(f"layout must be a TokenLayout or a mapping, got {type(layout).__name__}")
    return TokenLayout.from_json(layout)


def generated_groups(layout: TokenLayout) -> tuple[FeatureGroup, ...]:
    """Groups with role ``"generated"``, in layout order."""
    return layout.by_role("generated")


def condition_groups(layout: TokenLayout) -> tuple[FeatureGroup, ...]:
    """Groups with role ``"condition"``, in layout order (the object's tokens)."""
    return layout.by_role("condition")


def template_groups(layout: TokenLayout, prefix: str = "hand.") -> tuple[FeatureGroup, ...]:
    """Generated groups whose name starts with ``prefix``, in layout order (:meth:`TokenLayout.template_groups`)."""
    return layout.template_groups(prefix)


def packed_slices(groups: Sequence[FeatureGroup]) -> dict[str, slice]:
    """Slices of each group in the packed vector that concatenates ``groups`` in order."""
    out, start = {}, 0
    for g in groups:
        out[g.name] = slice(start, start + g.size)
        start += g.size
    return out


def generated_slices(layout: TokenLayout) -> dict[str, slice]:
    """Slices of the generated groups in ``x`` (B, n, Dg)."""
    return packed_slices(generated_groups(layout))


def condition_slices(layout: TokenLayout) -> dict[str, slice]:
    """Slices of the condition groups in ``cond`` (B, n, Dc)."""
    return packed_slices(condition_groups(layout))


def template_slices(layout: TokenLayout, prefix: str = "hand.") -> dict[str, slice]:
    """Slices of the template groups in ``template`` (B, n, Dt)."""
    return packed_slices(template_groups(layout, prefix))


def gather_groups(tokens: torch.Tensor, groups: Sequence[FeatureGroup]) -> torch.Tensor:
    """(..., D) full token features -> (..., sum of group sizes) packed in the order of ``groups``.

    E.g. ``gather_groups(tokens, generated_groups(layout))`` is the generator's ``x`` and
    ``gather_groups(template_tokens, template_groups(layout))`` its ``template``.
    """
    return torch.cat([tokens[..., g.slice] for g in groups], dim=-1)


def join_tokens(x: torch.Tensor, cond: torch.Tensor, layout: TokenLayout) -> torch.Tensor:
    """Packed generated (..., Dg) and condition (..., Dc) features -> (..., D) tokens in layout positions.

    Feature columns belonging to no generated or condition group are zero.
    """
    lay = as_layout(layout)
    out = x.new_zeros(*x.shape[:-1], lay.dim)  # (..., D)
    for packed, groups in ((x, generated_groups(lay)), (cond, condition_groups(lay))):
        for g, sl in zip(groups, packed_slices(groups).values()):
            out[..., g.slice] = packed[..., sl]
    return out


# ----------------------------------------------------------------------------------------------------------
# Rotary position embedding (3-D) and neighbourhood graphs
# ----------------------------------------------------------------------------------------------------------


def rope_tables(
    positions: torch.Tensor, head_dim: int, scale: float, base: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cosines and sines of 3-D rotary angles.

    Rotary pair ``m`` is feature pair ``(2m, 2m + 1)`` of a head; pairs ``[0, f)`` rotate with x,
    ``[f, 2f)`` with y and ``[2f, 3f)`` with z, ``f = head_dim / 6``. The angle of pair ``(axis, k)`` at
    position ``p`` is ``p[axis] * scale * base ** (-k / f)``.

    Parameters
    ----------
    positions : Tensor
        (..., L, 3) positions in metres.
    head_dim : int
        Head size; must be divisible by 6.

    Returns
    -------
    cos, sin : Tensor
        (..., L, head_dim / 2) each, on ``positions``' device and dtype.
    """
    if head_dim % 6:
        raise ValueError(f"rotary head_dim must be divisible by 6 (3 axes x pairs), got {head_dim}")
    f = head_dim // 6
    k = torch.arange(f, device=positions.device, dtype=positions.dtype)
    freq = base ** (-k / f)  # (f,)
    angles = positions[..., :, :, None] * scale * freq  # (..., L, 3, f)
    angles = angles.flatten(-2)  # (..., L, 3 f) = (..., L, head_dim / 2)
    return angles.cos(), angles.sin()


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotate feature pairs of (..., L, h_d) ``x`` by the angles of ``cos``/``sin`` (broadcastable (..., L, h_d/2)).

    Returns (..., L, h_d). Each pair is a 2-D rotation, so norms are preserved and
    ``rope(q, p) . rope(k, p') = q . R(p' - p) k`` depends on positions only through ``p' - p``.
    float32/float64 inputs use one complex multiplication (about 5x faster on CPU than the real form);
    other dtypes (half, bfloat16) the real form.
    """
    if x.dtype in _COMPLEX_OK:
        return _rotate_complex(x, torch.complex(cos.to(x.dtype), sin.to(x.dtype)))
    x0, x1 = x.unflatten(-1, (-1, 2)).unbind(-1)  # (..., L, h_d/2) each
    out = torch.stack((x0 * cos - x1 * sin, x0 * sin + x1 * cos), dim=-1)  # (..., L, h_d/2, 2)
    return out.flatten(-2)  # (..., L, h_d)


_COMPLEX_OK = (torch.float32, torch.float64)


def _rotate_complex(x: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
    """(..., L, h_d) real ``x`` times (..., L, h_d/2) unit complex ``rot``, pair-wise -> (..., L, h_d)."""
    return torch.view_as_real(torch.view_as_complex(x.unflatten(-1, (-1, 2))) * rot).flatten(-2)


@torch.no_grad()
def neighbour_bias(points_list: Sequence[torch.Tensor], k: int) -> torch.Tensor:
    """0/1 k-nearest-neighbour adjacency of each point set, symmetrised, self included.

    ``A[b, g, i, j] = 1`` if ``j`` is among the ``k`` nearest other points of ``i``, or ``i`` among those of
    ``j``, or ``i == j`` (a closed neighbourhood: a token's own logit gets the same boost as its
    neighbours'). Every row therefore has at least ``k + 1`` ones. Distances are exact (no matmul
    expansion) so near-ties resolve reproducibly; exact ties go to the lower index as ``topk`` picks.

    Parameters
    ----------
    points_list : sequence of Tensor
        ``G`` point sets, each (B, n, 3), e.g. template-hand and object patch centres per anchor.
    k : int
        Neighbours per point, ``1 <= k < n``.

    Returns
    -------
    Tensor
        (B, G, n, n) adjacency in the points' dtype, on their device.
    """
    if len(points_list) == 0:
        raise ValueError("neighbour_bias needs at least one point set, got an empty list")
    shape = points_list[0].shape
    mats = []
    for g, p in enumerate(points_list):
        if p.ndim != 3 or p.shape[-1] != 3 or p.shape != shape:
            raise ValueError(f"point set {g} has shape {tuple(p.shape)}; expected (B, n, 3) = {tuple(shape)}")
        n = p.shape[1]
        if not 1 <= k < n:
            raise ValueError(f"nea_k = {k} must be in [1, n) with n = {n} points")
        d = torch.cdist(p, p, compute_mode="donot_use_mm_for_euclid_dist")  # (B, n, n)
        eye = torch.eye(n, device=p.device, dtype=torch.bool)  # (n, n)
        d = d.masked_fill(eye, float("inf"))
        idx = d.topk(k, dim=-1, largest=False).indices  # (B, n, k)
        a = torch.zeros_like(d).scatter_(-1, idx, 1.0)  # (B, n, n)
        a = torch.maximum(a, a.transpose(-1, -2)).masked_fill(eye, 1.0)  # (B, n, n)
        mats.append(a)
    return torch.stack(mats, dim=1)  # (B, G, n, n)


# ----------------------------------------------------------------------------------------------------------
# Embedding layers
# ----------------------------------------------------------------------------------------------------------


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(B,) integer or float timesteps -> (B, dim) sinusoidal features (GLIDE / DiT), in float32 or t's float dtype."""
    dtype = t.dtype if t.is_floating_point() else torch.float32
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, device=t.device, dtype=dtype) / half
    )  # (dim/2,)
    args = t.to(dtype)[:, None] * freqs[None]  # (B, dim/2)
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)  # (B, 2 (dim/2))
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)  # (B, dim)
    return emb


class TimestepEmbedder(nn.Module):
    """Sinusoidal timestep features -> MLP -> (B, D)."""

    def __init__(self, hidden: int, frequency_dim: int = 256):
        super().__init__()
        self.frequency_dim = frequency_dim
        self.mlp = nn.Sequential(nn.Linear(frequency_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        dtype = self.mlp[0].weight.dtype
        return self.mlp(timestep_embedding(t, self.frequency_dim).to(dtype))  # (B, D)


class GroupEmbedding(nn.Module):
    """Packed features (B, n, sum sizes) -> (B, n, D): one ``nn.Linear`` per feature group, summed.

    The sum of per-group Linears is one Linear over the packed input whose weight concatenates theirs, so
    it runs as a single matmul.
    """

    def __init__(self, groups: Sequence[FeatureGroup], hidden: int):
        super().__init__()
        self.dim = sum(g.size for g in groups)
        self.proj = nn.ModuleList(nn.Linear(g.size, hidden) for g in groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if len(self.proj) == 1:
            return self.proj[0](x)  # (B, n, D)
        weight = torch.cat([p.weight for p in self.proj], dim=1)  # (D, sum sizes)
        bias = torch.stack([p.bias for p in self.proj]).sum(0)  # (D,)
        return F.linear(x, weight, bias)  # (B, n, D)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """(B, L, D) tokens, (B, D) shift and scale -> (B, L, D) ``x * (1 + scale) + shift``."""
    return torch.addcmul(shift[:, None], x, 1 + scale[:, None])


class Mlp(nn.Sequential):
    """Linear -> GELU(tanh) -> dropout -> Linear."""

    def __init__(self, hidden: int, ratio: float, dropout: float):
        inner = int(hidden * ratio)
        super().__init__(
            nn.Linear(hidden, inner),
            nn.GELU(approximate="tanh"),
            nn.Dropout(dropout),
            nn.Linear(inner, hidden),
        )


# ----------------------------------------------------------------------------------------------------------
# Attention
# ----------------------------------------------------------------------------------------------------------


#: rotary tables (cos, sin, cos + i sin or None), each (L, h_d/2), or None for no rotary embedding
Rope = tuple[torch.Tensor, torch.Tensor, torch.Tensor | None] | None


def attention(q, k, v, bias: torch.Tensor | None, dropout_p: float = 0.0) -> torch.Tensor:
    """Scaled dot-product attention (B, H, Lq, h_d) x (B, H, Lk, h_d) -> (B, H, Lq, h_d), with an optional
    additive logit bias (B or 1, H, Lq, Lk).

    ``F.scaled_dot_product_attention`` with the bias as its float ``attn_mask`` (gradients flow to the bias).
    ``python bench/attention.py`` (2 CPU cores, torch 2.13, batch 64, 4 heads of 24, one bias per sample as
    :class:`Context` holds it): forward 1.3-1.5x faster than forming the logits explicitly for self-attention
    (128 x 128) and 3.5-5x for cross-attention (128 x 256); forward + backward of self-attention within 15 %
    either way, of cross-attention 1.3-1.6x faster.
    """
    return F.scaled_dot_product_attention(q, k, v, attn_mask=bias, dropout_p=dropout_p)


def _heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(B, L, D) -> (B, H, L, h_d)."""
    return x.unflatten(-1, (heads, -1)).transpose(1, 2)


def _rope(x: torch.Tensor, tables: Rope) -> torch.Tensor:
    """(B, H, L, h_d) -> (B, H, L, h_d) rotated by prepared tables (the complex one when it fits x)."""
    if tables is None:
        return x
    cos, sin, rot = tables
    if rot is not None and rot.real.dtype == x.dtype:
        return _rotate_complex(x, rot)
    return apply_rope(x, cos, sin)


class SelfAttention(nn.Module):
    """Multi-head self-attention with optional RoPE and an optional additive logit bias."""

    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.qkv = nn.Linear(hidden, 3 * hidden)
        self.out = nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor, rope: Rope = None, bias: torch.Tensor | None = None) -> torch.Tensor:
        """(B, L, D) tokens, rope tables (L, h_d/2), bias (B, H, L, L) -> (B, L, D)."""
        q, k, v = (_heads(y, self.heads) for y in self.qkv(x).chunk(3, dim=-1))  # (B, H, L, h_d) each
        q, k = _rope(q, rope), _rope(k, rope)
        y = attention(q, k, v, bias, self.dropout if self.training else 0.0)  # (B, H, L, h_d)
        return self.out(y.transpose(1, 2).flatten(-2))  # (B, L, D)


class CrossAttention(nn.Module):
    """Multi-head cross-attention; keys and values are projected once per condition (:meth:`project_kv`)."""

    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(hidden, hidden)
        self.kv = nn.Linear(hidden, 2 * hidden)
        self.out = nn.Linear(hidden, hidden)

    def project_kv(self, context: torch.Tensor, rope: Rope = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(B_c, M, D) condition tokens, rope tables (M, h_d/2) -> keys, values (B_c, H, M, h_d) each."""
        k, v = (_heads(y, self.heads) for y in self.kv(context).chunk(2, dim=-1))  # (B_c, H, M, h_d)
        return _rope(k, rope), v

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        v: torch.Tensor,
        rope: Rope = None,
        bias: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B, L, D) queries, keys/values (B, H, M, h_d), rope (L, h_d/2), bias (B, H, L, M) -> (B, L, D)."""
        q = _rope(_heads(self.q(x), self.heads), rope)  # (B, H, L, h_d)
        y = attention(q, k, v, bias, self.dropout if self.training else 0.0)  # (B, H, L, h_d)
        return self.out(y.transpose(1, 2).flatten(-2))  # (B, L, D)


# ----------------------------------------------------------------------------------------------------------
# Core blocks
# ----------------------------------------------------------------------------------------------------------


class ConditionEncoderLayer(nn.Module):
    """Pre-norm transformer layer over the condition tokens (RoPE, no bias, no modulation)."""

    def __init__(self, cfg: DiTConfig):
        super().__init__()
        self.norm1 = nn.LayerNorm(cfg.hidden)
        self.attn = SelfAttention(cfg.hidden, cfg.heads, cfg.dropout)
        self.norm2 = nn.LayerNorm(cfg.hidden)
        self.mlp = Mlp(cfg.hidden, cfg.mlp_ratio, cfg.dropout)

    def forward(self, x: torch.Tensor, rope: Rope) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), rope)  # (B_c, 2n, D)
        return x + self.mlp(self.norm2(x))  # (B_c, 2n, D)


class DiTBlock(nn.Module):
    """adaLN-Zero block: modulated self-attention, modulated cross-attention, modulated MLP, each gated."""

    def __init__(self, cfg: DiTConfig):
        super().__init__()
        d = cfg.hidden
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.attn = SelfAttention(d, cfg.heads, cfg.dropout)
        self.norm2 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.cross = CrossAttention(d, cfg.heads, cfg.dropout)
        self.norm3 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.mlp = Mlp(d, cfg.mlp_ratio, cfg.dropout)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 9 * d))

    def forward(
        self,
        x: torch.Tensor,
        c: torch.Tensor,
        kv: tuple[torch.Tensor, torch.Tensor],
        rope_q: Rope,
        self_bias: torch.Tensor | None,
        cross_bias: torch.Tensor | None,
    ) -> torch.Tensor:
        """(B, n, D) tokens, (B, D) conditioning vector, keys/values (B, H, 2n, h_d) -> (B, n, D)."""
        mods = self.adaLN_modulation(c).chunk(9, dim=-1)  # 9 x (B, D)
        sh_sa, sc_sa, g_sa, sh_ca, sc_ca, g_ca, sh_mlp, sc_mlp, g_mlp = mods
        h = self.attn(modulate(self.norm1(x), sh_sa, sc_sa), rope_q, self_bias)  # (B, n, D)
        x = torch.addcmul(x, g_sa[:, None], h)  # x + gate * h
        h = self.cross(modulate(self.norm2(x), sh_ca, sc_ca), *kv, rope_q, cross_bias)  # (B, n, D)
        x = torch.addcmul(x, g_ca[:, None], h)
        h = self.mlp(modulate(self.norm3(x), sh_mlp, sc_mlp))  # (B, n, D)
        return torch.addcmul(x, g_mlp[:, None], h)  # (B, n, D)


class FinalLayer(nn.Module):
    """adaLN-modulated LayerNorm, then one output ``nn.Linear`` per generated group, concatenated."""

    def __init__(self, hidden: int, groups: Sequence[FeatureGroup]):
        super().__init__()
        self.norm = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 2 * hidden))
        self.proj = nn.ModuleList(nn.Linear(hidden, g.size) for g in groups)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)  # (B, D) each
        x = modulate(self.norm(x), shift, scale)  # (B, n, D)
        if len(self.proj) == 1:
            return self.proj[0](x)  # (B, n, Dg)
        weight = torch.cat([p.weight for p in self.proj], dim=0)  # (Dg, D): the per-group Linears, stacked
        bias = torch.cat([p.bias for p in self.proj])  # (Dg,)
        return F.linear(x, weight, bias)  # (B, n, Dg)


# ----------------------------------------------------------------------------------------------------------
# Core DiT model
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Context:
    """An encoded condition, computed once per condition and reused at every denoising step.

    Attributes
    ----------
    tokens : Tensor
        (B_c, 2n, D) encoded condition tokens: object tokens ``[0, n)``, template-hand tokens ``[n, 2n)``.
    keys, values : tuple of Tensor
        Per DiT block, (B_c, H, 2n, h_d) cross-attention keys (rotary applied) and values.
    pooled : Tensor
        (B_c, D) projected mean of ``tokens``, added to the timestep embedding for adaLN.
    self_bias : Tensor or None
        (B_c, H, n, n) NEA bias of self-attention logits (None: no bias).
    cross_bias : Tensor or None
        (B_c, H, n, 2n) NEA bias of cross-attention logits (None: no bias).
    anchor : Tensor or None
        (B_c, n, D) per-anchor condition added to the generated tokens' input (``anchor_condition``).
    """

    tokens: torch.Tensor
    keys: tuple[torch.Tensor, ...]
    values: tuple[torch.Tensor, ...]
    pooled: torch.Tensor
    self_bias: torch.Tensor | None = None
    cross_bias: torch.Tensor | None = None
    anchor: torch.Tensor | None = None

    @staticmethod
    def cat(contexts: Sequence[Context]) -> Context:
        """Contexts of one model stacked along the batch: (sum of B_c, ...) in every field."""

        def join(ys):
            return None if ys[0] is None else torch.cat(ys, dim=0)

        first = contexts[0]
        return Context(
            torch.cat([c.tokens for c in contexts]),
            tuple(torch.cat(ks) for ks in zip(*(c.keys for c in contexts))),
            tuple(torch.cat(vs) for vs in zip(*(c.values for c in contexts))),
            torch.cat([c.pooled for c in contexts]),
            join([c.self_bias for c in contexts]) if first.self_bias is not None else None,
            join([c.cross_bias for c in contexts]) if first.cross_bias is not None else None,
            join([c.anchor for c in contexts]) if first.anchor is not None else None,
        )

    @property
    def batch_size(self) -> int:
        return self.tokens.shape[0]

    def expand(self, batch: int) -> Context:
        """This context for ``batch = B_c * S`` samples: row ``i * S + s`` is sample ``s`` of condition ``i``.

        Returns ``self`` when ``batch == B_c``; tensors are ``repeat_interleave``-d otherwise.
        """
        bc = self.batch_size
        if batch == bc:
            return self
        if batch % bc:
            raise ValueError(f"cannot broadcast a context of batch {bc} to {batch} samples (not a multiple)")
        s = batch // bc

        def rep(y: torch.Tensor | None) -> torch.Tensor | None:
            return None if y is None else y.repeat_interleave(s, dim=0)  # (B, ...)

        return Context(
            rep(self.tokens),
            tuple(rep(k) for k in self.keys),
            tuple(rep(v) for v in self.values),
            rep(self.pooled),
            rep(self.self_bias),
            rep(self.cross_bias),
            rep(self.anchor),
        )


class GraspDiT(nn.Module):
    """Conditional DiT denoiser over the ``n`` anchor tokens of a :class:`TokenLayout`.

    Inputs are packed per role in layout order (see :func:`generated_slices` and friends):
    ``x`` (B, n, Dg) noisy generated features, ``cond`` (B_c, n, Dc) object condition features,
    ``template`` (B_c, n, Dt) the template hand's features (generated groups named ``template_prefix*``).

    Parameters
    ----------
    layout : TokenLayout or mapping
        The representation's layout (or its ``to_json()`` dict plus ``positions``).
    cfg : DiTConfig, optional
        Hyper-parameters; the ``"cpu"`` preset by default.
    generator : torch.Generator, optional
        CPU generator for the random initialisation (:meth:`initialize_weights`); default: a fresh
        generator seeded with 0, so construction is deterministic and never touches the global RNG.
    """

    def __init__(
        self,
        layout: TokenLayout | Mapping[str, Any],
        cfg: DiTConfig | None = None,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.layout = lay = as_layout(layout)
        self.cfg = cfg = cfg or DiTConfig()
        d, h = cfg.hidden, cfg.heads
        if d % h:
            raise ValueError(f"hidden = {d} is not divisible by heads = {h}")
        self.head_dim = d // h
        if cfg.rope and self.head_dim % 6:
            raise ValueError(
                f"rope needs hidden / heads divisible by 6 (3 axes x rotary pairs); "
                f"hidden = {d}, heads = {h} give head_dim = {self.head_dim}"
            )
        if cfg.nea_form not in ("learned", "constant"):
            raise ValueError(f"nea_form must be 'learned' or 'constant', got {cfg.nea_form!r}")
        self.gen_groups = generated_groups(lay)
        self.cond_groups = condition_groups(lay)
        self.tmpl_groups = template_groups(lay, cfg.template_prefix)
        names = [g.name for g in lay.groups]
        if not self.gen_groups:
            raise ValueError(f"layout has no generated groups: {names}")
        if not self.cond_groups:
            raise ValueError(f"layout has no condition groups: {names}")
        if not self.tmpl_groups:
            raise ValueError(
                f"no generated group starts with template_prefix {cfg.template_prefix!r}: {names}"
            )
        n = lay.n_tokens
        positions = torch.as_tensor(lay.positions, dtype=torch.float32)
        if cfg.rope and positions.shape != (n, 3):
            raise ValueError(f"rope needs layout positions of shape ({n}, 3), got {tuple(positions.shape)}")
        self.register_buffer("positions", positions.reshape(-1, 3), persistent=False)  # (n, 3) or (0, 3)
        if cfg.rope:  # fixed tables, computed in float64 once
            cos, sin = rope_tables(positions.double(), self.head_dim, cfg.rope_scale, cfg.rope_base)
            self.register_buffer("rope_cos", cos.float(), persistent=False)  # (n, h_d/2)
            self.register_buffer("rope_sin", sin.float(), persistent=False)  # (n, h_d/2)
        self.n_tokens = n
        self.dims = {
            "generated": sum(g.size for g in self.gen_groups),
            "condition": sum(g.size for g in self.cond_groups),
            "template": sum(g.size for g in self.tmpl_groups),
        }

        # embeddings
        self.x_embed = GroupEmbedding(self.gen_groups, d)
        self.self_embed = GroupEmbedding(self.gen_groups, d) if cfg.self_condition else None
        self.cond_embed = GroupEmbedding(self.cond_groups, d)
        self.tmpl_embed = GroupEmbedding(self.tmpl_groups, d)
        self.type_embed = nn.Parameter(torch.empty(2, d))  # row 0: object tokens, row 1: template tokens
        self.token_embed = nn.Parameter(torch.empty(n, d)) if cfg.learned_token_embedding else None
        self.t_embedder = TimestepEmbedder(d)
        self.null_object = nn.Parameter(torch.empty(n, d)) if cfg.null_object else None
        self.anchor_proj = nn.Linear(2 * d, d) if cfg.anchor_condition else None

        # condition encoder
        self.cond_layers = nn.ModuleList(ConditionEncoderLayer(cfg) for _ in range(cfg.cond_layers))
        self.cond_norm = nn.LayerNorm(d)
        self.pool_proj = nn.Linear(d, d)

        # neighbourhood-enhanced attention: weights (H, G) for self- and cross-attention, shared by blocks
        shape = (h, cfg.nea_graphs)
        if cfg.nea and cfg.nea_form == "learned":
            self.nea_self = nn.Parameter(torch.empty(shape))
            self.nea_cross = nn.Parameter(torch.empty(shape)) if cfg.nea_cross else None
        elif cfg.nea:
            self.register_buffer("nea_self", torch.full(shape, cfg.nea_init), persistent=False)
            cross = torch.full(shape, cfg.nea_init) if cfg.nea_cross else None
            self.register_buffer("nea_cross", cross, persistent=False)
        else:
            self.nea_self = self.nea_cross = None

        self.blocks = nn.ModuleList(DiTBlock(cfg) for _ in range(cfg.depth))
        self.final_layer = FinalLayer(d, self.gen_groups)
        self.initialize_weights(generator if generator is not None else torch.Generator().manual_seed(0))

    def initialize_weights(self, generator: torch.Generator) -> None:
        """Every initialisation choice, in one place (DiT's, plus ours for the extra parts).

        Every parameter is (re)set here, the random ones from ``generator`` (modules' own default
        initialisation at construction is overwritten):

        - every ``nn.Linear``: Xavier-uniform weight, zero bias (DiT);
        - timestep MLP: normal(0, 0.02) weights (DiT);
        - type and per-anchor token embeddings: normal(0, 0.02) (ViT/DiT-style learned embeddings);
        - LayerNorms with affine parameters (condition encoder): ones / zeros (torch default);
        - adaLN modulations of every block and of the final layer: zero weight and bias, so every
          gate is 0 and every block starts as the identity (adaLN-Zero);
        - output Linears: zero weight and bias, so the network outputs exactly 0 at init;
        - learned NEA weights: the constant ``nea_init``;
        - the null-object embedding: normal(0, 0.02); the anchor-condition and self-condition Linears: zero weight
          and bias.
        """
        g = generator
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight, generator=g)
                nn.init.zeros_(m.bias)
        for lin in (self.t_embedder.mlp[0], self.t_embedder.mlp[2]):
            nn.init.normal_(lin.weight, std=0.02, generator=g)
        nn.init.normal_(self.type_embed, std=0.02, generator=g)
        if self.token_embed is not None:
            nn.init.normal_(self.token_embed, std=0.02, generator=g)
        for m in self.modules():
            if isinstance(m, nn.LayerNorm) and m.elementwise_affine:
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        for block in self.blocks:
            nn.init.zeros_(block.adaLN_modulation[-1].weight)
            nn.init.zeros_(block.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].weight)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].bias)
        for lin in self.final_layer.proj:
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)
        for w in (self.nea_self, self.nea_cross):
            if isinstance(w, nn.Parameter):
                nn.init.constant_(w, self.cfg.nea_init)
        if self.null_object is not None:
            nn.init.normal_(self.null_object, std=0.02, generator=g)
        if self.anchor_proj is not None:
            nn.init.zeros_(self.anchor_proj.weight)
            nn.init.zeros_(self.anchor_proj.bias)
        if self.self_embed is not None:
            for lin in self.self_embed.proj:
                nn.init.zeros_(lin.weight)
                nn.init.zeros_(lin.bias)

    # -- rotary tables ----------------------------------------------------------------------------------

    def _rope_tables(self, dtype: torch.dtype) -> tuple[Rope, Rope]:
        """Rotary tables of the n tokens (n, h_d/2) and of the 2n condition tokens (2n, h_d/2)."""
        if not self.cfg.rope:
            return None, None
        cos, sin = self.rope_cos.to(dtype), self.rope_sin.to(dtype)  # (n, h_d/2) each
        rot = torch.complex(cos, sin) if dtype in _COMPLEX_OK else None
        q = (cos, sin, rot)
        # (2n, h_d/2) each: object and template tokens both sit at the anchors
        k = tuple(None if y is None else torch.cat([y, y], dim=0) for y in q)
        return q, k

    # -- condition --------------------------------------------------------------------------------------

    def encode_condition(
        self,
        cond: torch.Tensor,
        template: torch.Tensor,
        nea_points: Sequence[torch.Tensor] | None = None,
        drop_object: torch.Tensor | bool | None = None,
    ) -> Context:
        """Encode a condition once: condition tokens, per-block keys/values, pooled vector, NEA biases.

        Parameters
        ----------
        cond : Tensor
            (B_c, n, Dc) object condition features, packed in layout order.
        template : Tensor
            (B_c, n, Dt) or (1, n, Dt) template-hand features, packed in layout order.
        nea_points : sequence of Tensor, optional
            ``nea_graphs`` point sets (B_c, n, 3) or (1, n, 3) (template-hand and object patch centres)
            for the NEA kNN graphs. Required when ``nea`` is on; ignored when it is off.
        drop_object : bool or Tensor, optional
            (B_c,) bool, or one bool for all: replace these conditions' object by the learned null object
            (needs ``null_object``). The object's NEA graph (the last point set) becomes the kNN graph of the
            anchor positions for them, so nothing of the object is left.

        Returns
        -------
        Context
            With batch ``B_c``; see :class:`Context` for shapes.
        """
        n = self.n_tokens
        bc = cond.shape[0]
        self._check(cond, "cond", (bc, n, self.dims["condition"]))
        if template.shape[0] == 1 and bc > 1:
            template = template.expand(bc, -1, -1)
        self._check(template, "template", (bc, n, self.dims["template"]))
        dtype = self.type_embed.dtype
        cond, template = cond.to(dtype), template.to(dtype)
        rope_q, rope_k = self._rope_tables(dtype)

        obj = self.cond_embed(cond) + self.type_embed[0]  # (B_c, n, D)
        drop = None
        if drop_object is not None and drop_object is not False:
            if self.null_object is None:
                raise ValueError("drop_object needs a model built with null_object = True")
            drop = torch.as_tensor(drop_object, device=obj.device).bool().expand(bc)  # (B_c,)
            obj = torch.where(drop[:, None, None], self.null_object + self.type_embed[0], obj)  # (B_c, n, D)
        tmpl = self.tmpl_embed(template) + self.type_embed[1]  # (B_c, n, D)
        if self.token_embed is not None:
            obj, tmpl = obj + self.token_embed, tmpl + self.token_embed
        ctx = torch.cat([obj, tmpl], dim=1)  # (B_c, 2n, D)
        for layer in self.cond_layers:
            ctx = layer(ctx, rope_k)  # (B_c, 2n, D)
        ctx = self.cond_norm(ctx)  # (B_c, 2n, D)
        pooled = self.pool_proj(ctx.mean(dim=1))  # (B_c, D)
        kvs = [block.cross.project_kv(ctx, rope_k) for block in self.blocks]  # depth x 2 x (B_c, H, 2n, h_d)

        self_bias = cross_bias = None
        if self.cfg.nea:
            if nea_points is None:
                raise ValueError("nea = True needs nea_points (template-hand and object patch centres)")
            if len(nea_points) != self.cfg.nea_graphs:
                raise ValueError(f"got {len(nea_points)} nea_points sets, nea_graphs = {self.cfg.nea_graphs}")
            pts = [p.expand(bc, -1, -1) if p.shape[0] == 1 else p for p in nea_points]
            for i, p in enumerate(pts):
                self._check(p, f"nea_points[{i}]", (bc, n, 3))
            if drop is not None and drop.any():
                if self.positions.shape[0] != n:
                    raise ValueError("drop_object with NEA needs the layout's anchor positions")
                anchors = self.positions.to(pts[-1]).expand(bc, -1, -1)  # (B_c, n, 3)
                pts[-1] = torch.where(drop[:, None, None], anchors, pts[-1])
            adj = neighbour_bias(pts, self.cfg.nea_k).to(dtype)  # (B_c, G, n, n)
            self_bias = torch.einsum("bgij,hg->bhij", adj, self.nea_self.to(dtype))  # (B_c, H, n, n)
            if self.nea_cross is not None:
                cb = torch.einsum("bgij,hg->bhij", adj, self.nea_cross.to(dtype))  # (B_c, H, n, n)
                cross_bias = torch.cat([cb, cb], dim=-1)  # (B_c, H, n, 2n): key j is anchor j mod n
        anchor = None
        if self.anchor_proj is not None:
            anchor = self.anchor_proj(torch.cat([ctx[:, :n], ctx[:, n:]], dim=-1))  # (B_c, n, D)
        return Context(
            ctx, tuple(k for k, _ in kvs), tuple(v for _, v in kvs), pooled, self_bias, cross_bias, anchor
        )

    # -- denoiser ---------------------------------------------------------------------------------------

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, context: Context, x_self: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Denoise.

        Parameters
        ----------
        x : Tensor
            (B, n, Dg) noisy generated features, packed in layout order.
        t : Tensor
            (B,) integer or float timesteps, or a scalar used for every sample.
        context : Context
            From :meth:`encode_condition`, batch ``B_c`` with ``B % B_c == 0``; sample ``i * S + s``
            (``S = B / B_c``) uses condition ``i`` (see :meth:`Context.expand`). A sampler calling this
            at every step should expand once, ``context.expand(B)``, so no step repeats the copy.
        x_self : Tensor, optional
            (B, n, Dg) an estimate of the clean features (``self_condition``); None: none (as zeros).

        Returns
        -------
        Tensor
            (B, n, Dg), the network output (what it means is the caller's: epsilon, v or x0).
        """
        b = x.shape[0]
        self._check(x, "x", (b, self.n_tokens, self.dims["generated"]))
        t = torch.as_tensor(t, device=x.device)
        if t.ndim == 0:
            t = t.expand(b)
        if t.shape != (b,):
            raise ValueError(f"t has shape {tuple(t.shape)}; expected ({b},) or a scalar")
        ctx = context.expand(b)
        dtype = self.type_embed.dtype
        rope_q, _ = self._rope_tables(dtype)

        h = self.x_embed(x.to(dtype))  # (B, n, D)
        if self.token_embed is not None:
            h = h + self.token_embed
        if ctx.anchor is not None:
            h = h + ctx.anchor  # (B, n, D)
        if x_self is not None:
            if self.self_embed is None:
                raise ValueError("x_self needs a model built with self_condition = True")
            self._check(x_self, "x_self", tuple(x.shape))
            h = h + self.self_embed(x_self.to(dtype))  # (B, n, D)
        c = self.t_embedder(t) + ctx.pooled  # (B, D)
        for block, k, v in zip(self.blocks, ctx.keys, ctx.values):
            h = block(h, c, (k, v), rope_q, ctx.self_bias, ctx.cross_bias)  # (B, n, D)
        return self.final_layer(h, c)  # (B, n, Dg)

    def forward_full(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        cond: torch.Tensor,
        template: torch.Tensor,
        nea_points: Sequence[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``forward(x, t, encode_condition(cond, template, nea_points))``; returns (B, n, Dg)."""
        return self.forward(x, t, self.encode_condition(cond, template, nea_points))

    @staticmethod
    def _check(y: torch.Tensor, name: str, shape: tuple[int, ...]) -> None:
        if tuple(y.shape) != shape:
            raise ValueError(f"{name} has shape {tuple(y.shape)}; expected {shape}")
