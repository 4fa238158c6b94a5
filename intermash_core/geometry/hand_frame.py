"""The canonical frame of a hand: where every representation places the template hand relative to its anchors."""

from __future__ import annotations

import numpy as np
import torch

from ..interfaces.embodiment import KEYPOINT_NAMES

__all__ = ["canonical_frame", "canonical_pose"]


def canonical_frame(hand, points: np.ndarray) -> np.ndarray:
    """(4, 4) base -> canonical: origin at the template surface centroid, z = palm normal, y = wrist -> middle base."""
    with torch.no_grad():
        kp = hand.keypoints(hand.template_q[None].to(hand.dtype))[0].double().numpy()
    z = hand.palm_normal.double().numpy()
    z = z / np.linalg.norm(z)
    names = list(KEYPOINT_NAMES)
    mask = hand.keypoint_mask.numpy()
    base = next(f"{f}_base" for f in ("middle", "index", "ring", "thumb") if mask[names.index(f"{f}_base")])
    y = kp[names.index(base)] - kp[0]
    y = y - (y @ z) * z
    y = y / max(np.linalg.norm(y), 1e-9)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])
    T[:3, 3] = -T[:3, :3] @ points.mean(0)
    return T


def canonical_pose(hand, n_samples: int = 16384, seed: int = 0) -> np.ndarray:
    """(4, 4) root pose that places the template hand in its canonical frame.

    :func:`canonical_frame` maps base-link coordinates to canonical ones, so it is that root pose; computed from
    ``n_samples`` surface samples at the template pose (deterministic by ``seed``)."""
    s = hand.surface_samples(n_samples, seed=seed)
    with torch.no_grad():
        pts = hand.surface_points(hand.template_q[None].to(hand.dtype), s)[0].double().numpy()
    return canonical_frame(hand, pts)
