"""Deterministic point sets: Fibonacci spheres, farthest-point sampling."""

from __future__ import annotations

import numpy as np

__all__ = ["fibonacci_sphere", "farthest_point_sampling"]


def fibonacci_sphere(n: int, radius: float = 1.0) -> np.ndarray:
    """(n, 3) points spread evenly over a sphere (golden-angle spiral), always the same for the same ``n``.

    Point i has z = 1 - (2 i + 1) / n and azimuth i * pi * (3 - sqrt 5).
    """
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def farthest_point_sampling(points: np.ndarray, k: int, start: int | None = None) -> np.ndarray:
    """Indices of ``k`` farthest-point samples of (N, 3) ``points`` (deterministic; starts at ``start`` or the point
    nearest the centroid)."""
    pts = np.asarray(points, dtype=np.float64)
    if start is None:
        start = int(np.argmin(((pts - pts.mean(0)) ** 2).sum(1)))
    idx = [start]
    d = ((pts - pts[start]) ** 2).sum(1)
    for _ in range(1, min(k, len(pts))):
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, ((pts - pts[i]) ** 2).sum(1))
    return np.asarray(idx, dtype=np.int64)
