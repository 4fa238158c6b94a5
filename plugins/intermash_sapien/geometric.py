"""The ``geometric`` evaluator: penetration and contact checks without a simulator.

Resumable like the ``sapien`` evaluator: one result line per grasp appended to ``results.jsonl``, a folder holding
another run is refused (``run.json``), the folder is locked while a run works on it. Distances are exact and use
the object's triangle R-tree (only triangles whose bounding box lies within the contact threshold of a point are
tested; points inside the object get their exact distance from trimesh's R-tree closest-point query), so a grasp
takes milliseconds instead of brute-force point-triangle distances; hand points are posed in batches.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import torch

from intermash_core.errors import ConfigError
from intermash_core.files import append_jsonl
from intermash_core.geometry.mesh_query import closest_points_on_triangles
from intermash_core.interfaces import EvalReport, Evaluator
from intermash_core.interfaces.embodiment import FINGER_NAMES, KEYPOINT_NAMES
from intermash_core.types import GraspResult

from .run_folder import evaluate_run, finish_run, run_identity

__all__ = ["GeometricConfig", "GeometricEvaluator"]

#: grasps whose hand points are posed together (forward kinematics is much cheaper batched)
POSE_BATCH = 32


@dataclasses.dataclass
class GeometricConfig:
    """Options of the ``geometric`` evaluator."""

    surface_points: int = 4096
    contact_threshold_mm: float = 2.0  # a link with a surface point this close to the object touches it
    max_penetration_mm: float = 5.0  # success: penetration at most this ...
    min_contacts: int = 2  # ... and at least this many links touching
    seed: int = 0


class _CellGrid:
    """Triangles binned into a uniform grid of cubes, each triangle in every cell its bounding box grown by
    ``radius`` touches: every triangle within ``radius`` of a point is among the candidates of the point's cell."""

    def __init__(self, tris: np.ndarray, radius: float):
        lo, hi = tris.min(1) - radius, tris.max(1) + radius  # (F, 3)
        edge = np.linalg.norm(tris[:, 1] - tris[:, 0], axis=1)
        self.h = h = float(max(2 * radius, np.median(edge), 1e-9))
        self.origin = lo.min(0)
        a = np.floor((lo - self.origin) / h).astype(np.int64)
        b = np.floor((hi - self.origin) / h).astype(np.int64)
        ext = b - a + 1  # (F, 3) cells per axis
        per = ext.prod(1)
        tri = np.repeat(np.arange(len(tris)), per)
        k = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
        nx, ny = ext[tri, 0], ext[tri, 1]
        cell = a[tri] + np.stack([k % nx, (k // nx) % ny, k // (nx * ny)], axis=1)
        keys = self._key(cell)
        order = np.argsort(keys, kind="stable")
        keys, self.tri = keys[order], tri[order]
        self.keys, self.start, counts = np.unique(keys, return_index=True, return_counts=True)
        self.count = counts

    @staticmethod
    def _key(cell: np.ndarray) -> np.ndarray:
        c = cell + (1 << 20)
        return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]

    def pairs(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(point index, triangle index)`` candidate pairs, grouped by point."""
        cell = np.floor((pts - self.origin) / self.h).astype(np.int64)
        key = self._key(cell)
        j = np.clip(np.searchsorted(self.keys, key), 0, len(self.keys) - 1)
        hit = self.keys[j] == key
        counts = np.where(hit, self.count[j], 0)
        start = np.where(hit, self.start[j], 0)
        total = int(counts.sum())
        owner = np.repeat(np.arange(len(pts)), counts)
        off = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        return owner, self.tri[np.repeat(start, counts) + off]


class _Query:
    """Exact distance queries near one object mesh (unscaled; a grasp's points are divided by its scale)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        from intermash_core.geometry.mesh_query import MeshQuery

        self.inside = MeshQuery(vertices, faces)  # exact half-space / ray-vote inside tests per part
        self.tris = np.asarray(self.inside.mesh.triangles, dtype=np.float64)
        self.centre = self.tris.mean(1)
        self.radius = np.linalg.norm(self.tris - self.centre[:, None], axis=2).max(1)
        self.lo, self.hi = self.inside.mesh.bounds
        self._grids: dict[float, _CellGrid] = {}

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """(N,) exact unsigned distance to the surface (for a few points: fingertips, deep points).

        A triangle with bounding sphere (c, R) is at least ``|p - c| - R`` and at most ``|p - c| + R`` away, so
        only triangles whose lower bound is below the smallest upper bound are tested."""
        out = np.zeros(len(pts))
        for s in range(0, len(pts), 64):
            p = pts[s : s + 64]
            dc = np.linalg.norm(p[:, None] - self.centre[None], axis=2)  # (n, F)
            ub = (dc + self.radius).min(1)
            owner, tri = np.nonzero(dc - self.radius <= ub[:, None])
            d = np.linalg.norm(closest_points_on_triangles(p[owner], self.tris[tri]) - p[owner], axis=1)
            first = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
            out[s : s + 64] = np.minimum.reduceat(d, first)
        return out

    def near_distance(self, pts: np.ndarray, r: float) -> np.ndarray:
        """(N,) exact distance where it is at most ``r``, ``inf`` elsewhere (candidate triangles only)."""
        out = np.full(len(pts), np.inf)
        if len(pts) == 0:
            return out
        if r not in self._grids:
            self._grids[r] = _CellGrid(self.tris, r)
        owner, tri = self._grids[r].pairs(pts)
        if len(owner) == 0:
            return out
        d = np.linalg.norm(closest_points_on_triangles(pts[owner], self.tris[tri]) - pts[owner], axis=1)
        first = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        out[owner[first]] = np.minimum.reduceat(d, first)
        out[out > r] = np.inf
        return out

    def signed(self, pts: np.ndarray, r: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """At ``scale``: ``(inside (N,), distance (N,))``, exact distance for inside points and points within
        ``r`` of the surface, ``inf`` for outside points farther than ``r``."""
        p_all = pts / scale
        ru = r / scale
        inside = np.zeros(len(pts), dtype=bool)
        d = np.full(len(pts), np.inf)
        cand = np.where(np.all((p_all >= self.lo - ru) & (p_all <= self.hi + ru), axis=1))[0]
        if len(cand) == 0:
            return inside, d
        p = p_all[cand]
        ins = self.inside.contains(p)
        dn = self.near_distance(p, ru)
        deep = np.where(ins & ~np.isfinite(dn))[0]  # inside and farther than r from the surface
        if len(deep):
            dn[deep] = self.distance(p[deep])
        inside[cand] = ins
        d[cand] = dn * scale
        return inside, d


class GeometricEvaluator(Evaluator):
    """Per grasp: penetration depth (exact inside test), links in contact, fingertip distance to the surface,
    self-penetration of the hand's proxies. ``success`` = penetration and contact thresholds both met."""

    name = "geometric"

    def __init__(self, cfg: GeometricConfig | None = None):
        self.cfg = cfg or GeometricConfig()
        c = self.cfg
        if c.surface_points < 1 or c.min_contacts < 0:
            raise ConfigError(
                f"geometric: surface_points must be >= 1 and min_contacts >= 0, got {c.surface_points}, "
                f"{c.min_contacts}"
            )
        for k in ("contact_threshold_mm", "max_penetration_mm"):
            v = getattr(c, k)
            if not np.isfinite(v) or v < 0:
                raise ConfigError(f"geometric: {k} must be a finite number >= 0, got {v}")
        self.spec_hash = hashlib.sha256(
            json.dumps(dataclasses.asdict(c), sort_keys=True).encode()
        ).hexdigest()[:16]

    def run_identity(self, hand, grasps, objects) -> dict:
        """What ``run.json`` records (see :mod:`.run_folder`); the config is in the spec hash."""
        return run_identity(self.name, "geometric", self.spec_hash, {}, hand, grasps, objects, self.cfg.seed)

    def evaluate(self, hand, grasps, objects, out_dir=None, progress=None, indices=None) -> EvalReport:
        return evaluate_run(self, hand, grasps, objects, out_dir, progress, indices)

    def _evaluate(self, hand, grasps, objects, out, progress, indices, wanted, done) -> EvalReport:

        cfg = self.cfg
        thr = cfg.contact_threshold_mm / 1000
        h = hand.to(dtype="float64")
        s = h.surface_samples(cfg.surface_points, seed=cfg.seed)
        link = s.link_index.numpy()
        tips = [KEYPOINT_NAMES.index(f"{f}_tip") for f in FINGER_NAMES]
        tips = [t for t in tips if bool(h.keypoint_mask[t])]
        pending = [i for i in wanted if i not in done]
        pending.sort(key=lambda i: (grasps.object_ids[i], float(grasps.object_scales[i]), i))
        total = len(wanted)
        if progress is not None:
            progress(total - len(pending), total)
        results_path = None if out is None else out / "results.jsonl"
        queries: dict = {}
        for b0 in range(0, len(pending), POSE_BATCH):
            ids = pending[b0 : b0 + POSE_BATCH]
            q = torch.as_tensor(grasps.joints[ids])
            root = torch.as_tensor(grasps.root_pose[ids])
            with torch.no_grad():
                P = h.surface_points(q, s, root).numpy()
                KP = h.keypoints(q, root).numpy()
                SP = (
                    h.self_penetration(q, root).numpy()
                    if hasattr(h, "self_penetration")
                    else np.zeros(len(ids))
                )
            for k, i in enumerate(ids):
                oid, scale = grasps.object_ids[i], float(grasps.object_scales[i])
                if oid not in queries:
                    o = objects[oid]
                    queries = {oid: _Query(o.vertices, o.faces)}  # keep one: grasps arrive grouped by object
                qo = queries[oid]
                inside, d = qo.signed(P[k], thr, scale)
                depth = float(d[inside].max(initial=0.0) * 1000)
                touching = {int(lk) for lk in np.unique(link[inside | (d <= thr)])}
                tip_d = (
                    float(np.mean(qo.distance(KP[k][tips] / scale)) * scale * 1000) if tips else float("nan")
                )
                ok = depth <= cfg.max_penetration_mm and len(touching) >= cfg.min_contacts
                r = GraspResult(
                    i,
                    bool(ok),
                    [],
                    [],
                    depth,
                    len(touching),
                    None,
                    {},
                    {"fingertip_distance_mm": tip_d, "self_penetration_mm": float(SP[k]) * 1000},
                )
                done[i] = r
                if results_path is not None:
                    append_jsonl(results_path, [r.to_json()])
                if progress is not None:
                    progress(total - len(pending) + b0 + k + 1, total)
        return finish_run(done, wanted, grasps, indices, "geometric", self.spec_hash, out)
