"""The patch-representation interface: a representation whose tokens each describe one patch of the hand.

A patch representation splits a hand's surface into ``n`` patches, one per token (anchor order), the same
split at every pose. Patch-wise IK fits a hand to decoded patches patch by patch, and the ``vae``
representation encodes the patches with a network; both reach a representation through
``require(rep, PatchRepresentation, needed_by)`` (or branch on ``provides``), never through its concrete class.

Shapes: ``n`` patches (tokens), ``S`` template surface samples, ``K`` points per patch, ``B`` poses.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from ..types import ObjectMesh
    from .embodiment import HandEmbodiment, SurfaceSamples

__all__ = ["HandPatches", "PatchRepresentation", "anchor_colours"]


@dataclasses.dataclass(frozen=True)
class HandPatches:
    """A hand's template patches in anchor (token) order.

    Attributes
    ----------
    samples : SurfaceSamples
        (S) the template surface samples the patches are made of (``hand.surface_samples``; link-local, so
        they follow the hand at any pose).
    labels : ndarray
        (S,) int, the patch (token index) of each sample.
    centres : ndarray
        (n, 3) patch centres in the hand's canonical frame at the template pose.
    canonical : ndarray
        (4, 4) the base-link frame -> the canonical frame, at the template pose.
    indices : Tensor
        (n, K) int64 sample indices per patch (sampled with replacement where a patch is smaller than K).
    """

    samples: SurfaceSamples
    labels: Any
    centres: Any
    canonical: Any
    indices: Any


class PatchRepresentation(abc.ABC):
    """What a representation declares when its tokens are patches of the hand and of the object.

    A representation implements it alongside :class:`~intermash_core.interfaces.Representation`
    (``class Mine(Representation, PatchRepresentation)``).
    """

    @property
    @abc.abstractmethod
    def anchors(self) -> torch.Tensor:
        """(n, 3) float64 the fixed anchor positions, one per patch (token) (the layout's ``positions``)."""

    @abc.abstractmethod
    def hand_patches(self, hand: HandEmbodiment) -> HandPatches:
        """The hand's template patches (built once per hand; ``hand.to(...)`` copies share them)."""

    @abc.abstractmethod
    def hand_patch_points(
        self, hand: HandEmbodiment, q: torch.Tensor, root_pose: torch.Tensor | None
    ) -> torch.Tensor:
        """(B, n, K, 3) the hand's patch points at poses ``q`` (B, J), ``root_pose`` (B, 4, 4) or ``None``.

        Differentiable in ``q`` and ``root_pose``; in the hand's dtype.
        """

    @abc.abstractmethod
    def object_patch_points(self, obj: ObjectMesh, scale: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``(points (n, K, 3), valid (n, K) bool)``: the object's patch points at ``scale``, anchor order."""


def anchor_colours(anchors) -> Any:
    """(n, 3) float64 RGB in [0, 1] per anchor: its unit direction ``d`` mapped to ``0.15 + 0.7 (d + 1) / 2``, so
    neighbouring patches look alike and a patch has the same colour in every picture and on every hand."""
    import numpy as np

    a = np.asarray(anchors, dtype=np.float64)
    d = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    return 0.15 + 0.7 * (d + 1) / 2
