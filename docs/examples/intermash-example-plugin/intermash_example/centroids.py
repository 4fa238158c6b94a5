"""The representation ``example_centroids``: what each anchor sees of the hand and of the object.

Anchors: ``n_anchors`` points of a Fibonacci sphere of radius ``radius`` around the object's centre; token ``i``
belongs to anchor ``i`` for every hand. Per anchor, two offsets in metres:

* ``hand.centroid`` (generated): anchor -> centroid of the ``k`` hand surface points nearest to it;
* ``object.centroid`` (condition): anchor -> centroid of the ``k`` object surface points nearest to it.

Decoding gives one point per anchor and side (``anchor + offset``); ``resolution`` is ignored. With ``k=1`` the
tokens are those of a basis point set (BPS). The module uses ``intermash_core`` only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import torch

from intermash_core.errors import ConfigError
from intermash_core.geometry.hand_frame import canonical_pose
from intermash_core.geometry.sampling import fibonacci_sphere
from intermash_core.interfaces import (
    DecodedGeometry,
    EncodedTokens,
    FeatureGroup,
    HandEmbodiment,
    Representation,
    TokenLayout,
)
from intermash_core.types import GraspBatch, ObjectMesh

__all__ = ["CentroidsConfig", "Centroids"]

_DTYPES = {"float32": torch.float32, "float64": torch.float64}


@dataclasses.dataclass
class CentroidsConfig:
    """Options of ``example_centroids``."""

    n_anchors: int = 128
    radius: float = 0.2  # m, anchor sphere around the object's centre
    k: int = 8  # surface points averaged per anchor (1: the nearest point)
    hand_points: int = 4096  # hand surface samples searched per grasp
    object_points: int = 4096  # object surface samples searched per object
    batch_size: int = 32  # grasps posed together while encoding
    seed: int = 0  # surface sampling seed (hand and object)
    device: str = "cpu"  # where the hand is posed while encoding
    dtype: str = "float32"  # of the hand's forward kinematics while encoding


def _check(cfg: CentroidsConfig) -> None:
    """Raise :class:`ConfigError` naming the first invalid option."""
    where = "representation 'example_centroids'"
    for field in ("n_anchors", "k", "hand_points", "object_points", "batch_size"):
        if getattr(cfg, field) < 1:
            raise ConfigError(f"{where}: {field} must be >= 1, got {getattr(cfg, field)}")
    if cfg.radius <= 0:
        raise ConfigError(f"{where}: radius must be > 0 (metres), got {cfg.radius}")
    if cfg.dtype not in _DTYPES:
        raise ConfigError(f"{where}: dtype must be float32 or float64, got {cfg.dtype!r}")


class Centroids(Representation):
    name = "example_centroids"

    def __init__(self, cfg: CentroidsConfig | None = None):
        self.cfg = cfg = cfg or CentroidsConfig()  # `intermash encode` stores dataclasses.asdict(rep.cfg)
        _check(cfg)
        self.anchors = torch.as_tensor(fibonacci_sphere(cfg.n_anchors, cfg.radius))  # (n, 3) float64
        hand_text = f"anchor -> centroid of its {cfg.k} nearest hand surface points"
        object_text = f"anchor -> centroid of its {cfg.k} nearest object surface points"
        self._layout = TokenLayout(
            cfg.n_anchors,
            (
                FeatureGroup("hand.centroid", 0, 3, "m", "generated", hand_text),
                FeatureGroup("object.centroid", 3, 6, "m", "condition", object_text),
            ),
            tuple(map(tuple, self.anchors.tolist())),  # (n, 3) token positions
        )

    @property
    def layout(self) -> TokenLayout:
        return self._layout

    def _offsets(self, points: torch.Tensor) -> torch.Tensor:
        """(B, P, 3) surface points -> (B, n, 3) offsets from each anchor to the centroid of its k nearest."""
        a = self.anchors.to(points)
        d = torch.cdist(a.expand(points.shape[0], -1, -1), points)  # (B, n, P)
        idx = d.topk(min(self.cfg.k, points.shape[1]), dim=-1, largest=False).indices  # (B, n, k)
        batch = torch.arange(points.shape[0], device=points.device)[:, None, None]
        return points[batch, idx].mean(2) - a  # (B, n, k, 3) -> (B, n, 3)

    def encode(
        self,
        hand: HandEmbodiment,
        grasps: GraspBatch,
        objects: Mapping[str, ObjectMesh],
        *,
        progress=None,
    ) -> EncodedTokens:
        cfg = self.cfg
        h = hand.to(device=cfg.device, dtype=cfg.dtype)
        samples = h.surface_samples(cfg.hand_points, seed=cfg.seed)
        n = len(grasps)
        tokens = torch.zeros(n, cfg.n_anchors, 6, dtype=torch.float64)
        for a in range(0, n, cfg.batch_size):
            b = min(n, a + cfg.batch_size)
            q = torch.as_tensor(grasps.joints[a:b], dtype=h.dtype, device=h.device)
            root = torch.as_tensor(grasps.root_pose[a:b], dtype=h.dtype, device=h.device)
            with torch.no_grad():
                points = h.surface_points(q, samples, root)  # (b - a, P, 3), object frame
            tokens[a:b, :, :3] = self._offsets(points).double().cpu()
            if callable(progress):
                progress(b, n)
        per_object: dict[tuple[str, float], torch.Tensor] = {}
        for i, (oid, scale) in enumerate(zip(grasps.object_ids, grasps.object_scales)):
            key = (oid, float(scale))
            if key not in per_object:
                per_object[key] = self.condition_tokens(objects[oid], key[1])
            tokens[i, :, 3:] = per_object[key]
        return EncodedTokens(tokens, torch.zeros(n, dtype=torch.float64))  # closed form: no fitting loss

    def decode(self, tokens: torch.Tensor, resolution: int = 64, hand=None) -> DecodedGeometry:
        a = self.anchors.to(tokens)
        hand_points = (a + tokens[..., 0:3])[..., None, :]  # (N, n, 1, 3)
        object_points = (a + tokens[..., 3:6])[..., None, :]
        valid = torch.ones(hand_points.shape[:-1], dtype=torch.bool, device=tokens.device)  # (N, n, 1)
        return DecodedGeometry(hand_points, valid, object_points, valid.clone())

    def template_tokens(self, hand: HandEmbodiment) -> torch.Tensor:
        """(n, 3) ``hand.centroid`` of the template hand at its canonical pose (float64)."""
        h = hand.to(device="cpu", dtype="float64")
        root = torch.as_tensor(canonical_pose(h), dtype=torch.float64)[None]  # (1, 4, 4)
        samples = h.surface_samples(self.cfg.hand_points, seed=self.cfg.seed)
        with torch.no_grad():
            points = h.surface_points(h.template_q[None], samples, root)  # (1, P, 3)
        return self._offsets(points)[0]

    def condition_tokens(self, obj: ObjectMesh, scale: float = 1.0) -> torch.Tensor:
        """(n, 3) ``object.centroid`` of the object at ``scale`` (float64)."""
        points, _ = obj.sample_points(self.cfg.object_points, seed=self.cfg.seed, scale=float(scale))
        return self._offsets(torch.as_tensor(points, dtype=torch.float64)[None])[0]
