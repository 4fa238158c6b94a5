"""The patch VAE network (PointNet encoder, MLP decoder) and its Lightning training module."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn

from intermash_core.geometry.chamfer import chamfer_l1

__all__ = ["PatchVAENet", "PatchVAEModule", "save_vae", "load_vae", "patch_chamfer"]


class PatchVAENet(nn.Module):
    """Point set (B, K, 3) -> latent mean / log-variance (B, Z) -> point set (B, K, 3)."""

    def __init__(self, points: int, latent: int, hidden: int = 128):
        super().__init__()
        self.points, self.latent, self.hidden = points, latent, hidden
        self.point_mlp = nn.Sequential(
            nn.Linear(3, hidden // 2),
            nn.ReLU(),
            nn.Linear(hidden // 2, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 2 * hidden),
        )
        self.head = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 2 * latent))
        self.decoder = nn.Sequential(
            nn.Linear(latent, 2 * hidden),
            nn.ReLU(),
            nn.Linear(2 * hidden, 4 * hidden),
            nn.ReLU(),
            nn.Linear(4 * hidden, points * 3),
        )

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.point_mlp(x).amax(dim=-2)  # (B, 2H): order-invariant pooling
        mu, logvar = self.head(f).chunk(2, dim=-1)  # (B, Z) each
        return mu, logvar.clamp(-12, 6)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z).reshape(*z.shape[:-1], self.points, 3)  # (B, K, 3)

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None):
        mu, logvar = self.encode(x)
        eps = (
            torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
            if generator is not None
            else torch.randn_like(mu)
        )
        z = mu + eps * torch.exp(0.5 * logvar)
        return self.decode(z), mu, logvar


def patch_chamfer(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, R, 3), (B, K, 3) -> (B,) L1 Chamfer (:func:`intermash_core.geometry.chamfer.chamfer_l1`)."""
    return chamfer_l1(a, b)


def _module_base():
    import lightning as L

    return L.LightningModule


class PatchVAEModule(_module_base()):
    """Lightning training of :class:`PatchVAENet` on patch point sets (reconstruction Chamfer + beta KL)."""

    def __init__(self, points: int, latent: int, hidden: int = 128, lr: float = 1e-3, beta: float = 1e-3):
        super().__init__()
        self.save_hyperparameters()
        self.net = PatchVAENet(points, latent, hidden)

    def training_step(self, batch, batch_idx):
        (x,) = batch
        rec, mu, logvar = self.net(x)
        recon = patch_chamfer(rec, x).mean()
        kl = (-0.5 * (1 + logvar - mu**2 - logvar.exp()).sum(-1)).mean()
        loss = recon + self.hparams.beta * kl
        self.log_dict({"train/loss": loss, "train/recon": recon, "train/kl": kl}, prog_bar=True, on_step=True)
        return loss

    def configure_optimizers(self):
        return torch.optim.AdamW(self.parameters(), lr=self.hparams.lr)


def save_vae(net: PatchVAENet, path: str | Path, extra: dict) -> Path:
    """Weights (safetensors) with their config (a JSON next to them), written atomically."""
    from safetensors.torch import save

    from intermash_core.files import atomic_write_bytes, atomic_write_json, canonical_safetensors

    path = Path(path)
    cfg = {"points": net.points, "latent": net.latent, "hidden": net.hidden, **extra}
    data = save(
        {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()},
        metadata={"config": json.dumps(cfg)},
    )
    atomic_write_bytes(path, canonical_safetensors(data))
    atomic_write_json(path.with_suffix(".json"), cfg)
    return path


def load_vae(path: str | Path) -> tuple[PatchVAENet, dict]:
    from safetensors import safe_open

    from intermash_core.errors import DataFormatError

    path = Path(path)
    if not path.is_file():
        raise DataFormatError(
            f"VAE weights {str(path)!r} do not exist; train them with `intermash vae train`"
        )
    with safe_open(str(path), framework="pt") as f:
        cfg = json.loads((f.metadata() or {}).get("config", "{}"))
        state = {k: f.get_tensor(k) for k in f.keys()}
    net = PatchVAENet(cfg["points"], cfg["latent"], cfg.get("hidden", 128))
    net.load_state_dict(state)
    return net.eval(), cfg
