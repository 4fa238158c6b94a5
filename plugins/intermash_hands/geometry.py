"""Link geometry as triangle meshes (in link frames), and area-weighted surface sampling."""

from __future__ import annotations

import numpy as np
import trimesh

from intermash_core.errors import HandAssetError
from intermash_core.geometry.sampling import sample_surface as _sample

from .robot_model import Geometry, RobotDescription

__all__ = ["geometry_mesh", "link_meshes", "surface_link_meshes", "surface_gap", "sample_surface", "merge"]

_MESH_CACHE: dict[tuple, trimesh.Trimesh] = {}


def _load_mesh_file(path, scale) -> trimesh.Trimesh:
    key = (str(path), tuple(scale), path.stat().st_mtime_ns if path.exists() else 0)
    if key not in _MESH_CACHE:
        try:
            m = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:
            raise HandAssetError(f"mesh {path} could not be read: {exc}") from None
        if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
            raise HandAssetError(f"mesh {path} has no triangles")
        v = np.asarray(m.vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)
        f = np.asarray(m.faces, dtype=np.int64)
        if np.prod(np.sign(scale)) < 0:  # a reflection flips the winding
            f = f[:, ::-1]
        _MESH_CACHE[key] = trimesh.Trimesh(v, f, process=False)
    return _MESH_CACHE[key].copy()


def geometry_mesh(g: Geometry) -> trimesh.Trimesh:
    """Triangle mesh of one geometry element, in its link's frame."""
    if g.kind == "box":
        m = trimesh.creation.box(extents=g.size)
    elif g.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=g.radius)
    elif g.kind == "cylinder":
        m = trimesh.creation.cylinder(radius=g.radius, height=g.length, sections=32)
    elif g.kind == "capsule":
        m = trimesh.creation.capsule(height=g.length, radius=g.radius, count=[16, 16])
    elif g.kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        m.vertices = m.vertices * np.asarray(g.size)
    elif g.kind == "mesh":
        if g.vertices is not None:
            m = trimesh.Trimesh(g.vertices * np.asarray(g.scale), g.faces, process=False)
        else:
            m = _load_mesh_file(g.path, g.scale)
    else:  # pragma: no cover - description validates kinds
        raise HandAssetError(f"unsupported geometry kind {g.kind!r}")
    m = trimesh.Trimesh(
        np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64), process=False
    )
    m.apply_transform(g.origin)
    return m


def link_meshes(desc: RobotDescription, which: str = "surface") -> dict[str, list[trimesh.Trimesh]]:
    """Meshes per link in link frames.

    ``which='surface'`` prefers visual geometry (the true surface) and falls back to collision geometry;
    ``which='collision'`` prefers collision geometry and falls back to visual geometry.
    """
    out: dict[str, list[trimesh.Trimesh]] = {}
    for name, link in desc.links.items():
        first, second = (
            (link.visuals, link.collisions) if which == "surface" else (link.collisions, link.visuals)
        )
        geoms = first or second
        ms = [geometry_mesh(g) for g in geoms]
        ms = [m for m in ms if len(m.faces) and m.area > 1e-10]
        if ms:
            out[name] = ms
    return out


def surface_link_meshes(desc: RobotDescription, surface: str | None) -> dict[str, list[trimesh.Trimesh]]:
    """The meshes of a hand's surface per link, by a manifest's ``surface`` field: ``"collision"`` takes the
    collision elements (falling back to visual ones), ``"visual"`` or ``None`` the visual elements (falling
    back to collision ones)."""
    return link_meshes(desc, "collision" if surface == "collision" else "surface")


def surface_gap(desc: RobotDescription, n: int = 400, seed: int = 0) -> dict[str, float]:
    """How far each link's visual surface lies from its collision geometry.

    For every link with both visual and collision elements: the median, over ``n`` area-weighted samples of
    the visual surface, of the distance (m) from the sample to the nearest point of the collision meshes'
    surface. 0 where both are the same meshes; the thickness of the gap where the collision geometry is a
    smaller stand-in (a box inside a finger's visual mesh).

    Returns
    -------
    dict
        link -> median distance in metres (links lacking either kind are left out).
    """
    vis, col = link_meshes(desc, "surface"), link_meshes(desc, "collision")
    out: dict[str, float] = {}
    for ln, link in desc.links.items():
        if not (link.visuals and link.collisions) or ln not in vis or ln not in col:
            continue
        _, _, _, pts, _ = sample_surface(vis[ln], n, seed)
        c = merge(col[ln])
        _, dist, _ = trimesh.proximity.closest_point(c, pts)  # (n,)
        out[ln] = float(np.median(dist))
    return out


def merge(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    if len(meshes) == 1:
        return meshes[0]
    v, f, off = [], [], 0
    for m in meshes:
        v.append(m.vertices)
        f.append(m.faces + off)
        off += len(m.vertices)
    return trimesh.Trimesh(np.concatenate(v), np.concatenate(f), process=False)


def sample_surface(
    meshes: list[trimesh.Trimesh], n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted samples over several link meshes (:func:`intermash_core.geometry.sampling.sample_surface`)
    with their face normals.

    Returns
    -------
    mesh_index : (n,) int64
    face_index : (n,) int64
    barycentric : (n, 3) float64
    points : (n, 3) float64
    normals : (n, 3) float64 (face normals)
    """
    mesh_index, face_index, bary, points = _sample([m.triangles for m in meshes], n, seed)
    normals = np.empty((n, 3))
    for i, m in enumerate(meshes):
        sel = mesh_index == i
        if sel.any():
            normals[sel] = m.face_normals[face_index[sel]]
    return mesh_index, face_index, bary, points, normals
