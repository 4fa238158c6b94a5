"""Convex shape primitives (every link of a built-in hand is one or a few of them)."""

from __future__ import annotations

import math

import numpy as np
import trimesh


def _sphere_pts(c, r, n=96):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    d = np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)
    return np.asarray(c, dtype=float) + r * d


def hull_of_spheres(centres, radii, n=96) -> trimesh.Trimesh:
    """Convex hull of spheres (a capsule for two equal spheres; a rounded slab for four or more)."""
    if np.isscalar(radii):
        radii = [radii] * len(centres)
    pts = np.concatenate([_sphere_pts(c, r, n) for c, r in zip(centres, radii)])
    return trimesh.convex.convex_hull(pts)


def capsule(a, b, r) -> trimesh.Trimesh:
    return hull_of_spheres([a, b], r)


def rounded_box(lo, hi, r) -> trimesh.Trimesh:
    """Box [lo, hi] with edges rounded by radius r (the box's outer bounds stay [lo, hi])."""
    lo, hi = np.asarray(lo, float) + r, np.asarray(hi, float) - r
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    return hull_of_spheres(corners, r, n=48)


def cylinder(r, z0, z1, sections=40) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=z1 - z0, sections=sections)
    m.apply_translation([0, 0, (z0 + z1) / 2])
    return m


# ------------------------------------------------------------------------------------------------
# a hand being authored: links with meshes, joints as written
# ------------------------------------------------------------------------------------------------
