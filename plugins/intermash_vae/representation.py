"""The ``vae`` representation: per anchor, a PointNet-VAE latent of the hand patch (and of the object patch).

Patches are InterMASH's (same anchors, same cross-hand correspondence, same object partition); each patch's
points are expressed in its anchor's fixed frame (z toward the centre) in units of ``unit`` metres and encoded by
a VAE trained with Lightning (:func:`train_vae`). The latent has the size of an InterMASH hand token, so the
representation ablation compares the same token count and size.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import torch

from intermash_core.dtypes import torch_dtype
from intermash_core.errors import ConfigError
from intermash_core.interfaces import (
    DecodedGeometry,
    EncodedTokens,
    FeatureGroup,
    PatchRepresentation,
    Representation,
    TokenLayout,
    require,
)
from intermash_core.types import GraspBatch, ObjectMesh

from .model import load_vae

__all__ = ["VAEConfig", "VAERepresentation", "anchor_frames", "collect_patches", "train_vae"]


@dataclasses.dataclass
class VAEConfig:
    """Options of the ``vae`` representation."""

    weights: str = ""  # trained weights (.safetensors; config in the .json beside it)
    n_anchors: int = 128
    radius: float = 0.2
    points_per_patch: int = 64
    latent: int = 22  # = InterMASH hand token size (6 rotation + 9 SH + 7 mask)
    hidden: int = 128
    unit: float = 0.05  # m: patch coordinates are divided by this
    batch_size: int = 256
    device: str = "cpu"
    dtype: str = "float32"  # the network's precision for encode and decode: "float32" or "float64"
    seed: int = 0


def anchor_frames(anchors: torch.Tensor) -> torch.Tensor:
    """(n, 3) -> (n, 3, 3): z toward the centre, x/y fixed by a reference axis."""
    z = -anchors / anchors.norm(dim=-1, keepdim=True)
    ref = torch.tensor([0.0, 0.0, 1.0], dtype=anchors.dtype).expand_as(z).clone()
    ref[z[:, 2].abs() > 0.9] = torch.tensor([1.0, 0.0, 0.0], dtype=anchors.dtype)
    x = torch.linalg.cross(ref, z)
    x = x / x.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(z, x)
    return torch.stack([x, y, z], dim=-1)


class VAERepresentation(Representation):
    name = "vae"

    def __init__(self, cfg: VAEConfig | None = None):
        from intermash_core import create

        self.cfg = cfg = cfg or VAEConfig()
        self.dtype = torch_dtype(cfg.dtype, "representation 'vae'")
        # the patches are InterMASH's (anchors, correspondence, object patches), through the registry and the
        # PatchRepresentation interface
        self.patches = require(
            create(
                "representations",
                "intermash",
                {
                    "n_anchors": cfg.n_anchors,
                    "radius": cfg.radius,
                    "points_per_patch": cfg.points_per_patch,
                    "seed": cfg.seed,
                },
            ),
            PatchRepresentation,
            "representation 'vae'",
        )
        self.anchors = self.patches.anchors
        self.frames = anchor_frames(self.anchors)
        self.net = None
        if cfg.weights:
            self.net, wcfg = load_vae(cfg.weights)
            if wcfg["latent"] != cfg.latent or wcfg["points"] != cfg.points_per_patch:
                raise ConfigError(
                    f"{cfg.weights}: weights are for latent {wcfg['latent']} / {wcfg['points']} points, "
                    f"the config asks for {cfg.latent} / {cfg.points_per_patch}"
                )
            # a fixed codec: its weights never train through the representation (decoded points stay
            # differentiable in the tokens, and carry no autograd graph when the tokens need none)
            self.net.to(device=cfg.device, dtype=self.dtype).requires_grad_(False)
        z = cfg.latent
        self._layout = TokenLayout(
            cfg.n_anchors,
            (
                FeatureGroup("hand.latent", 0, z, "1", "generated", "VAE latent mean of the hand patch"),
                FeatureGroup(
                    "object.latent", z, 2 * z, "1", "condition", "VAE latent mean of the object patch"
                ),
            ),
            tuple(map(tuple, self.anchors.tolist())),
        )

    @property
    def layout(self) -> TokenLayout:
        return self._layout

    def _require(self):
        if self.net is None:
            raise ConfigError(
                "representation 'vae' needs trained weights: set weights=PATH (train with `intermash vae train`)"
            )

    def to_local(self, pts: torch.Tensor) -> torch.Tensor:
        """(..., n, K, 3) world points -> anchor-frame coordinates in units."""
        a = self.anchors.to(pts)
        R = self.frames.to(pts)
        return torch.einsum("nji,...nkj->...nki", R, pts - a[:, None]) / self.cfg.unit

    def to_world(self, loc: torch.Tensor) -> torch.Tensor:
        a = self.anchors.to(loc)
        R = self.frames.to(loc)
        return torch.einsum("nij,...nkj->...nki", R, loc * self.cfg.unit) + a[:, None]

    def _encode_sets(self, loc: torch.Tensor) -> torch.Tensor:
        flat = loc.reshape(-1, *loc.shape[-2:]).to(device=self.cfg.device, dtype=self.dtype)
        with torch.no_grad():
            mu = torch.cat([self.net.encode(c)[0] for c in flat.split(self.cfg.batch_size * 16)])
        return mu.reshape(*loc.shape[:-2], -1).double().cpu()

    def encode(
        self, hand, grasps: GraspBatch, objects: Mapping[str, ObjectMesh], *, progress=None
    ) -> EncodedTokens:
        self._require()
        h = hand.to(dtype="float32")
        N = len(grasps)
        q = torch.as_tensor(grasps.joints, dtype=torch.float32)
        root = torch.as_tensor(grasps.root_pose, dtype=torch.float32)
        with torch.no_grad():
            hp = self.patches.hand_patch_points(h, q, root)  # (N, n, K, 3)
        hand_lat = self._encode_sets(self.to_local(hp.double()))
        obj_lat = torch.zeros_like(hand_lat)
        cache = {}
        for i in range(N):
            key = (grasps.object_ids[i], float(grasps.object_scales[i]))
            if key not in cache:
                P, _ = self.patches.object_patch_points(objects[key[0]], key[1])
                cache[key] = self._encode_sets(self.to_local(P[None].double()))[0]
            obj_lat[i] = cache[key]
        return EncodedTokens(torch.cat([hand_lat, obj_lat], -1), torch.zeros(N, dtype=torch.float64))

    def condition_tokens(self, obj, scale: float = 1.0) -> torch.Tensor:
        """(n, latent) latents of the object's patches."""
        self._require()
        P, _ = self.patches.object_patch_points(obj, float(scale))
        return self._encode_sets(self.to_local(P[None].double()))[0]

    def template_tokens(self, hand) -> torch.Tensor:
        """(n, latent) latents of the template hand's patches at its canonical pose."""
        self._require()
        c = self.patches.hand_patches(hand)
        h = hand.to(dtype="float64")
        T = torch.as_tensor(c.canonical, dtype=torch.float64)[None]
        with torch.no_grad():
            hp = self.patches.hand_patch_points(h, h.template_q[None], T)  # (1, n, K, 3)
        return self._encode_sets(self.to_local(hp))[0]

    def decode(self, tokens: torch.Tensor, resolution: int = 64, hand=None) -> DecodedGeometry:
        self._require()
        z = self.cfg.latent
        # differentiable in the tokens (a generator's physics loss decodes its predictions)
        dev, dt = self.cfg.device, self.dtype  # the network runs in the configured dtype
        hl = self.net.decode(tokens[..., :z].to(device=dev, dtype=dt)).to(tokens)  # (N, n, K, 3)
        ol = self.net.decode(tokens[..., z:].to(device=dev, dtype=dt)).to(tokens)
        hp, op = self.to_world(hl), self.to_world(ol)
        valid = torch.ones(hp.shape[:-1], dtype=torch.bool, device=tokens.device)
        return DecodedGeometry(hp, valid, op, valid.clone(), None)


def collect_patches(rep: VAERepresentation, datasets, objects) -> torch.Tensor:
    """Anchor-frame patch point sets (M, K, 3) from ``[(hand, GraspBatch), ...]``: hand and object patches."""
    out = []
    for hand, grasps in datasets:
        h = hand.to(dtype="float32")
        with torch.no_grad():
            hp = rep.patches.hand_patch_points(
                h,
                torch.as_tensor(grasps.joints, dtype=torch.float32),
                torch.as_tensor(grasps.root_pose, dtype=torch.float32),
            )
        out.append(rep.to_local(hp.double()).reshape(-1, rep.cfg.points_per_patch, 3))
        for key in sorted({(o, float(s)) for o, s in zip(grasps.object_ids, grasps.object_scales)}):
            P, _ = rep.patches.object_patch_points(objects[key[0]], key[1])
            out.append(rep.to_local(P.double()))
    return torch.cat(out).float()


def train_vae(
    patches: torch.Tensor,
    out: str | Path,
    cfg: VAEConfig,
    max_steps: int = 2000,
    lr: float = 1e-3,
    beta: float = 1e-3,
    accelerator: str = "auto",
) -> Path:
    """Train the patch VAE with Lightning on (M, K, 3) anchor-frame patches; saves weights + config to ``out``."""
    import lightning as L

    from intermash_core.errors import ConfigError

    from .model import PatchVAEModule, save_vae

    if max_steps < 1:  # Lightning: -1 trains without end, 0 writes the untrained weights
        raise ConfigError(f"vae train: max_steps must be >= 1, got {max_steps}")
    if len(patches) == 0:
        raise ConfigError("vae train: no patches to train on (the grasps gave none)")
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    ds = torch.utils.data.TensorDataset(patches)
    dl = torch.utils.data.DataLoader(
        ds,
        batch_size=cfg.batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(cfg.seed),
        num_workers=0,
    )
    module = PatchVAEModule(cfg.points_per_patch, cfg.latent, cfg.hidden, lr, beta)
    trainer = L.Trainer(
        max_steps=max_steps,
        accelerator=accelerator,
        devices=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        deterministic=True,
    )
    trainer.fit(module, dl)
    return save_vae(
        module.net,
        out,
        {
            "unit": cfg.unit,
            "n_anchors": cfg.n_anchors,
            "radius": cfg.radius,
            "train_patches": int(len(patches)),
            "max_steps": max_steps,
            "lr": lr,
            "beta": beta,
            "seed": cfg.seed,
        },
    )
