"""Components that have only their declared interfaces, for testing what another component relies on.

:func:`declared_only_hand` wraps a hand so that it offers the members of
:class:`~intermash_core.interfaces.HandEmbodiment` and the capabilities it is told to keep, and nothing else (no
``manifest``, no ``description``, no private attributes); :func:`declared_only_representation` does the same for
a representation and the optional interfaces it is told to keep (e.g.
:class:`~intermash_core.interfaces.PatchRepresentation`). A component that works with the wrapped one relies on
declared interfaces only; one that reaches for anything else fails with an ``AttributeError``, or, through
:func:`~intermash_core.interfaces.require`, with a usage error naming what is missing.
"""

from __future__ import annotations

from collections.abc import Iterable

from ..interfaces.embodiment import HAND_CAPABILITIES, HandEmbodiment
from ..interfaces.patches import PatchRepresentation
from ..interfaces.representation import Representation

__all__ = ["declared_only_hand", "declared_only_representation"]

_HAND_ATTRIBUTES = (
    "name",
    "joint_names",
    "dof_names",
    "link_names",
    "base_link",
    "fingertip_links",
    "finger_names",
    "rigid_surface",
)
_HAND_PROPERTIES = (
    "lower",
    "upper",
    "template_q",
    "num_joints",
    "num_dof",
    "dtype",
    "device",
    "palm_normal",
    "keypoint_mask",
    "contact_candidate_links",
    "proxy_pairs",
)
_HAND_METHODS = (
    "expand",
    "reduce",
    "random_q",
    "clamp",
    "mimic_residual",
    "link_poses",
    "link_index",
    "joint_frames",
    "surface_samples",
    "surface_points",
    "keypoints",
    "contact_candidates",
    "collision_proxies",
    "self_penetration",
    "posed",
    "info",
    "source_files",
)


class _DeclaredHand(HandEmbodiment):
    """``inner`` seen through the HandEmbodiment interface and the capabilities in ``keep``."""

    def __init__(self, inner: HandEmbodiment, keep: frozenset[str]):
        self._inner, self._keep = inner, keep
        for a in _HAND_ATTRIBUTES:
            setattr(self, a, getattr(inner, a))

    @property
    def capabilities(self) -> frozenset[str]:
        return self._inner.capabilities & self._keep

    def to(self, device=None, dtype=None) -> _DeclaredHand:
        return _DeclaredHand(self._inner.to(device=device, dtype=dtype), self._keep)

    def __reduce__(self):  # picklable (worker processes), as the wrapped hand is
        return (_DeclaredHand, (self._inner, self._keep))


def _forward_property(name: str) -> property:
    return property(lambda self: getattr(self._inner, name), doc=f"``inner.{name}``")


def _forward_method(name: str):
    def method(self, *args, **kwargs):
        return getattr(self._inner, name)(*args, **kwargs)

    method.__name__ = name
    return method


def _capability(name: str) -> property:
    def get(self):
        if name not in self.capabilities:
            raise AttributeError(f"declared-only hand {self.name!r} does not offer {name!r}")
        return getattr(self._inner, name)

    return property(get, doc=f"the capability {name!r}, where kept and provided")


for _n in _HAND_PROPERTIES:
    setattr(_DeclaredHand, _n, _forward_property(_n))
for _n in _HAND_METHODS:
    setattr(_DeclaredHand, _n, _forward_method(_n))
for _n in HAND_CAPABILITIES:
    setattr(_DeclaredHand, _n, _capability(_n))
_DeclaredHand.__abstractmethods__ = frozenset()


def declared_only_hand(hand: HandEmbodiment, capabilities: Iterable[str] = ()) -> HandEmbodiment:
    """``hand`` with only the HandEmbodiment members and those of ``capabilities`` it provides.

    Parameters
    ----------
    hand : HandEmbodiment
        The hand to wrap (``to()`` of the result wraps ``hand.to()``).
    capabilities : iterable of str
        Names of :data:`~intermash_core.interfaces.embodiment.HAND_CAPABILITIES` to keep (default: none).
    """
    unknown = set(capabilities) - set(HAND_CAPABILITIES)
    if unknown:
        raise ValueError(f"not hand capabilities: {sorted(unknown)}")
    return _DeclaredHand(hand, frozenset(capabilities))


class _DeclaredRepresentation(Representation):
    """``inner`` seen through the Representation interface only."""

    def __init__(self, inner: Representation):
        self._inner = inner
        self.name = inner.name

    @property
    def layout(self):
        return self._inner.layout

    def encode(self, hand, grasps, objects, *, progress=False):
        return self._inner.encode(hand, grasps, objects, progress=progress)

    def decode(self, tokens, resolution=64, hand=None):
        return self._inner.decode(tokens, resolution, hand)

    def template_tokens(self, hand):
        return self._inner.template_tokens(hand)

    def condition_tokens(self, obj, scale=1.0):
        return self._inner.condition_tokens(obj, scale)


class _DeclaredPatchRepresentation(_DeclaredRepresentation, PatchRepresentation):
    """``inner`` seen through Representation and PatchRepresentation only."""

    @property
    def anchors(self):
        return self._inner.anchors

    def hand_patches(self, hand):
        return self._inner.hand_patches(hand)

    def hand_patch_points(self, hand, q, root_pose):
        return self._inner.hand_patch_points(hand, q, root_pose)

    def object_patch_points(self, obj, scale):
        return self._inner.object_patch_points(obj, scale)


def declared_only_representation(rep: Representation, patches: bool = True) -> Representation:
    """``rep`` with only the Representation members, plus PatchRepresentation's where ``patches`` is true
    (``rep`` must then implement it)."""
    if patches:
        if not isinstance(rep, PatchRepresentation):
            raise TypeError(f"{type(rep).__name__} does not implement PatchRepresentation")
        return _DeclaredPatchRepresentation(rep)
    return _DeclaredRepresentation(rep)
