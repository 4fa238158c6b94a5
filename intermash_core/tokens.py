"""Per-channel normalisation statistics of token datasets (computed from data, saved next to them)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

__all__ = ["TokenStats"]


@dataclasses.dataclass
class TokenStats:
    """Mean and standard deviation of each feature channel, pooled over samples and tokens.

    Attributes
    ----------
    mean, std : list of float
        (D,) per channel; ``std`` is floored at ``min_std``.
    count : int
        Number of token vectors the statistics were computed from.
    """

    mean: list[float]
    std: list[float]
    count: int

    @staticmethod
    def fit(tokens, min_std: float = 1e-6) -> TokenStats:
        """From (N, n, D) tokens (torch or numpy)."""
        import torch

        t = torch.as_tensor(tokens, dtype=torch.float64).reshape(-1, tokens.shape[-1])
        return TokenStats(t.mean(0).tolist(), t.std(0).clamp_min(min_std).tolist(), int(t.shape[0]))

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
