"""Signed distance grids of objects, sampled differentiably with trilinear interpolation.

Exact point-triangle distances (and inside tests) near the surface, Euclidean distance transforms of the
inside/outside voxels further away; negative inside. Built once per object mesh and cached in the cache folder.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import torch

__all__ = ["SdfGrid", "SdfStack", "SdfBank", "build_sdf_grid"]


@dataclasses.dataclass
class SdfGrid:
    """A signed distance field on a regular grid.

    Attributes
    ----------
    values : Tensor
        (R, R, R) signed distance (m) at grid nodes, indexed [x, y, z].
    lo, hi : Tensor
        (3,) grid bounds (m).
    """

    values: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor

    def to(self, device=None, dtype=None) -> SdfGrid:
        return SdfGrid(
            self.values.to(device=device, dtype=dtype),
            self.lo.to(device=device, dtype=dtype),
            self.hi.to(device=device, dtype=dtype),
        )

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance at (..., 3) points -> (...); outside the grid, the distance to the grid box is added."""
        stack = SdfStack(self.values[None], self.lo[None], self.hi[None])
        return stack(points.reshape(1, -1, 3)).reshape(points.shape[:-1])


@dataclasses.dataclass
class SdfStack:
    """The SDF grids of K objects (one resolution), sampled in one call: object k's points against grid k.

    Attributes
    ----------
    values : Tensor
        (K, R, R, R) signed distances at grid nodes, indexed [k, x, y, z].
    lo, hi : Tensor
        (K, 3) grid bounds per object (m).
    """

    values: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor

    def __post_init__(self) -> None:
        # grid_sample reads (x, y, z) coordinates as (W, H, D) = (last, middle, first) dims: keep a [k, z, y, x]
        # copy so points need no reordering
        self._zyx = self.values.permute(0, 3, 2, 1).contiguous()[:, None]  # (K, 1, Z, Y, X)

    @staticmethod
    def stack(grids: list[SdfGrid]) -> SdfStack:
        """Stack grids of the same resolution (raises ``ValueError`` naming the resolutions otherwise)."""
        shapes = {tuple(g.values.shape) for g in grids}
        if len(shapes) != 1:
            raise ValueError(f"SDF grids of different resolutions cannot be stacked: {sorted(shapes)}")
        return SdfStack(
            torch.stack([g.values for g in grids]),
            torch.stack([g.lo for g in grids]),
            torch.stack([g.hi for g in grids]),
        )

    def __len__(self) -> int:
        return int(self.values.shape[0])

    def to(self, device=None, dtype=None) -> SdfStack:
        return SdfStack(
            self.values.to(device=device, dtype=dtype),
            self.lo.to(device=device, dtype=dtype),
            self.hi.to(device=device, dtype=dtype),
        )

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance of (K, ..., 3) points, object k's against grid k -> (K, ...).

        Trilinear interpolation inside the grid; outside it, the distance to the grid box is added (a lower
        bound that keeps the gradient pointing back toward the object). Differentiable in ``points``.
        """
        K = points.shape[0]
        if K != len(self):
            raise ValueError(f"points for {K} objects, but the stack holds {len(self)} grids")
        shape = points.shape[:-1]
        p = points.reshape(K, -1, 3)  # (K, P, 3)
        lo, hi = self.lo.to(p)[:, None], self.hi.to(p)[:, None]  # (K, 1, 3)
        u = (p - lo) / (hi - lo) * 2 - 1  # (K, P, 3) in [-1, 1] inside the grid
        v = torch.nn.functional.grid_sample(
            self._zyx.to(p),
            u.reshape(K, 1, 1, -1, 3),
            mode="bilinear",
            padding_mode="border",
            align_corners=True,
        )  # (K, 1, 1, 1, P)
        outside = (torch.clamp(p - hi, min=0) + torch.clamp(lo - p, min=0)).norm(dim=-1)  # (K, P)
        return (v.reshape(K, -1) + outside).reshape(shape)


def build_sdf_grid(
    vertices: np.ndarray, faces: np.ndarray, resolution: int = 64, margin: float = 0.04
) -> SdfGrid:
    """Build (or load from the cache) the SDF grid of a mesh over its bounds plus ``margin`` metres."""
    from scipy import ndimage

    from ..files import atomic_write_bytes, cache_dir
    from .mesh_query import MeshQuery

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.sha256(v.tobytes() + f.tobytes() + f"{resolution}:{margin}:1".encode()).hexdigest()[:32]
    path = cache_dir("sdf") / f"{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            return SdfGrid(torch.as_tensor(z["values"]), torch.as_tensor(z["lo"]), torch.as_tensor(z["hi"]))
    lo = v.min(0) - margin
    hi = v.max(0) + margin
    axes = [np.linspace(lo[k], hi[k], resolution) for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([X, Y, Z], -1).reshape(-1, 3)
    q = MeshQuery(v, f)
    inside = q.contains(pts).reshape(X.shape)
    spacing = (hi - lo) / (resolution - 1)
    d_out = ndimage.distance_transform_edt(~inside, sampling=spacing)
    d_in = ndimage.distance_transform_edt(inside, sampling=spacing)
    sdf = np.where(inside, -d_in, d_out)
    # exact distances in a shell around the surface (where contacts and penetration are measured)
    shell = np.abs(sdf) <= 3.0 * spacing.max()
    idx = np.where(shell.reshape(-1))[0]
    if len(idx):
        d = q.distance(pts[idx])
        flat = sdf.reshape(-1)
        flat[idx] = np.where(inside.reshape(-1)[idx], -d, d)
        sdf = flat.reshape(X.shape)
    import io

    buf = io.BytesIO()
    np.savez(buf, values=sdf, lo=lo, hi=hi)
    atomic_write_bytes(path, buf.getvalue())
    return SdfGrid(torch.as_tensor(sdf), torch.as_tensor(lo), torch.as_tensor(hi))


class SdfBank:
    """SDF grids of a set of objects, built once per object, gathered per grasp into an :class:`SdfStack`.

    Parameters
    ----------
    objects : mapping
        Object id -> mesh (``vertices``, ``faces``), e.g. an object set.
    ids : list of str
        The objects needed (duplicates are fine; each grid is built once).
    resolution : int
        Grid nodes per axis.
    """

    def __init__(self, objects, ids, resolution: int = 32):
        self.ids = sorted(set(ids))
        self.pos = {o: i for i, o in enumerate(self.ids)}
        grids = [
            build_sdf_grid(objects[o].vertices, objects[o].faces, resolution=resolution) for o in self.ids
        ]
        self.bank = SdfStack.stack(grids) if grids else None  # (K, R, R, R)

    def stack(self, object_ids, device=None, dtype=torch.float32) -> SdfStack:
        """The grids of ``object_ids`` (B,), one per row (a ``KeyError`` names ids the bank does not hold)."""
        unknown = sorted({o for o in object_ids if o not in self.pos})
        if unknown:
            raise KeyError(f"no SDF grid for objects {unknown[:5]}; known: {self.ids[:5]}...")
        idx = torch.as_tensor([self.pos[o] for o in object_ids], dtype=torch.long)
        b = self.bank
        return SdfStack(b.values[idx], b.lo[idx], b.hi[idx]).to(device=device, dtype=dtype)
