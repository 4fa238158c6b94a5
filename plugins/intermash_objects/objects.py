"""Object sets: built-in procedural objects, and any folder of mesh files.

Every object is an :class:`~intermash_core.types.ObjectMesh` in metres, centred on its bounding-box centre
(folders can keep the file frame with ``centre: false``), checked watertight (or a union of watertight parts,
as convex decompositions are), with deterministic point clouds from :meth:`ObjectMesh.sample_points`.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property
from pathlib import Path

import numpy as np
import trimesh

from intermash_core.errors import ObjectAssetError, UnknownComponentError
from intermash_core.interfaces import ObjectSet
from intermash_core.types import ObjectMesh

__all__ = [
    "PrimitivesConfig",
    "PrimitiveObjects",
    "MeshFolderConfig",
    "MeshFolder",
    "prepare_mesh",
    "PreparedMesh",
    "MESH_SUFFIXES",
]

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
#: file-name endings of convex decompositions stored beside their mesh (``textured_vhacd.stl``)
DECOMPOSITION_SUFFIXES = ("_vhacd", "_coacd", "_convex")


@dataclasses.dataclass
class PreparedMesh:
    """A cleaned, checked and centred mesh (:func:`prepare_mesh`)."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    notes: list[str]
    repair: dict | None = None  # set when the mesh was remeshed watertight (RemeshResult fields)
    original: tuple[np.ndarray, np.ndarray] | None = None  # the surface before remeshing, same frame

    def object(self, object_id: str, source: str) -> ObjectMesh:
        vis = (None, None) if self.original is None else self.original
        return ObjectMesh(object_id, self.vertices, self.faces, source, self.repair, *vis)


def prepare_mesh(
    mesh: trimesh.Trimesh,
    where: str,
    centre: bool = True,
    allow_open: bool = False,
    remesh: bool = True,
    remesh_edge: float = 0.0,
) -> PreparedMesh:
    """Clean, check and centre a mesh, or raise naming ``where``.

    A mesh that is not watertight and that hole filling cannot close is remeshed (``remesh=True``:
    :func:`intermash_core.geometry.remesh.remesh_watertight`); the original surface is kept for pictures and the
    repair (method, distance of the new surface from the original) is recorded. ``remesh_edge``: the remesher's
    edge length in metres (0: the largest extent / 64).
    """
    notes = []
    if mesh is None or len(mesh.faces) == 0:
        raise ObjectAssetError(f"{where}: the mesh has no triangles")
    m = trimesh.Trimesh(
        np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), process=True
    )
    if not np.isfinite(m.vertices).all():
        raise ObjectAssetError(f"{where}: the mesh has non-finite vertex coordinates")
    m.remove_unreferenced_vertices()
    m, repair, original = _closed(m, where, allow_open, remesh, remesh_edge, notes)
    _check_size(m, where)
    v = np.asarray(m.vertices)  # (V, 3)
    if centre:
        c = (v.min(0) + v.max(0)) / 2
        v = v - c
        if original is not None:
            original = (original[0] - c, original[1])
        if np.linalg.norm(c) > 1e-9:
            notes.append(f"centred (moved by {np.round(-c, 5).tolist()} m)")
    return PreparedMesh(v, np.asarray(m.faces, dtype=np.int64), notes, repair, original)


def _closed(
    m: trimesh.Trimesh, where: str, allow_open: bool, remesh: bool, remesh_edge: float, notes: list[str]
) -> tuple[trimesh.Trimesh, dict | None, tuple[np.ndarray, np.ndarray] | None]:
    """The mesh made a closed surface with outward faces: as it is, a union of watertight parts, holes filled,
    left open (``allow_open``) or remeshed (``remesh``); what was done is appended to ``notes``.

    Returns
    -------
    mesh : trimesh.Trimesh
    repair : dict or None
        The remeshing's method, edge length and distances from the original (remeshed meshes only).
    original : (ndarray, ndarray) or None
        (V, 3) vertices and (F, 3) faces of the surface before remeshing (remeshed meshes only).
    """
    if m.is_watertight:
        if m.volume < 0:
            m.invert()
            notes.append("faces were inward; flipped")
        return m, None, None
    parts = m.split(only_watertight=False)
    if len(parts) > 1 and all(p.is_watertight for p in parts):
        notes.append(f"union of {len(parts)} watertight parts")
        return m, None, None
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_normals(m)
    if m.is_watertight:
        notes.append("holes filled to make the mesh watertight")
        return m, None, None
    if allow_open:
        notes.append("not watertight (allow_open)")
        return m, None, None
    if not remesh:
        raise ObjectAssetError(
            f"{where}: the mesh is not watertight and could not be repaired (inside tests and physics need a "
            f"closed surface); fix it in a mesh tool, load with remesh: true or allow_open: true"
        )
    from intermash_core.geometry.remesh import cached_remesh_watertight

    original = (np.asarray(m.vertices).copy(), np.asarray(m.faces).copy())
    try:
        r = cached_remesh_watertight(*original, edge_length=remesh_edge or None)
    except ValueError as exc:
        raise ObjectAssetError(f"{where}: the mesh is not watertight and remeshing failed: {exc}") from None
    m = trimesh.Trimesh(r.vertices, r.faces, process=False)
    if not m.is_watertight:  # pragma: no cover - manifold3d returns closed 2-manifolds
        raise ObjectAssetError(f"{where}: remeshing did not give a watertight mesh")
    notes.append(r.describe())
    repair = {
        "method": r.method,
        "edge_length": r.edge_length,
        "max_distance_m": r.max_distance_m,
        "mean_distance_m": r.mean_distance_m,
    }
    return m, repair, original


def _check_size(m: trimesh.Trimesh, where: str) -> None:
    """Refuse an object over 2 m across (probably millimetres) or under 1 mm."""
    ext = m.extents.max()
    if ext > 2.0:
        raise ObjectAssetError(
            f"{where}: the object is {ext:.2f} m across; the file is probably in millimetres "
            f"(set scale: 0.001 for the folder)"
        )
    if ext < 1e-3:
        raise ObjectAssetError(f"{where}: the object is {ext * 1000:.3f} mm across; check the file's units")


# ---------------------------------------------------------------------------------------------------
# built-in procedural objects
# ---------------------------------------------------------------------------------------------------
def _revolve(profile) -> trimesh.Trimesh:
    return trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=48)


def _union(meshes) -> trimesh.Trimesh:
    return trimesh.boolean.union(meshes, engine="manifold")


def _make(kind: str, rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    u = rng.uniform
    if kind == "box":
        e = u(0.03, 0.12, 3)
        return trimesh.creation.box(extents=e), {"extents": e.tolist()}
    if kind == "cylinder":
        r, h = u(0.015, 0.045), u(0.05, 0.18)
        return trimesh.creation.cylinder(radius=r, height=h, sections=48), {"radius": r, "height": h}
    if kind == "sphere":
        r = u(0.02, 0.055)
        return trimesh.creation.icosphere(subdivisions=3, radius=r), {"radius": r}
    if kind == "capsule":
        r, h = u(0.015, 0.035), u(0.03, 0.12)
        return trimesh.creation.capsule(height=h, radius=r, count=[24, 24]), {"radius": r, "height": h}
    if kind == "cone":
        r, h = u(0.025, 0.06), u(0.05, 0.12)
        return trimesh.creation.cone(radius=r, height=h, sections=48), {"radius": r, "height": h}
    if kind == "torus":
        R, r = u(0.03, 0.055), u(0.009, 0.018)
        return trimesh.creation.torus(major_radius=R, minor_radius=r, major_sections=48, minor_sections=16), {
            "R": R,
            "r": r,
        }
    if kind == "ellipsoid":
        a = u(0.018, 0.06, 3)
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        m.vertices = m.vertices * a
        return m, {"semi_axes": a.tolist()}
    if kind == "bottle":
        rb, hb = u(0.025, 0.04), u(0.07, 0.12)
        rn, hn = u(0.009, 0.014), u(0.025, 0.045)
        prof = [[0, 0], [rb, 0], [rb, hb], [rn, hb + 0.03], [rn, hb + 0.03 + hn], [0, hb + 0.03 + hn]]
        return _revolve(prof), {"body_radius": rb, "body_height": hb, "neck_radius": rn}
    if kind == "mug":
        r, h, t = u(0.03, 0.045), u(0.07, 0.11), u(0.004, 0.007)
        body = _revolve([[0, 0], [r, 0], [r, h], [r - t, h], [r - t, 0.006], [0, 0.006]])
        hr = u(0.018, 0.026)
        handle = trimesh.creation.torus(
            major_radius=hr, minor_radius=u(0.005, 0.008), major_sections=32, minor_sections=12
        )
        handle.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
        handle.apply_translation([r + hr * 0.55, 0, h / 2])
        return _union([body, handle]), {"radius": r, "height": h, "wall": t, "handle_radius": hr}
    if kind == "hammer":
        lh, rh = u(0.10, 0.16), u(0.009, 0.014)
        handle = trimesh.creation.cylinder(radius=rh, height=lh, sections=32)
        head = trimesh.creation.box(extents=[u(0.06, 0.10), u(0.02, 0.03), u(0.02, 0.03)])
        head.apply_translation([0, 0, lh / 2])
        return _union([handle, head]), {"handle_length": lh}
    if kind == "dumbbell":
        r, lb, rb = u(0.018, 0.03), u(0.06, 0.10), u(0.008, 0.012)
        bar = trimesh.creation.cylinder(radius=rb, height=lb, sections=32)
        a = trimesh.creation.icosphere(subdivisions=3, radius=r)
        b = a.copy()
        a.apply_translation([0, 0, lb / 2])
        b.apply_translation([0, 0, -lb / 2])
        return _union([bar, a, b]), {"ball_radius": r, "bar_length": lb}
    raise KeyError(kind)


#: kinds of built-in objects, in a fixed order
KINDS = (
    "box",
    "cylinder",
    "sphere",
    "capsule",
    "cone",
    "torus",
    "ellipsoid",
    "bottle",
    "mug",
    "hammer",
    "dumbbell",
)


@dataclasses.dataclass
class PrimitivesConfig:
    """Options of the built-in ``primitives`` object set."""

    per_kind: int = 6  # objects per kind; the last ``test_per_kind`` of each kind are the test split
    test_per_kind: int = 1
    seed: int = 0


class PrimitiveObjects(ObjectSet):
    """Procedural hand-sized objects (3-20 cm): boxes, cylinders, spheres, capsules, cones, tori, ellipsoids,
    revolved bottles, mugs with handles and composites (hammer, dumbbell); watertight, deterministic."""

    name = "primitives"

    def __init__(self, cfg: PrimitivesConfig | None = None):
        self.cfg = cfg or PrimitivesConfig()
        if not 0 <= self.cfg.test_per_kind < self.cfg.per_kind:
            from intermash_core.errors import ConfigError

            raise ConfigError(
                f"primitives: test_per_kind must be in [0, per_kind), got {self.cfg.test_per_kind}"
            )
        self._cache: dict[str, ObjectMesh] = {}

    @cached_property
    def _ids(self) -> list[str]:
        return [f"{k}_{i:02d}" for k in KINDS for i in range(self.cfg.per_kind)]

    def ids(self, split=None):
        if split is None:
            return list(self._ids)
        cut = self.cfg.per_kind - self.cfg.test_per_kind
        return [i for i in self._ids if (int(i.rsplit("_", 1)[1]) >= cut) == (split == "test")]

    def get_object(self, object_id):
        if object_id not in self._cache:
            if object_id not in self._ids:
                raise UnknownComponentError("object", object_id, self._ids)
            kind, k = object_id.rsplit("_", 1)
            rng = np.random.default_rng([self.cfg.seed, KINDS.index(kind), int(k)])
            mesh, params = _make(kind, rng)
            self._cache[object_id] = prepare_mesh(mesh, f"primitives:{object_id}").object(
                object_id, f"primitives {kind} {params}"
            )
        return self._cache[object_id]


# ---------------------------------------------------------------------------------------------------
# mesh folders
# ---------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class MeshFolderConfig:
    """Options of the ``mesh_folder`` object set (any file or folder of .obj/.stl/.ply/.glb meshes)."""

    path: str = ""  # a mesh file, or a folder searched recursively
    scale: float = 1.0  # multiply coordinates (0.001 for millimetre files)
    centre: bool = True  # centre each object on its bounding-box centre (false: keep the file frame)
    allow_open: bool = False  # accept meshes that are not watertight
    remesh: bool = (
        True  # remesh watertight what hole filling cannot close (the original is kept for pictures)
    )
    remesh_edge: float = 0.0  # the remesher's edge length in metres (0: the object's largest extent / 64)
    test_fraction: float = 0.0  # last fraction of the sorted ids forms the test split
    glob: str = ""  # optional filename pattern, e.g. "decomposed.obj"


class MeshFolder(ObjectSet):
    """Objects from mesh files. An object's id is its file stem, or the top sub-folder name when that sub-folder
    holds exactly one mesh (``code/coacd/decomposed.obj`` -> ``code``). A convex decomposition beside its mesh
    (``005_tomato_soup_can/google_16k/textured_vhacd.stl`` next to ``textured.obj``) belongs to that object
    (``decompositions`` maps the mesh file to it) and is not an object of its own."""

    name = "mesh_folder"

    def __init__(self, cfg: MeshFolderConfig):
        from intermash_core.errors import ConfigError

        self.cfg = cfg
        root = Path(cfg.path).expanduser()
        if not cfg.path or not root.exists():
            raise ConfigError(
                f"mesh_folder: path {cfg.path!r} does not exist (set path: to a mesh file or folder)"
            )
        if not (cfg.remesh_edge >= 0 and math.isfinite(cfg.remesh_edge)):
            raise ConfigError(
                f"mesh_folder: remesh_edge must be >= 0 metres (0: automatic), got {cfg.remesh_edge}"
            )
        self.root = root
        if root.is_file():
            files = [root]
        else:
            pat = cfg.glob or "*"
            files = sorted(p for p in root.rglob(pat) if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
        if not files:
            raise ObjectAssetError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)}) found")
        # a convex decomposition next to its mesh (YCB's textured_vhacd.stl beside textured.obj) is part of that
        # object, not another object
        self.decompositions: dict[Path, Path] = {}
        stems = {(f.parent, f.stem) for f in files}
        for f in list(files):
            for suffix in DECOMPOSITION_SUFFIXES:
                base = f.stem[: -len(suffix)]
                if f.stem.endswith(suffix) and base and (f.parent, base) in stems:
                    mesh = next(g for g in files if g.parent == f.parent and g.stem == base)
                    self.decompositions[mesh] = f
                    files.remove(f)
                    break
        ids: dict[str, Path] = {}
        by_top: dict[str, list[Path]] = {}
        for f in files:
            rel = f.relative_to(root) if root.is_dir() else Path(f.name)
            by_top.setdefault(rel.parts[0] if len(rel.parts) > 1 else "", []).append(f)
        for top, fs in by_top.items():
            if top and len(fs) == 1:
                ids[top] = fs[0]
            else:
                for f in fs:
                    key = f.stem if not top else f"{top}/{f.stem}"
                    ids[key] = f
        self._files = dict(sorted(ids.items()))
        self._cache: dict[str, ObjectMesh] = {}
        self.notes: dict[str, list[str]] = {}

    def ids(self, split=None):
        ids = list(self._files)
        if split is None:
            return ids
        n_test = int(round(len(ids) * self.cfg.test_fraction))
        test = set(ids[len(ids) - n_test :]) if n_test else set()
        return [i for i in ids if (i in test) == (split == "test")]

    def get_object(self, object_id):
        if object_id not in self._cache:
            key = object_id
            if key not in self._files and "+" in key and key.split("+", 1)[1] in self._files:
                key = key.split("+", 1)[1]  # "contactdb+apple" (GenDexGrasp / D(R,O) naming) -> "apple"
            if key not in self._files:
                raise UnknownComponentError("object", object_id, list(self._files))
            f = self._files[key]
            try:
                mesh = trimesh.load(str(f), force="mesh", process=False)
            except Exception as exc:
                raise ObjectAssetError(f"{f}: cannot be read as a mesh ({exc})") from None
            if not isinstance(mesh, trimesh.Trimesh):
                raise ObjectAssetError(f"{f}: holds no triangle mesh")
            mesh.apply_scale(self.cfg.scale)
            pm = prepare_mesh(
                mesh,
                str(f),
                centre=self.cfg.centre,
                allow_open=self.cfg.allow_open,
                remesh=self.cfg.remesh,
                remesh_edge=self.cfg.remesh_edge,
            )
            self.notes[object_id] = pm.notes
            self._cache[object_id] = pm.object(object_id, str(f))
        return self._cache[object_id]
