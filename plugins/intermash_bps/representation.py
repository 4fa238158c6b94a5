"""The ``bps`` representation (Prokudin et al. 2019) on InterMASH's anchors, for the representation ablation.

Per anchor: the offset from the anchor to the nearest hand surface point (3 floats, generated) and to the
nearest object surface point (3 floats, condition). Decoding gives one point per anchor and side.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import torch

from intermash_core.dtypes import torch_dtype
from intermash_core.geometry.sampling import fibonacci_sphere
from intermash_core.interfaces import (
    DecodedGeometry,
    EncodedTokens,
    FeatureGroup,
    Representation,
    TokenLayout,
)
from intermash_core.types import GraspBatch, ObjectMesh

__all__ = ["BPSConfig", "BPS"]


@dataclasses.dataclass
class BPSConfig:
    """Options of the ``bps`` representation."""

    n_anchors: int = 128
    radius: float = 0.2
    hand_points: int = 16384  # dense hand samples searched for the nearest point
    object_points: int = 16384
    batch_size: int = 64
    device: str = "cpu"
    dtype: str = "float32"
    seed: int = 0


class BPS(Representation):
    name = "bps"

    def __init__(self, cfg: BPSConfig | None = None):
        self.cfg = cfg or BPSConfig()
        self.anchors = torch.as_tensor(
            fibonacci_sphere(self.cfg.n_anchors, self.cfg.radius), dtype=torch.float64
        )
        self.device = torch.device(self.cfg.device)
        self.dtype = torch_dtype(self.cfg.dtype, "representation 'bps'")
        self._layout = TokenLayout(
            self.cfg.n_anchors,
            (
                FeatureGroup("hand.offset", 0, 3, "m", "generated", "anchor -> nearest hand surface point"),
                FeatureGroup(
                    "object.offset", 3, 6, "m", "condition", "anchor -> nearest object surface point"
                ),
            ),
            tuple(map(tuple, self.anchors.tolist())),
        )
        self._objects: dict = {}

    @property
    def layout(self) -> TokenLayout:
        return self._layout

    def _nearest(self, points: torch.Tensor) -> torch.Tensor:
        """(B, P, 3) -> (B, n, 3) offsets from each anchor to its nearest point."""
        a = self.anchors.to(points)
        d = torch.cdist(a[None].expand(points.shape[0], -1, -1), points)  # (B, n, P)
        idx = d.argmin(-1)
        return torch.gather(points, 1, idx[..., None].expand(-1, -1, 3)) - a

    def encode(
        self, hand, grasps: GraspBatch, objects: Mapping[str, ObjectMesh], *, progress=None
    ) -> EncodedTokens:
        h = hand.to(device=self.device, dtype=self.dtype)
        s = h.surface_samples(self.cfg.hand_points, seed=self.cfg.seed)
        N = len(grasps)
        tokens = torch.zeros(N, self.cfg.n_anchors, 6, dtype=torch.float64)
        for start in range(0, N, self.cfg.batch_size):
            sl = slice(start, min(N, start + self.cfg.batch_size))
            q = torch.as_tensor(grasps.joints[sl], dtype=self.dtype, device=self.device)
            root = torch.as_tensor(grasps.root_pose[sl], dtype=self.dtype, device=self.device)
            with torch.no_grad():
                tokens[sl, :, :3] = self._nearest(h.surface_points(q, s, root)).double().cpu()
            for i in range(sl.start, sl.stop):
                key = (grasps.object_ids[i], float(grasps.object_scales[i]))
                if key not in self._objects:
                    pts, _ = objects[key[0]].sample_points(
                        self.cfg.object_points, seed=self.cfg.seed, scale=key[1]
                    )
                    self._objects[key] = self._nearest(torch.as_tensor(pts)[None])[0]
                tokens[i, :, 3:] = self._objects[key]
            if progress is not None:
                progress(sl.stop, N)
        return EncodedTokens(tokens, torch.zeros(N, dtype=torch.float64))

    def condition_tokens(self, obj, scale: float = 1.0) -> torch.Tensor:
        """(n, 3) anchor -> nearest object surface point offsets."""
        pts, _ = obj.sample_points(self.cfg.object_points, seed=self.cfg.seed, scale=float(scale))
        return self._nearest(torch.as_tensor(pts, dtype=torch.float64)[None])[0]

    def template_tokens(self, hand) -> torch.Tensor:
        """(n, 3) anchor -> nearest hand surface point offsets of the template hand at its canonical pose."""
        from intermash_core.geometry.hand_frame import canonical_pose

        h = hand.to(dtype="float64")
        T = torch.as_tensor(canonical_pose(h), dtype=torch.float64)[None]
        s = h.surface_samples(self.cfg.hand_points, seed=self.cfg.seed)
        with torch.no_grad():
            pts = h.surface_points(h.template_q[None], s, T)  # (1, P, 3)
        return self._nearest(pts)[0].double()

    def decode(self, tokens: torch.Tensor, resolution: int = 64, hand=None) -> DecodedGeometry:
        a = self.anchors.to(tokens)
        hp = (a + tokens[..., 0:3])[..., None, :]  # (N, n, 1, 3): one point per anchor
        op = (a + tokens[..., 3:6])[..., None, :]
        valid = torch.ones(hp.shape[:-1], dtype=torch.bool, device=tokens.device)
        return DecodedGeometry(hp, valid, op, valid.clone(), None)
