"""Watertight remeshing of meshes that hole filling cannot close.

Scanned and CAD meshes often have holes with several boundary loops, non-planar rims or overlapping shells
(three of the ContactDB objects do). Inside tests, SDF grids and physics need a closed surface, so such a mesh
is replaced by the zero level set of a signed distance whose magnitude is the exact distance to the original
triangles and whose sign comes from the *generalised winding number* (Jacobson et al. 2013: the solid angle the surface
subtends at a point, over 4 pi; about 1 inside, 0 outside, and well defined for open surfaces and overlapping
shells: it decides how a hole is capped), exact in a band around the surface and interpolated from a grid twice
as coarse elsewhere. The level set is meshed by manifold3d's marching tetrahedra, which always
returns a closed 2-manifold.

The result records how far the new surface lies from the original, so a caller can refuse a repair that
moved the surface too much.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: bump when the algorithm changes: cached results of another version are not reused
REMESH_VERSION = 2

__all__ = ["REMESH_VERSION", "RemeshResult", "remesh_watertight", "cached_remesh_watertight"]


@dataclasses.dataclass
class RemeshResult:
    """A watertight replacement of a mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, outward-facing, closed 2-manifold
    edge_length : float
        The target edge length (metres) of the level-set mesher.
    max_distance_m, mean_distance_m : float
        Distance from points sampled on the new surface to the original triangles (how far the repair moved
        the surface; holes that were capped count too).
    """

    vertices: np.ndarray
    faces: np.ndarray
    edge_length: float
    max_distance_m: float
    mean_distance_m: float
    method: str = "winding-number signed distance, manifold3d level set"

    def describe(self) -> str:
        return (
            f"remeshed watertight ({self.method}, edge {self.edge_length * 1000:.2f} mm): the new surface lies "
            f"within {self.max_distance_m * 1000:.2f} mm of the original (mean {self.mean_distance_m * 1000:.3f} mm)"
        )


def remesh_watertight(
    vertices: np.ndarray, faces: np.ndarray, edge_length: float | None = None, samples: int = 10000
) -> RemeshResult:
    """A closed 2-manifold approximating the solid a (possibly open) mesh bounds.

    Parameters
    ----------
    vertices, faces
        The original mesh (metres).
    edge_length
        Target edge length; default: the largest extent / 64 (about 2-3 mm for hand-sized objects).
    samples
        Points sampled on the result to measure its distance to the original.

    Returns
    -------
    RemeshResult

    Raises
    ------
    ValueError
        When the mesh bounds no volume (the winding number is below 1/2 everywhere).
    """
    import manifold3d

    from .mesh_query import MeshQuery
    from .sampling import sample_mesh_points

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    lo, hi = v.min(0), v.max(0)
    e = float(edge_length or (hi - lo).max() / 64.0)
    grid, origin = _signed_distance_grid(v, f, e)
    bounds = [*(lo - 2 * e).tolist(), *(hi + 2 * e).tolist()]
    # marching tetrahedra puts vertices on a grid finer than needed on flat parts: merge them back within a
    # tenth of the edge length
    mesh = manifold3d.Manifold.level_set(_trilinear(grid, origin, e), bounds, e).simplify(0.1 * e).to_mesh()
    rv = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    rf = np.asarray(mesh.tri_verts, dtype=np.int64)
    if len(rf) == 0:  # pragma: no cover - excluded by the volume check above
        raise ValueError("the level set is empty")
    p, _, _ = sample_mesh_points(rv, rf, samples, 0)
    d = MeshQuery(v, f).distance(p)
    return RemeshResult(rv, rf, e, float(d.max()), float(d.mean()))


def _signed_distance_grid(v: np.ndarray, f: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The signed distance of the solid ``(v, f)`` bounds (positive inside, manifold3d's convention) on a
    regular grid of spacing ``h`` reaching 3 cells beyond the mesh, clamped to 3 cells.

    Parameters
    ----------
    v, f : ndarray
        (V, 3) vertices (metres) and (F, 3) faces.
    h : float
        The grid spacing (the mesher's edge length).

    Returns
    -------
    grid : ndarray
        (nx, ny, nz) signed distances.
    origin : ndarray
        (3,) the position of ``grid[0, 0, 0]``.

    Raises
    ------
    ValueError
        When the mesh bounds no volume.
    """
    import torch
    from scipy import ndimage
    from scipy.spatial import cKDTree

    from .mesh_query import point_triangle_distance, winding_number
    from .sampling import sample_mesh_points, triangle_areas

    lo, hi = v.min(0), v.max(0)
    lo_g = lo - 3 * h
    n = np.ceil((hi - lo + 6 * h) / h).astype(int) + 1  # (3,) grid points per axis
    axes = [lo_g[k] + h * np.arange(n[k]) for k in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)  # (N, 3)
    tris = torch.as_tensor(v[f])  # (F, 3, 3)

    # 1. the winding number on a grid twice as coarse (it is smooth away from the surface)
    cpts = np.stack(np.meshgrid(*[a[::2] for a in axes], indexing="ij"), -1)  # (n/2, 3)
    cw = winding_number(torch.as_tensor(cpts.reshape(-1, 3)), tris).numpy().reshape(cpts.shape[:3])
    idx = np.stack(np.meshgrid(*[np.arange(k) / 2.0 for k in n], indexing="ij"), 0).reshape(3, -1)
    w = ndimage.map_coordinates(cw, idx, order=1, mode="nearest")  # (N,) trilinear
    inside = w > 0.5
    # 2. in a band of 3 cells around the surface: exact distances, and the winding number at each point (the side
    # of the nearest triangle is not enough: overlapping shells, as scans often have, make it wrong)
    dense, _, _ = sample_mesh_points(v, f, max(20000, int(40 * float(triangle_areas(v[f]).sum()) / h**2)), 0)
    near = np.flatnonzero(cKDTree(dense).query(pts, distance_upper_bound=3 * h)[0] < 3 * h)
    d = point_triangle_distance(torch.as_tensor(pts[near]), tris)[0].numpy()
    inside[near] = winding_number(torch.as_tensor(pts[near]), tris).numpy() > 0.5
    if not inside.any():
        raise ValueError("the mesh bounds no volume (its winding number is below 1/2 everywhere)")
    mag = np.full(len(pts), 3.0 * h)
    mag[near] = np.minimum(d, 3.0 * h)
    sdf = np.where(inside, 1.0, -1.0) * mag  # (N,) positive inside
    return sdf.reshape(tuple(n)), lo_g


def _trilinear(grid: np.ndarray, origin: np.ndarray, h: float):
    """``field(x, y, z) -> float``: ``grid`` (nx, ny, nz, spacing ``h``, first point at ``origin``) interpolated
    trilinearly, clamped at its border (plain floats: manifold3d calls it once per point)."""
    n = grid.shape
    flat = grid.ravel().tolist()
    sx, sy = int(n[1] * n[2]), int(n[2])
    nx, ny, nz = (int(k) - 2 for k in n)
    ox, oy, oz = (float(c) for c in origin)

    def field(x: float, y: float, z: float) -> float:
        u, w, t = (x - ox) / h, (y - oy) / h, (z - oz) / h
        i, j, k = min(max(int(u), 0), nx), min(max(int(w), 0), ny), min(max(int(t), 0), nz)
        fu, fw, ft = u - i, w - j, t - k
        b = i * sx + j * sy + k
        c00 = flat[b] * (1 - ft) + flat[b + 1] * ft
        c01 = flat[b + sy] * (1 - ft) + flat[b + sy + 1] * ft
        c10 = flat[b + sx] * (1 - ft) + flat[b + sx + 1] * ft
        c11 = flat[b + sx + sy] * (1 - ft) + flat[b + sx + sy + 1] * ft
        return (c00 * (1 - fw) + c01 * fw) * (1 - fu) + (c10 * (1 - fw) + c11 * fw) * fu

    return field


def cached_remesh_watertight(
    vertices: np.ndarray, faces: np.ndarray, edge_length: float | None = None
) -> RemeshResult:
    """:func:`remesh_watertight`, kept in the cache folder (``cache_dir("remesh")``) keyed by the mesh's bytes."""
    import hashlib
    import io
    import json

    from ..files import atomic_write_bytes, cache_dir

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.sha256(v.tobytes() + f.tobytes() + f"{edge_length}:{REMESH_VERSION}".encode()).hexdigest()[
        :32
    ]
    path = cache_dir("remesh") / f"{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            info = json.loads(str(z["info"]))
            return RemeshResult(z["vertices"], z["faces"], **info)
    r = remesh_watertight(v, f, edge_length)
    info = {k: getattr(r, k) for k in ("edge_length", "max_distance_m", "mean_distance_m", "method")}
    buf = io.BytesIO()
    np.savez(buf, vertices=r.vertices, faces=r.faces, info=json.dumps(info))
    atomic_write_bytes(path, buf.getvalue())
    return r
