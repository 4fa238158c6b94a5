"""The generator interface: learn p(tokens | condition) and sample from it."""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import torch

__all__ = ["Generator"]


class Generator(abc.ABC):
    """A conditional generative model over token sequences.

    Shapes: ``B`` conditions, ``S`` samples per condition, ``n`` tokens, ``Dg`` generated features,
    ``Dc`` condition features (from the representation's :class:`TokenLayout` roles).
    """

    name: str

    @abc.abstractmethod
    def fit(self, datamodule: Any, out_dir: str) -> dict:
        """Train on a datamodule of token datasets; write checkpoints under ``out_dir``; return metrics."""

    @abc.abstractmethod
    def sample(
        self, condition: torch.Tensor, num_samples: int, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Sample generated features.

        Parameters
        ----------
        condition : Tensor
            (B, n, Dc) condition tokens.
        num_samples : int
            Samples per condition (S).
        generator : torch.Generator, optional
            Source of randomness (sampling is deterministic given it).

        Returns
        -------
        Tensor
            (B, S, n, Dg) generated features in raw (unnormalised) units.
        """
