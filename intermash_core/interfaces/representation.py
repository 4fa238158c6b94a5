"""The representation interface: grasps <-> token sequences with a described layout.

Shapes: ``N`` grasps, ``n`` tokens (anchors), ``D`` features per token, ``R`` decoded points per token.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from ..types import GraspBatch, ObjectMesh
    from .embodiment import HandEmbodiment

__all__ = ["FeatureGroup", "TokenLayout", "EncodedTokens", "DecodedGeometry", "Representation"]


@dataclasses.dataclass(frozen=True)
class FeatureGroup:
    """A named slice of the token feature vector.

    Attributes
    ----------
    name : str
        e.g. ``"hand.orientation"``.
    start, stop : int
        Slice ``[start, stop)`` of the feature dimension.
    unit : str
        Physical unit or ``"1"`` (dimensionless), e.g. ``"m"``, ``"rad"``.
    role : str
        ``"generated"`` (the generator produces it) or ``"condition"`` (given to the generator).
    description : str
        What the numbers mean.
    """

    name: str
    start: int
    stop: int
    unit: str
    role: str
    description: str = ""

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def size(self) -> int:
        return self.stop - self.start


@dataclasses.dataclass(frozen=True)
class TokenLayout:
    """How a token's features are laid out; generators and ablations never hard-code indices."""

    n_tokens: int
    groups: tuple[FeatureGroup, ...]
    #: (n, 3) fixed token positions (anchor positions), as nested tuples, or empty
    positions: tuple[tuple[float, float, float], ...] = ()

    @property
    def dim(self) -> int:
        return max((g.stop for g in self.groups), default=0)

    def group(self, name: str) -> FeatureGroup:
        for g in self.groups:
            if g.name == name:
                return g
        from ..errors import UnknownComponentError

        raise UnknownComponentError("feature group", name, [g.name for g in self.groups])

    def by_role(self, role: str) -> tuple[FeatureGroup, ...]:
        return tuple(g for g in self.groups if g.role == role)

    def indices(self, role: str) -> list[int]:
        """Feature indices of all groups with ``role`` (in layout order)."""
        return [i for g in self.by_role(role) for i in range(g.start, g.stop)]

    def to_json(self) -> dict:
        """Everything about the layout as plain JSON (round-trips through :meth:`from_json`)."""
        return {
            "n_tokens": self.n_tokens,
            "dim": self.dim,
            "groups": [dataclasses.asdict(g) for g in self.groups],
            "positions": [list(p) for p in self.positions],
        }

    @staticmethod
    def from_json(d: Mapping[str, Any]) -> TokenLayout:
        """The layout :meth:`to_json` wrote (``positions`` may be absent in files of older versions).

        Raises
        ------
        DataFormatError
            A key is missing or a group does not have the fields of :class:`FeatureGroup`.
        """
        from ..errors import DataFormatError

        missing = {"n_tokens", "groups"} - set(d)
        if missing:
            raise DataFormatError(f"token layout lacks {sorted(missing)} (has {sorted(d)})")
        fields = {f.name for f in dataclasses.fields(FeatureGroup)}
        groups = []
        for g in d["groups"]:
            if not {"name", "start", "stop", "unit", "role"} <= set(g):
                raise DataFormatError(f"token layout group {g!r} lacks one of name, start, stop, unit, role")
            groups.append(FeatureGroup(**{k: v for k, v in g.items() if k in fields}))
        positions = tuple(tuple(float(c) for c in p) for p in d.get("positions") or ())
        lay = TokenLayout(int(d["n_tokens"]), tuple(groups), positions)
        if "dim" in d and int(d["dim"]) != lay.dim:
            raise DataFormatError(f"token layout dim {d['dim']} does not match its groups ({lay.dim})")
        return lay

    def template_groups(self, prefix: str = "hand.") -> tuple[FeatureGroup, ...]:
        """The generated groups that describe the hand itself (``hand.*``): the template hand's features."""
        return tuple(g for g in self.by_role("generated") if g.name.startswith(prefix))


@dataclasses.dataclass
class EncodedTokens:
    """The result of :meth:`Representation.encode`.

    Attributes
    ----------
    tokens : Tensor
        (N, n, D) token features (raw units, not normalised).
    loss : Tensor
        (N,) final fitting loss per grasp (0 for closed-form encodings).
    failed : list of (int, float)
        ``(index, loss)`` of grasps that did not fit; their tokens must not be used.
    info : dict
        Diagnostics (iterations, timings).
    """

    tokens: torch.Tensor
    loss: torch.Tensor
    failed: list[tuple[int, float]] = dataclasses.field(default_factory=list)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class DecodedGeometry:
    """Point sets decoded from tokens, per token.

    Attributes
    ----------
    hand_points : Tensor
        (N, n, R, 3) hand points per token.
    hand_valid : Tensor
        (N, n, R) bool, which of them exist (tokens with an empty patch decode to no points).
    object_points : Tensor or None
        (N, n, R, 3) object points per token.
    object_valid : Tensor or None
        (N, n, R) bool.
    contact : Tensor or None
        (N, n, R) contact strength in [0, 1] at ``object_points``.
    """

    hand_points: torch.Tensor
    hand_valid: torch.Tensor
    object_points: torch.Tensor | None = None
    object_valid: torch.Tensor | None = None
    contact: torch.Tensor | None = None


class Representation(abc.ABC):
    """Encodes hand-object grasps into token sequences and decodes tokens back to geometry."""

    name: str

    @property
    @abc.abstractmethod
    def layout(self) -> TokenLayout:
        """The token layout (feature groups, their slices, units and roles)."""

    @abc.abstractmethod
    def encode(
        self,
        hand: HandEmbodiment,
        grasps: GraspBatch,
        objects: Mapping[str, ObjectMesh],
        *,
        progress: bool = False,
    ) -> EncodedTokens:
        """Fit tokens for every grasp. Deterministic for fixed inputs and config.

        Returns :class:`EncodedTokens` with ``tokens`` of shape (N, n, D).
        """

    @abc.abstractmethod
    def decode(
        self, tokens: torch.Tensor, resolution: int = 64, hand: HandEmbodiment | None = None
    ) -> DecodedGeometry:
        """Decode (N, n, D) tokens to per-token point sets with ``resolution`` points per token."""

    @abc.abstractmethod
    def template_tokens(self, hand: HandEmbodiment) -> torch.Tensor:
        """The hand's own features at its canonical pose (template joints, centred in the token frame).

        This is the generator's hand condition: a hand it never saw is described by these numbers alone.

        Returns
        -------
        Tensor
            (n, Dt) float64: the layout's :meth:`TokenLayout.template_groups` packed in layout order.
        """

    @abc.abstractmethod
    def condition_tokens(self, obj: ObjectMesh, scale: float = 1.0) -> torch.Tensor:
        """The object's features (what a generator is conditioned on), independent of any hand.

        Returns
        -------
        Tensor
            (n, Dc) float64: the layout's condition groups packed in layout order.
        """

    def floats_per_grasp(self, roles: Sequence[str] = ("generated", "condition")) -> int:
        """Number of floats per grasp in the given roles (for size comparisons)."""
        lay = self.layout
        return lay.n_tokens * sum(g.size for g in lay.groups if g.role in roles)
