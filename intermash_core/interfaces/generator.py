"""The generator interface: a conditional model of token sequences, p(hand tokens | object tokens, hand template).

A generator is built from a representation's :class:`~intermash_core.interfaces.representation.TokenLayout`;
it carries its own normalisation statistics, so everything it takes and returns is in raw units. Training is
the plugin's business (a LightningModule, run by a command), not a method of this interface; a trained
generator is reopened with :meth:`Generator.from_checkpoint`.

Shapes: ``B`` conditions, ``S`` samples per condition, ``n`` tokens, ``D`` the layout's features, ``Dc`` its
condition features (the condition groups packed in layout order), ``Dt`` the template features
(:meth:`TokenLayout.template_groups` packed in layout order).
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from .representation import TokenLayout

__all__ = ["Generator"]


class Generator(abc.ABC):
    """A conditional generative model over token sequences.

    Attributes
    ----------
    name : str
    representation_name : str
        The registered representation whose tokens it generates ("" when unknown).
    representation_config : dict
        That representation's options (tokens for fine-tuning it are encoded with exactly these).
    """

    name: str
    representation_name: str = ""
    representation_config: dict = {}  # noqa: RUF012 (read-only default; instances set their own)

    @property
    def training_preset(self) -> str | None:
        """The training config preset its network was built from (``intermash train PRESET``), or None."""
        return None

    @property
    def retrieval_hands(self) -> list[str]:
        """The hands whose training grasps it holds for retrieval-seeded sampling (empty: none)."""
        return []

    @property
    def sampling_defaults(self) -> dict:
        """The sampling settings it uses unless told otherwise (plain values; empty when it has none)."""
        return {}

    @property
    @abc.abstractmethod
    def layout(self) -> TokenLayout:
        """The token layout it generates (and was trained on)."""

    @property
    @abc.abstractmethod
    def hands(self) -> list[str]:
        """The hands it was trained on (names; empty for an untrained generator)."""

    @abc.abstractmethod
    def sample(
        self,
        condition: torch.Tensor,
        hand_condition: torch.Tensor,
        num_samples: int,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Sample token sequences.

        Parameters
        ----------
        condition : Tensor
            (B, n, Dc) raw condition features (the object's tokens, e.g. ``Representation.condition_tokens``).
        hand_condition : Tensor
            (n, Dt) or (B, n, Dt) raw template tokens of the hand (``Representation.template_tokens``); a hand
            the generator never saw is described by these alone.
        num_samples : int
            Samples per condition (S).
        generator : torch.Generator, optional
            Source of all randomness: equal generator states give bit-identical samples.

        Returns
        -------
        Tensor
            (B, S, n, D) full tokens in raw units: the generated groups sampled, the condition groups copied
            from ``condition`` (so the result decodes and goes through IK like encoded tokens).
        """

    @abc.abstractmethod
    def save(self, path: str | Path) -> Path:
        """Write everything :meth:`from_checkpoint` needs (weights, layout, statistics, hands, templates)."""

    @classmethod
    @abc.abstractmethod
    def from_checkpoint(cls, path: str | Path) -> Generator:
        """Reopen a saved generator; a missing, damaged or foreign file raises
        :class:`~intermash_core.errors.DataFormatError` naming the file and the field."""
