"""Typed data structures shared by every component.

Arrays are NumPy ``float64`` at rest (files, evaluation); components convert to torch where they compute.
Shapes use ``N`` for grasps, ``J`` for the hand's full joint vector (its manifest joint order).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .errors import DataFormatError

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

__all__ = ["GraspBatch", "ObjectMesh", "GraspResult", "EvalSummary", "check_rigid_poses", "ROTATION_TOL"]

#: largest deviation of ``R^T R`` from the identity (and of the bottom row from ``[0, 0, 0, 1]``) accepted in a
#: pose; float32 round trips stay below 1e-5, a zero, scaled or sheared matrix is far above it
ROTATION_TOL = 1e-3


def check_rigid_poses(poses: np.ndarray, what: str = "root_pose") -> None:
    """Raise :class:`DataFormatError` unless every (4, 4) pose is rigid: an orthonormal rotation block with
    determinant +1 and the bottom row ``[0, 0, 0, 1]``. The message names the rows and what is wrong."""
    import numpy as np

    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    if len(T) == 0:
        return
    R = T[:, :3, :3]
    ortho = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bottom = np.abs(T[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    bad = np.where((ortho > ROTATION_TOL) | (det < 0) | (bottom > ROTATION_TOL))[0]
    if len(bad) == 0:
        return
    i = int(bad[0])
    if bottom[i] > ROTATION_TOL:
        why = f"its bottom row is {T[i, 3].tolist()}, not [0, 0, 0, 1]"
    elif not np.any(R[i]):
        why = "its rotation block is all zeros (e.g. a zero 6-D rotation)"
    elif det[i] < 0:
        why = f"its rotation block is a reflection (determinant {det[i]:.3g})"
    else:
        why = f"its rotation block is not a rotation (R^T R differs from the identity by {ortho[i]:.3g})"
    raise DataFormatError(
        f"{what}[{i}]: {why}; {len(bad)} row(s) are not rigid poses (rows {bad[:10].tolist()}). "
        f"Fix the source data or leave those grasps out"
    )


@dataclasses.dataclass
class GraspBatch:
    """A batch of grasps of one hand.

    Attributes
    ----------
    hand : str
        Registered hand name.
    joint_names : tuple of str
        The hand's full joint order (J names); ``joints`` columns follow it.
    object_ids : list of str
        (N,) object identifiers, resolved through an object set.
    object_scales : ndarray
        (N,) scale applied to the object mesh (1.0 for metric meshes).
    root_pose : ndarray
        (N, 4, 4) pose of the hand's base link in the object frame (metres).
    joints : ndarray
        (N, J) joint values in radians (metres for prismatic joints).
    extras : dict of str -> ndarray
        Optional per-grasp arrays with leading dimension N (energies, residuals, flags).
    meta : dict
        JSON-serialisable provenance (source format, files, seeds).
    """

    hand: str
    joint_names: tuple[str, ...]
    object_ids: list[str]
    object_scales: np.ndarray
    root_pose: np.ndarray
    joints: np.ndarray
    extras: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        import numpy as np

        self.joint_names = tuple(self.joint_names)
        self.object_ids = [str(o) for o in self.object_ids]
        self.object_scales = np.asarray(self.object_scales, dtype=np.float64).reshape(-1)
        self.root_pose = np.asarray(self.root_pose, dtype=np.float64)
        self.joints = np.asarray(self.joints, dtype=np.float64)
        n = len(self.object_ids)
        if self.joints.ndim == 1 and n == 0:
            self.joints = self.joints.reshape(0, len(self.joint_names))
        if self.root_pose.size == 0:
            self.root_pose = self.root_pose.reshape(0, 4, 4)
        checks = [
            ("object_scales", self.object_scales.shape, (n,)),
            ("root_pose", self.root_pose.shape, (n, 4, 4)),
            ("joints", self.joints.shape, (n, len(self.joint_names))),
        ]
        for name, got, want in checks:
            if tuple(got) != want:
                raise DataFormatError(f"GraspBatch.{name} has shape {tuple(got)}, expected {want} (N={n})")
        for k, v in list(self.extras.items()):
            v = np.asarray(v)
            if v.shape[:1] != (n,):
                raise DataFormatError(
                    f"GraspBatch.extras[{k!r}] has leading dimension {v.shape[:1]}, expected ({n},)"
                )
            self.extras[k] = v
        if not np.all(np.isfinite(self.root_pose)) or not np.all(np.isfinite(self.joints)):
            bad = np.where(
                ~np.isfinite(self.joints).all(1) | ~np.isfinite(self.root_pose).reshape(n, -1).all(1)
            )[0]
            raise DataFormatError(f"GraspBatch has non-finite poses or joints at indices {bad[:10].tolist()}")
        if not np.all(np.isfinite(self.object_scales)) or np.any(self.object_scales <= 0):
            bad = np.where(~np.isfinite(self.object_scales) | (self.object_scales <= 0))[0]
            raise DataFormatError(
                f"GraspBatch.object_scales must be finite and > 0; rows {bad[:10].tolist()} have "
                f"{self.object_scales[bad[:3]].tolist()}"
            )
        check_rigid_poses(self.root_pose, "GraspBatch.root_pose")

    def __len__(self) -> int:
        return len(self.object_ids)

    def select(self, index: Sequence[int] | np.ndarray) -> GraspBatch:
        """Return the grasps at ``index`` (a new batch)."""
        import numpy as np

        idx = np.asarray(index, dtype=np.int64).reshape(-1)
        return GraspBatch(
            hand=self.hand,
            joint_names=self.joint_names,
            object_ids=[self.object_ids[i] for i in idx],
            object_scales=self.object_scales[idx],
            root_pose=self.root_pose[idx],
            joints=self.joints[idx],
            extras={k: v[idx] for k, v in self.extras.items()},
            meta=dict(self.meta),
        )

    def spread_over_objects(self, n: int, first: Sequence[bool] | np.ndarray | None = None) -> list[int]:
        """Indices of ``n`` grasps picked round-robin over the objects, sorted.

        Objects take turns in id order, one grasp each per round; each object's grasps go in index order, those
        with ``first[i]`` true before the others (e.g. the simulator-accepted ones).

        Raises
        ------
        ValueError
            ``n`` is larger than the batch.
        """
        if n > len(self):
            raise ValueError(f"asked for {n} grasps of a batch of {len(self)}")
        by_obj: dict[str, list[int]] = {}
        for i, o in enumerate(self.object_ids):
            by_obj.setdefault(o, []).append(i)
        orders = [ids for _, ids in sorted(by_obj.items())]
        if first is not None:
            orders = [[i for i in ids if first[i]] + [i for i in ids if not first[i]] for ids in orders]
        picked: list[int] = []
        k = 0
        while len(picked) < n:
            picked += [ids[k] for ids in orders if k < len(ids)][: n - len(picked)]
            k += 1
        return sorted(picked)

    @staticmethod
    def concatenate(batches: Sequence[GraspBatch]) -> GraspBatch:
        """Concatenate batches of the same hand and joint order."""
        import numpy as np

        if not batches:
            raise DataFormatError("cannot concatenate an empty list of grasp batches")
        first = batches[0]
        for b in batches[1:]:
            if b.hand != first.hand or b.joint_names != first.joint_names:
                raise DataFormatError(
                    f"cannot concatenate grasps of hand {b.hand!r} with hand {first.hand!r}"
                )
        keys = set(first.extras)
        for b in batches[1:]:
            keys &= set(b.extras)
        return GraspBatch(
            hand=first.hand,
            joint_names=first.joint_names,
            object_ids=[o for b in batches for o in b.object_ids],
            object_scales=np.concatenate([b.object_scales for b in batches]),
            root_pose=np.concatenate([b.root_pose for b in batches]),
            joints=np.concatenate([b.joints for b in batches]),
            extras={k: np.concatenate([b.extras[k] for b in batches]) for k in sorted(keys)},
            meta=dict(first.meta),
        )


@dataclasses.dataclass
class ObjectMesh:
    """A rigid object in its own frame (centred), in metres.

    Attributes
    ----------
    id : str
        Identifier inside its object set.
    vertices : ndarray
        (V, 3) float64.
    faces : ndarray
        (F, 3) int64, outward-facing, watertight where the source allows.
    source : str
        Where it came from (file path or generator description).
    repair : dict or None
        Set when the source mesh was not watertight and was remeshed: how (``method``, ``edge_length``) and how
        far the new surface lies from the original (``max_distance_m``, ``mean_distance_m``).
    visual_vertices, visual_faces : ndarray or None
        The original surface of a repaired mesh, in the same frame (pictures show it; physics, SDFs and
        contacts use ``vertices``/``faces``).
    """

    id: str
    vertices: np.ndarray
    faces: np.ndarray
    source: str = ""
    repair: dict | None = None
    visual_vertices: np.ndarray | None = None
    visual_faces: np.ndarray | None = None

    def scaled(self, scale: float) -> ObjectMesh:
        import numpy as np

        vis = None if self.visual_vertices is None else np.asarray(self.visual_vertices) * float(scale)
        return ObjectMesh(
            self.id,
            np.asarray(self.vertices) * float(scale),
            np.asarray(self.faces),
            self.source,
            self.repair,
            vis,
            self.visual_faces,
        )

    def visual_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices, faces)`` to draw: the original surface of a repaired mesh, else the mesh itself."""
        if self.visual_vertices is not None:
            return self.visual_vertices, self.visual_faces
        return self.vertices, self.faces

    def sample_points(self, n: int, seed: int = 0, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Area-weighted surface points and their outward normals at ``scale``, deterministic by ``seed``.

        Returns ``(points (n, 3), normals (n, 3))`` (:func:`intermash_core.geometry.sampling.sample_mesh_points`).
        """
        import numpy as np

        from .geometry.sampling import sample_mesh_points

        pts, nrm, _ = sample_mesh_points(np.asarray(self.vertices) * float(scale), self.faces, n, seed)
        return pts, nrm

    def to_trimesh(self, scale: float = 1.0):
        import trimesh

        return trimesh.Trimesh(self.vertices * float(scale), self.faces, process=False)


@dataclasses.dataclass
class GraspResult:
    """The evaluation of one grasp.

    Attributes
    ----------
    index : int
        Position of the grasp in its input file.
    success : bool or None
        The protocol's verdict; ``None`` when ``error`` is set.
    displacement_m : list of float
        Object displacement measured in each disturbance phase (protocol order).
    per_direction_ok : list of bool
        Whether each phase kept the object (Suc.1 / Suc.6 come from these).
    penetration_mm : float
        Maximum depth of hand surface points inside the object.
    contacts : int
        Number of hand links touching the object at the end of the grasp phase.
    error : str or None
        Why the grasp could not be evaluated (counted as an error, not a failure).
    timing_s : dict
        Seconds spent per stage (``build``, ``decompose``, ``simulate``).
    metrics : dict
        Further per-grasp figures of the evaluator (e.g. contact distance, self-penetration).
    """

    index: int
    success: bool | None
    displacement_m: list[float] = dataclasses.field(default_factory=list)
    per_direction_ok: list[bool] = dataclasses.field(default_factory=list)
    penetration_mm: float = float("nan")
    contacts: int = 0
    error: str | None = None
    timing_s: dict[str, float] = dataclasses.field(default_factory=dict)
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_json(d: dict) -> GraspResult:
        fields = {f.name for f in dataclasses.fields(GraspResult)}
        return GraspResult(**{k: v for k, v in d.items() if k in fields})


@dataclasses.dataclass
class EvalSummary:
    """Aggregate figures of one evaluation run (see ``docs/evaluation.md`` for definitions)."""

    n: int
    errors: int
    success_rate: float
    suc6: float
    suc1: float
    penetration_mm_mean: float
    penetration_mm_max: float
    diversity: float
    diversity_with_root: float
    contacts_mean: float
    protocol: str
    spec_hash: str
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: mean seconds per grasp by stage; not part of the results (it varies from run to run)
    timing: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def results_json(self) -> dict:
        """The summary without its timings: equal for equal inputs, spec and seed."""
        d = self.to_json()
        d.pop("timing")
        return d
