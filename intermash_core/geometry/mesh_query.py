"""Exact point queries against triangle meshes: distance to the surface, inside tests, penetration depth.

Objects may be unions of watertight parts (e.g. convex decompositions): a point is inside the object when
it is inside any part, and its depth is its distance to the surface of the part it is deepest in.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["point_triangle_distance", "closest_points_on_triangles", "winding_number", "MeshQuery"]


def winding_number(points: torch.Tensor, tris: torch.Tensor, chunk: int = 512) -> torch.Tensor:
    """Generalised winding number of a triangle soup at each point (1 inside a closed surface, 0 outside).

    Sum of signed solid angles (Van Oosterom and Strackee 1983), divided by 4 pi; exact, deterministic and robust
    to small holes. Shapes: points (N, 3), tris (F, 3, 3) -> (N,).
    """
    out = []
    tris = tris.to(points)
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, None, :]  # (n, 1, 1, 3)
        v = tris[None] - p  # (n, F, 3, 3)
        a, b, c = v[:, :, 0], v[:, :, 1], v[:, :, 2]
        la, lb, lc = a.norm(dim=-1), b.norm(dim=-1), c.norm(dim=-1)
        det = (a * torch.linalg.cross(b, c)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
        out.append(torch.atan2(det, den).sum(-1) / (2 * np.pi))
    return torch.cat(out) if out else torch.zeros(0, dtype=points.dtype)


def point_triangle_distance(
    points: torch.Tensor,
    tris: torch.Tensor,
    chunk: int = 2048,
    k: int = 24,
    max_distance: float | None = None,
):
    """Exact unsigned distance from points to a triangle set.

    Candidate triangles are pruned exactly with bounding spheres: a triangle with centre c and radius r is at
    least ``|p - c| - r`` away, so only the ``k`` triangles with the smallest such bound are tested, and a point
    whose best exact distance exceeds the next bound is re-tested against 8x as many (until none is left or
    every triangle was tested): the result is exact.

    With ``max_distance``, only distances up to it are wanted: a point every triangle's bound puts farther is
    not tested, and a point farther than ``max_distance`` gets ``inf``, a NaN closest point and face -1. Every
    distance at most ``max_distance`` is the same, to the bit, as without it.

    Parameters
    ----------
    points : Tensor
        (N, 3).
    tris : Tensor
        (F, 3, 3) triangle vertices.

    Returns
    -------
    dist : Tensor
        (N,) distance to the nearest triangle.
    closest : Tensor
        (N, 3) nearest surface point.
    face : Tensor
        (N,) index of the nearest triangle.
    """
    tris = tris.to(points)
    F = tris.shape[0]
    if F <= BRUTE_FORCE_FACES:  # small meshes: testing every triangle is cheaper than pruning
        return _beyond(*_brute_force(points, tris), max_distance)
    centre = tris.mean(1)  # (F, 3)
    radius = (tris - centre[:, None]).norm(dim=-1).amax(1)  # (F,)
    k = min(k, F)
    out_d, out_c, out_f = [], [], []
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk]  # (n, 3)
        lb = torch.cdist(p, centre) - radius  # (n, F) lower bounds
        d = torch.full((len(p),), float("inf"), dtype=p.dtype, device=p.device)
        c = torch.zeros_like(p)
        f = torch.zeros(len(p), dtype=torch.long, device=p.device)
        todo = torch.arange(len(p), device=p.device)
        if max_distance is not None:  # every triangle farther than wanted: nothing to test
            todo = todo[lb.amin(1) <= max_distance]
        kk = k
        while len(todo):
            # test the kk triangles of smallest bound; a point whose best exact distance exceeds the next bound
            # might have a nearer pruned triangle: test it again with 8x as many (exact, ends at kk = F)
            lbk, idx = torch.topk(lb[todo], min(kk + 1, F), dim=1, largest=False)
            cand = idx[:, :kk]  # (m, kk)
            step = max(1, 262144 // kk)
            for r0 in range(0, len(todo), step):
                ids = todo[r0 : r0 + step]
                t = tris[cand[r0 : r0 + step]]  # (m, kk, 3, 3)
                pr = p[ids][:, None]  # (m, 1, 3)
                cp = _closest_on_triangles(
                    pr, t[:, :, 0], t[:, :, 1], t[:, :, 2], t[:, :, 1] - t[:, :, 0], t[:, :, 2] - t[:, :, 0]
                )
                d2 = ((cp - pr) ** 2).sum(-1)  # (m, kk)
                j = d2.argmin(1)
                d[ids] = d2.gather(1, j[:, None])[:, 0].clamp_min(0).sqrt()
                c[ids] = cp[torch.arange(len(j)), j]
                f[ids] = cand[r0 : r0 + step].gather(1, j[:, None])[:, 0]
            if kk >= F:
                break
            again = d[todo] > lbk[:, kk]
            if max_distance is not None:  # the pruned triangles are all farther than wanted
                again &= lbk[:, kk] <= max_distance
            todo = todo[again]
            kk = min(F, 8 * kk)
        out_d.append(d)
        out_c.append(c)
        out_f.append(f)
    return _beyond(torch.cat(out_d), torch.cat(out_c), torch.cat(out_f), max_distance)


def _beyond(d, c, f, max_distance):
    """Mark the points farther than ``max_distance`` (``None``: none): distance inf, closest NaN, face -1."""
    if max_distance is None:
        return d, c, f
    far = d > max_distance
    d, c, f = d.clone(), c.clone(), f.clone()  # (N,), (N, 3), (N,)
    d[far], c[far], f[far] = float("inf"), float("nan"), -1
    return d, c, f


#: meshes with at most this many triangles are searched exhaustively (a box). Pruning wins from ~20 triangles
#: on: 1.7x at 80 triangles and 5,000 points, 8.6x at 1,280, 14x at 2,760 (one CPU thread, float64)
BRUTE_FORCE_FACES = 16


def _brute_force(points: torch.Tensor, tris: torch.Tensor):
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    ab, ac = b - a, c - a
    step = max(1, 262144 // len(tris))
    out_d, out_c, out_f = [], [], []
    for s in range(0, len(points), step):
        p = points[s : s + step, None]  # (n, 1, 3)
        cp = _closest_on_triangles(p, a, b, c, ab, ac)  # (n, F, 3)
        d2 = ((cp - p) ** 2).sum(-1)  # (n, F)
        f = d2.argmin(1)
        out_f.append(f)
        out_d.append(d2.gather(1, f[:, None])[:, 0].clamp_min(0).sqrt())
        out_c.append(cp[torch.arange(len(f)), f])
    if not out_d:
        z = points.new_zeros(0)
        return z, points.new_zeros(0, 3), torch.zeros(0, dtype=torch.long)
    return torch.cat(out_d), torch.cat(out_c), torch.cat(out_f)


def closest_points_on_triangles(points, tris):
    """The closest point of each triangle to each point (Ericson, Real-Time Collision Detection, 5.1.5).

    Parameters
    ----------
    points : Tensor or ndarray
        (..., 3) points.
    tris : Tensor or ndarray
        (..., 3, 3) triangles (vertex-major), broadcast against ``points``: (M, 3) with (M, 3, 3) pairs them,
        (n, 1, 3) with (F, 3, 3) gives every point against every triangle.

    Returns
    -------
    Tensor or ndarray
        (..., 3) closest points, a NumPy array when both inputs are NumPy arrays.
    """
    as_numpy = isinstance(points, np.ndarray) and isinstance(tris, np.ndarray)
    p, t = torch.as_tensor(points), torch.as_tensor(tris)
    a, b, c = t[..., 0, :], t[..., 1, :], t[..., 2, :]
    res = _closest_on_triangles(p, a, b, c, b - a, c - a)
    return res.numpy() if as_numpy else res


def _closest_on_triangles(p, a, b, c, ab, ac):
    """Closest points on each triangle to each point, with the edges ``ab``, ``ac`` given (see
    :func:`closest_points_on_triangles`)."""
    ap = p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp_ = p - c
    d5, d6 = (ab * cp_).sum(-1), (ac * cp_).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    eps = 1e-30
    denom = (va + vb + vc).clamp_min(eps)
    v = vb / denom
    w = vc / denom
    res = a + ab * v[..., None] + ac * w[..., None]  # interior
    # edge regions
    t_ab = (d1 / (d1 - d3).clamp_min(eps))[..., None]
    res = torch.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + t_ab * ab, res)
    t_ac = (d2 / (d2 - d6).clamp_min(eps))[..., None]
    res = torch.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + t_ac * ac, res)
    t_bc = ((d4 - d3) / ((d4 - d3) + (d5 - d6)).clamp_min(eps))[..., None]
    res = torch.where(((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0))[..., None], b + t_bc * (c - b), res)
    # vertex regions
    res = torch.where(((d1 <= 0) & (d2 <= 0))[..., None], a.expand_as(res), res)
    res = torch.where(((d3 >= 0) & (d4 <= d3))[..., None], b.expand_as(res), res)
    res = torch.where(((d6 >= 0) & (d5 <= d6))[..., None], c.expand_as(res), res)
    return res


class MeshQuery:
    """Inside tests and distances for one object mesh (vertices in metres)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        import trimesh

        mesh = trimesh.Trimesh(
            np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=False
        )
        self.mesh = mesh
        parts = [p for p in mesh.split(only_watertight=False) if len(p.faces) >= 4] or [mesh]
        self.parts = parts
        self.watertight = all(p.is_watertight for p in parts)
        self._tris = torch.as_tensor(np.array(mesh.triangles), dtype=torch.float64)
        self._part_tris = [torch.as_tensor(np.array(p.triangles), dtype=torch.float64) for p in parts]
        # convex parts get an exact half-space inside test; the others a fixed-direction ray majority vote
        self._planes = []
        for p in parts:
            hull = p.convex_hull
            convex = p.is_watertight and abs(hull.volume - p.volume) <= 1e-3 * max(hull.volume, 1e-12)
            if convex:
                n = np.asarray(hull.face_normals)
                off = np.einsum("fd,fd->f", n, np.asarray(hull.triangles)[:, 0])
                self._planes.append((n, off))
            else:
                self._planes.append(None)

    #: fixed ray directions for the inside test of non-convex parts (majority of three; deterministic)
    RAY_DIRECTIONS = (
        (0.4395064455, 0.617598629942, 0.652231566745),
        (-0.7236, 0.2751, 0.6331),
        (0.1541, -0.8866, 0.4361),
    )

    def _inside_part(self, k: int, pts: np.ndarray) -> np.ndarray:
        planes = self._planes[k]
        if planes is not None:
            n, off = planes
            return np.all(pts @ n.T - off <= 0.0, axis=1)
        from trimesh.ray.ray_util import contains_points

        part = self.parts[k]
        votes = sum(
            contains_points(part.ray, pts, check_direction=np.asarray(d) / np.linalg.norm(d)).astype(int)
            for d in self.RAY_DIRECTIONS
        )
        return votes >= 2

    def closest(self, points: np.ndarray, max_distance: float | None = None):
        """``(distance (N,), closest point (N, 3), outward face normal there (N, 3))``.

        With ``max_distance``, points farther than it get distance ``inf`` and NaN closest points and normals
        (see :func:`point_triangle_distance`); the others are unchanged.
        """
        d, c, f = point_triangle_distance(
            torch.as_tensor(np.array(points), dtype=torch.float64), self._tris, max_distance=max_distance
        )
        f = f.numpy()
        normal = np.asarray(self.mesh.face_normals)[np.maximum(f, 0)]  # (N, 3)
        normal[f < 0] = np.nan
        return d.numpy(), c.numpy(), normal

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) unsigned distance to the surface."""
        d, _, _ = point_triangle_distance(torch.as_tensor(np.array(points), dtype=torch.float64), self._tris)
        return d.numpy()

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) True where a point is inside any part (deterministic)."""
        pts = np.asarray(points, dtype=np.float64)
        inside = np.zeros(len(pts), dtype=bool)
        for k, p in enumerate(self.parts):
            lo, hi = p.bounds
            cand = np.where(np.all((pts >= lo) & (pts <= hi), axis=1) & ~inside)[0]
            if len(cand):
                inside[cand[self._inside_part(k, pts[cand])]] = True
        return inside

    def penetration_depth(self, points: np.ndarray) -> np.ndarray:
        """(N,) depth of each point inside the object (0 outside), in metres: its distance to the surface of the
        part it lies deepest in."""
        pts = np.asarray(points, dtype=np.float64)
        depth = np.zeros(len(pts))
        for k, (p, tris) in enumerate(zip(self.parts, self._part_tris)):
            lo, hi = p.bounds
            cand = np.where(np.all((pts >= lo) & (pts <= hi), axis=1))[0]
            if len(cand) == 0:
                continue
            ins = cand[self._inside_part(k, pts[cand])]
            if len(ins) == 0:
                continue
            d, _, _ = point_triangle_distance(torch.as_tensor(pts[ins].copy()), tris)
            depth[ins] = np.maximum(depth[ins], d.numpy())
        return depth

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance to the surface, negative inside."""
        d = self.distance(points)
        return np.where(self.contains(points), -d, d)
