"""Deterministic point sets: area-weighted surface samples, Fibonacci spheres, farthest-point sampling.

The single home of area-weighted surface sampling: hands (link meshes), objects, controls and grasp-synthesis
initialisation all call :func:`sample_surface`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "triangle_areas",
    "sample_surface",
    "sample_mesh_points",
    "fibonacci_sphere",
    "farthest_point_sampling",
]


def triangle_areas(triangles: np.ndarray) -> np.ndarray:
    """(F, 3, 3) triangle vertices -> (F,) float64 areas."""
    t = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def sample_surface(
    triangles: list[np.ndarray], n: int, seed: int | np.random.Generator = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted samples over one or several triangle meshes (deterministic by ``seed``).

    Parameters
    ----------
    triangles : list of ndarray
        Per mesh, its (F_i, 3, 3) triangle vertices.
    n : int
        Number of samples.
    seed : int or numpy Generator

    Returns
    -------
    mesh_index : ndarray
        (n,) int64, which mesh each sample lies on.
    face_index : ndarray
        (n,) int64, the face of that mesh.
    barycentric : ndarray
        (n, 3) float64 barycentric coordinates on that face.
    points : ndarray
        (n, 3) float64.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    tris = [np.asarray(t, dtype=np.float64).reshape(-1, 3, 3) for t in triangles]
    areas = np.concatenate([triangle_areas(t) for t in tris])
    owners = np.concatenate([np.full(len(t), i, dtype=np.int64) for i, t in enumerate(tris)])
    local_face = np.concatenate([np.arange(len(t), dtype=np.int64) for t in tris])
    pick = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.random(n), rng.random(n)
    su = np.sqrt(u)
    bary = np.stack([1 - su, su * (1 - v), su * v], axis=1)  # (n, 3)
    mesh_index, face_index = owners[pick], local_face[pick]
    points = np.empty((n, 3))
    for i, t in enumerate(tris):
        sel = mesh_index == i
        if sel.any():
            points[sel] = np.einsum("kj,kjd->kd", bary[sel], t[face_index[sel]])
    return mesh_index, face_index, bary, points


def sample_mesh_points(
    vertices: np.ndarray, faces: np.ndarray, n: int, seed: int | np.random.Generator = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted points on one mesh with their face normals: ``(points (n, 3), normals (n, 3), faces (n,))``."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]  # (F, 3, 3)
    _, face, _, pts = sample_surface([tri], n, seed)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True).clip(1e-300)
    return pts, nrm[face], face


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
