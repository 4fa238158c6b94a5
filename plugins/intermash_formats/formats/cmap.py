"""D(R,O)'s filtered CMapDataset and GenDexGrasp's MultiDex / CMapDataset ``.pt`` files (protocols.md 4.1).

* ``dro``: ``{'info': {robot: {...}}, 'metadata': [(q (6 + DoF), object_name, robot_name), ...]}``; q =
  ``[x, y, z, roll, pitch, yaw, joints]`` with ``R = Rx(roll) Ry(pitch) Rz(yaw)`` (scipy ``'XYZ'``).
* ``multidex``: ``{'info': ..., 'metadata': [(q (9 + DoF), object_name, robot_name?), ...]}``; q =
  ``[t, rot6d (first two columns of R), joints]``.
* ``cmap``: GenDexGrasp's CMapDataset, ``metadata`` rows ``(cmap (2048, 1), q (9 + DoF), object_name, robot_name)``;
  the contact map is kept as the extra ``cmap``.

Joints are in the URDF's pytorch-kinematics order; robot names map to intermash hands through
``mappings/dro.yaml``. Files are read with ``torch.load(weights_only=True)`` and written with ``torch.save``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
import yaml
from scipy.spatial.transform import Rotation

from intermash_core.errors import DataFormatError, UsageError
from intermash_core.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from intermash_core.interfaces import GraspFormat
from intermash_core.types import GraspBatch

from .common import base_to_root, load_pt, require, root_to_base

__all__ = ["CmapConfig", "DROFormat", "MultiDexFormat", "CmapFormat"]

MAPPING = Path(__file__).resolve().parents[1] / "mappings" / "dro.yaml"
#: points of GenDexGrasp's object point clouds: a contact map has one value per point
CMAP_POINTS = 2048


@dataclasses.dataclass
class CmapConfig:
    """Options of the ``dro`` / ``multidex`` / ``cmap`` formats."""

    hand: str = ""  # map every robot to this hand instead of the table
    meshes: str = ""  # object mesh folder recorded as the object set


class _CmapBase(GraspFormat):
    suffix = ".pt"  # write() makes one file
    table_key = "robots"
    rot = "euler"  # or "rot6d"
    with_cmap = False
    pickled = False

    def __init__(self, cfg: CmapConfig | None = None):
        self.cfg = cfg or CmapConfig()
        doc = yaml.safe_load(MAPPING.read_text())
        self.table = doc["robots"] if self.table_key == "robots" else doc["gendexgrasp"]

    def _hand(self, robot: str, hand_name: str | None = None):
        from intermash_core import create

        if hand_name or self.cfg.hand:
            h = create("hands", hand_name or self.cfg.hand, {"dtype": "float64"})
            return h, self.table.get(robot, {}).get(
                "base_link", h.base_link
            ) if not hand_name else h.base_link
        if robot not in self.table:
            raise UsageError(
                f"robot {robot!r} has no intermash hand in {MAPPING.name}; known: {sorted(self.table)}; "
                f"pass --hand NAME"
            )
        m = self.table[robot]
        return create("hands", m["hand"], {"dtype": "float64"}), m["base_link"]

    def _parse_row(self, path, i, row):
        n_fields = 4 if self.with_cmap else 3
        require(
            isinstance(row, (tuple, list)) and len(row) >= (n_fields if self.with_cmap else 2),
            path,
            f"metadata[{i}]",
            f"must be a tuple of {n_fields} fields {'(cmap, q, object_name, robot_name)' if self.with_cmap else '(q, object_name, robot_name)'}",
        )
        off = 1 if self.with_cmap else 0
        q = row[off]
        require(torch.is_tensor(q) and q.ndim == 1, path, f"metadata[{i}][{off}] (q)", "must be a 1-D tensor")
        obj = row[off + 1]
        require(isinstance(obj, str), path, f"metadata[{i}][{off + 1}] (object_name)", "must be a string")
        robot = row[off + 2] if len(row) > off + 2 else None
        cmap = row[0] if self.with_cmap else None
        if cmap is not None:
            require(torch.is_tensor(cmap), path, f"metadata[{i}][0] (cmap)", "must be a tensor")
            require(
                cmap.numel() == CMAP_POINTS,
                path,
                f"metadata[{i}][0] (cmap)",
                f"has {cmap.numel()} values (shape {tuple(cmap.shape)}); a contact map has one per object point "
                f"({CMAP_POINTS}, 1)",
            )
            require(
                bool(torch.isfinite(cmap).all()), path, f"metadata[{i}][0] (cmap)", "has non-finite values"
            )
        q_np = q.double().numpy()
        require(bool(np.isfinite(q_np).all()), path, f"metadata[{i}][{off}] (q)", "has non-finite values")
        return q_np, obj, robot, cmap

    def read(self, path: Path, **options) -> list[GraspBatch]:
        """One :class:`GraspBatch` per robot of the ``.pt`` file (or of every ``.pt`` file of a folder)."""
        rows = self._read_rows(Path(path))
        return [
            self._robot_batch(robot, [r for r in rows if r[2] == robot], options.get("hand"))
            for robot in sorted({r[2] for r in rows})
        ]

    def _read_rows(self, path: Path) -> list[tuple]:
        """Every row of the file(s): ``(q, object id, robot, cmap, file, index)``, each checked."""
        files = sorted(path.glob("*.pt")) if path.is_dir() else [path]
        rows = []
        for f in files:
            d = load_pt(f)
            require(isinstance(d, dict), f, "(top level)", "must be a dict with 'info' and 'metadata'")
            require("metadata" in d, f, "metadata", "is missing")
            meta = d["metadata"]
            require(isinstance(meta, (list, tuple)), f, "metadata", "must be a list of tuples")
            default_robot = None
            if isinstance(d.get("info"), dict) and len(d["info"]) == 1:
                default_robot = next(iter(d["info"]))
            if isinstance(d.get("info"), dict) and "robot_name" in d["info"]:
                default_robot = d["info"]["robot_name"]
            for i, row in enumerate(meta):
                q, obj, robot, cmap = self._parse_row(f, i, row)
                robot = robot or default_robot or f.stem
                rows.append((q, obj, str(robot), cmap, f, i))
        if not rows:
            raise DataFormatError(f"{path}: no grasps in 'metadata'")
        return rows

    def _robot_batch(self, robot: str, sel: list[tuple], hand_option) -> GraspBatch:
        """The grasps of one robot's rows ``sel`` on the hand it maps to: joints clamped to the limits, the base
        link's pose turned into the root pose."""
        hand, base_link = self._hand(robot, hand_option)
        J = len(hand.joint_names)
        head = 6 if self.rot == "euler" else 9
        for q, _, _, _, f, i in sel:
            if len(q) != head + J:
                raise DataFormatError(
                    f"{f}: metadata[{i}]: q of robot {robot!r} has {len(q)} entries, expected {head} + {J} "
                    f"(hand {hand.name!r})"
                )
        Q = np.stack([r[0] for r in sel])  # (N, head + J)
        base = self._base_poses(Q, sel)  # (N, 4, 4)
        joints = Q[:, head:]
        lo, hi = hand.lower.numpy(), hand.upper.numpy()
        clamped = int(((joints < lo - 1e-6) | (joints > hi + 1e-6)).any(1).sum())
        joints = np.clip(joints, lo, hi)
        root = base_to_root(hand, joints, base, base_link)
        extras = {}
        if self.with_cmap:
            extras["cmap"] = np.stack([np.asarray(r[3], dtype=np.float64).reshape(-1) for r in sel])
        meta = {
            "source_format": self.name,
            "source_robot": robot,
            "source_base_link": base_link,
            "clamped_to_limits": clamped,
        }
        if self.cfg.meshes:
            meta["objects"] = {
                "set": "mesh_folder",
                "options": {"path": str(Path(self.cfg.meshes).resolve()), "centre": False},
            }
        return GraspBatch(
            hand.name, hand.joint_names, [r[1] for r in sel], np.ones(len(sel)), root, joints, extras, meta
        )

    def _base_poses(self, Q: np.ndarray, sel: list[tuple]) -> np.ndarray:
        """(N, 4, 4) base-link poses from the rows' ``q`` (N, head + J): translation ``q[:3]``, then Euler XYZ
        angles or a 6-D rotation."""
        base = np.tile(np.eye(4), (len(sel), 1, 1))
        base[:, :3, 3] = Q[:, :3]
        if self.rot == "euler":
            base[:, :3, :3] = Rotation.from_euler("XYZ", Q[:, 3:6]).as_matrix()
            return base
        # rot6d = the first two columns of R, column after column (the datasets' convention); a zero or
        # degenerate pair has no rotation (Gram-Schmidt would make it all zeros): refuse the row
        a, b = Q[:, 3:6], Q[:, 6:9]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        bad = np.where((na < 1e-6) | (nb < 1e-6) | (cross < 1e-6 * np.maximum(na * nb, 1e-12)))[0]
        if len(bad):
            k = int(bad[0])
            off = 1 if self.with_cmap else 0
            raise DataFormatError(
                f"{sel[k][4]}: field 'metadata[{sel[k][5]}][{off}] (q)': its 6-D rotation (entries 3:9) "
                f"{np.round(Q[k, 3:9], 6).tolist()} is zero or has parallel columns, so it is no rotation "
                f"({len(bad)} such rows); fix or drop those rows"
            )
        base[:, :3, :3] = rot6d_to_matrix(torch.as_tensor(Q[:, 3:9])).numpy()
        return base

    def _robot(self, b: GraspBatch) -> str:
        """The format's robot name for the grasps of ``b``: the one they were imported as, when the mapping
        table maps it to their hand, else the table's robot of their hand.

        Raises
        ------
        UsageError
            No robot of the table is this hand (a name of the hand's own would not import back, or would
            import as another hand: D(R,O)'s ``allegro`` is a left hand).
        """
        src = b.meta.get("source_robot")
        if src and self.table.get(src, {}).get("hand") == b.hand:
            return str(src)
        robot = next((r for r, m in self.table.items() if m["hand"] == b.hand), None)
        if robot is not None:
            return robot
        known = ", ".join(f"{r!r} = hand {m['hand']!r}" for r, m in sorted(self.table.items()))
        hint = ""
        if self.name == "dro" and b.hand == "allegro":
            hint = (
                " D(R,O)'s 'allegro' is a left hand (allegro_dro_left), not the built-in right-hand Allegro; "
                "export right-hand Allegro grasps as multidex or cmap (GenDexGrasp's 'allegro' is the right hand)."
            )
        raise UsageError(
            f"{self.name}: hand {b.hand!r} is no robot of this format ({MAPPING} section "
            f"{'robots' if self.table_key == 'robots' else 'gendexgrasp'}: {known}), so its grasps would not "
            f"import back.{hint} Add a robot for {b.hand!r} to {MAPPING.name} if the format has one"
        )

    def _check_cmap(self, b: GraspBatch) -> None:
        """Refuse grasps without contact maps (a zero map would be written as data)."""
        cm = b.extras.get("cmap")
        if cm is None:
            raise UsageError(
                f"cmap: the {len(b)} grasps of hand {b.hand!r} have no contact maps (extra 'cmap'); GenDexGrasp's "
                f"CMapDataset holds one per grasp ({CMAP_POINTS} values on its object point cloud), which "
                "intermash does not compute. Export them as multidex (the same poses without contact maps), "
                "or export grasps imported from a cmap file"
            )
        cm = np.asarray(cm)
        if cm.reshape(len(b), -1).shape[1] != CMAP_POINTS or not np.isfinite(cm).all():
            raise UsageError(
                f"cmap: the contact maps of hand {b.hand!r} have shape {cm.shape} (or non-finite values); "
                f"expected {len(b)} finite maps of {CMAP_POINTS} values"
            )

    def write(self, batches: list[GraspBatch], path: Path, **options) -> Path:
        from io import BytesIO

        from intermash_core import create
        from intermash_core.files import atomic_write_bytes

        path = Path(path)
        if path.is_dir():  # a folder gets a file named after the format inside it
            path = path / f"{self.name}{self.suffix}"
        meta, info = [], {}
        robots = [self._robot(b) for b in batches]  # every batch checked before any work
        if self.with_cmap:
            for b in batches:
                self._check_cmap(b)
        for b, robot in zip(batches, robots):
            hand = create("hands", b.hand, {"dtype": "float64"})
            own = b.meta.get("source_base_link") if robot == b.meta.get("source_robot") else None
            base_link = own or self.table[robot].get("base_link", hand.base_link)
            base = root_to_base(hand, b.joints, b.root_pose, base_link)
            if self.rot == "euler":
                head = np.concatenate(
                    [base[:, :3, 3], Rotation.from_matrix(base[:, :3, :3]).as_euler("XYZ")], 1
                )
            else:
                r6 = matrix_to_rot6d(torch.as_tensor(base[:, :3, :3])).numpy()
                head = np.concatenate([base[:, :3, 3], r6], 1)
            Q = np.concatenate([head, b.joints], 1)
            per = {}
            for i, oid in enumerate(b.object_ids):
                q = torch.as_tensor(Q[i], dtype=torch.float64)
                if self.with_cmap:
                    meta.append((torch.as_tensor(b.extras["cmap"][i]).reshape(-1, 1), q, oid, robot))
                else:
                    meta.append((q, oid, robot))
                per[oid] = per.get(oid, 0) + 1
            info[robot] = {
                "robot_name": robot,
                "num_total": len(b),
                "num_upper_object": max(per.values()),
                "num_per_object": per,
            }
        buf = BytesIO()
        torch.save({"info": info, "metadata": meta}, buf)
        return atomic_write_bytes(path, buf.getvalue())


class DROFormat(_CmapBase):
    name = "dro"
    description = "D(R,O) filtered CMapDataset .pt (q = xyz + XYZ Euler + joints; torch.load weights_only)"


class MultiDexFormat(_CmapBase):
    name = "multidex"
    description = "GenDexGrasp MultiDex .pt (q = t + rot6d + joints; torch.load weights_only)"
    table_key = "gendexgrasp"
    rot = "rot6d"


class CmapFormat(_CmapBase):
    name = "cmap"
    description = "GenDexGrasp CMapDataset .pt (contact map + q; torch.load weights_only)"
    table_key = "gendexgrasp"
    rot = "rot6d"
    with_cmap = True
