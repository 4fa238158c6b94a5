"""Per-channel normalisation statistics of token datasets (computed from data, saved next to them)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

__all__ = ["TokenStats"]


@dataclasses.dataclass
class TokenStats:
    """Mean and standard deviation of each feature channel, pooled over samples and tokens, or per token.

    Attributes
    ----------
    mean, std : list
        (D,) per channel, pooled over every token (the default); or (n, D) per token position and channel
        (``fit(..., per_token=True)``), so that each anchor's channels are standardised on their own. ``std`` is
        floored (see :meth:`fit`).
    count : int
        Number of token vectors (pooled) or grasps (per token) the statistics were computed from.
    """

    mean: list
    std: list
    count: int

    @property
    def per_token(self) -> bool:
        return bool(self.mean) and isinstance(self.mean[0], list)

    @staticmethod
    def fit(tokens, min_std: float = 1e-6, per_token: bool = False, floor: float = 0.1) -> TokenStats:
        """From (N, n, D) tokens (torch or numpy).

        ``per_token``: statistics per token position and channel, each std floored at ``floor`` times the
        channel's pooled std (and at ``min_std``), so a channel that hardly varies at one anchor is not blown up.
        """
        import torch

        t = torch.as_tensor(tokens, dtype=torch.float64)
        flat = t.reshape(-1, t.shape[-1])
        pooled = flat.std(0).clamp_min(min_std)  # (D,)
        if not per_token:
            return TokenStats(flat.mean(0).tolist(), pooled.tolist(), int(flat.shape[0]))
        std = torch.maximum(t.std(0), floor * pooled).clamp_min(min_std)  # (n, D)
        return TokenStats(t.mean(0).tolist(), std.tolist(), int(t.shape[0]))

    def normalize(self, tokens):
        import torch

        m = torch.as_tensor(self.mean, dtype=tokens.dtype, device=tokens.device)
        s = torch.as_tensor(self.std, dtype=tokens.dtype, device=tokens.device)
        return (tokens - m) / s

    def denormalize(self, tokens):
        import torch

        m = torch.as_tensor(self.mean, dtype=tokens.dtype, device=tokens.device)
        s = torch.as_tensor(self.std, dtype=tokens.dtype, device=tokens.device)
        return tokens * s + m

    def save(self, path: str | Path) -> Path:
        from .files import atomic_write_json

        return atomic_write_json(path, dataclasses.asdict(self))

    @staticmethod
    def load(path: str | Path) -> TokenStats:
        return TokenStats(**json.loads(Path(path).read_text()))
