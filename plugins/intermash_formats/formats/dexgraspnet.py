"""DexGraspNet ``.npy`` grasp files (protocols.md section 4.2).

Each ``<object code>.npy`` is a pickled object array of dicts ``{"qpos": {28 floats}, "scale": float}``:
22 MJCF joint angles ``robot0:*``, the palm rotation as static-XYZ Euler angles ``WRJRx, WRJRy, WRJRz``
(transforms3d ``sxyz``) and translation ``WRJTx, WRJTy, WRJTz``; the object is ``<code>/coacd/decomposed.obj``
times ``scale``. The pickle is read with a restricted unpickler (dicts, floats and arrays only).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from intermash_core.errors import DataFormatError
from intermash_core.interfaces import GraspFormat
from intermash_core.types import GraspBatch

from ..mapping import JointMapping, load_mapping

__all__ = ["DexGraspNetConfig", "DexGraspNetFormat"]

ROOT_KEYS = ("WRJRx", "WRJRy", "WRJRz", "WRJTx", "WRJTy", "WRJTz")


@dataclasses.dataclass
class DexGraspNetConfig:
    """Options of the ``dexgraspnet`` format."""

    hand: str = "shadow"  # target hand: the built-in shadow (mapped) or an MJCF hand with robot0:* joints
    meshes: str = ""  # DexGraspNet meshdata folder (<code>/coacd/decomposed.obj); recorded as the object set


class DexGraspNetFormat(GraspFormat):
    name = "dexgraspnet"
    description = "DexGraspNet .npy (pickled dicts; read with a restricted unpickler)"
    pickled = True
    suffix = None  # write() makes a folder (one .npy per object)

    def __init__(self, cfg: DexGraspNetConfig | None = None):
        self.cfg = cfg or DexGraspNetConfig()
        self.doc = load_mapping("dexgraspnet")

    def _mapping(self, hand_name=None):
        from intermash_core import create

        hand = create("hands", hand_name or self.cfg.hand, {"dtype": "float64"})
        return JointMapping(self.doc, hand)

    def read(self, path: Path, **options) -> list[GraspBatch]:
        from intermash_core.safe_pickle import load_npy_pickle

        path = Path(path)
        files = sorted(path.glob("*.npy")) if path.is_dir() else [path]
        if not files:
            raise DataFormatError(f"{path}: no .npy grasp files")
        mp = self._mapping(options.get("hand"))
        src_names = mp.source_joints
        batches = []
        for f in files:
            arr = load_npy_pickle(f)
            if arr.ndim != 1 or arr.dtype != object:
                raise DataFormatError(
                    f"{f}: expected a 1-D object array of grasp dicts, got {arr.dtype} {arr.shape}"
                )
            N = len(arr)
            src_q = np.zeros((N, len(src_names)))
            pose = np.tile(np.eye(4), (N, 1, 1))
            scales = np.zeros(N)
            for i, g in enumerate(arr):
                if not isinstance(g, dict) or "qpos" not in g or "scale" not in g:
                    raise DataFormatError(f"{f}: grasp {i} must be a dict with 'qpos' and 'scale'")
                qp = g["qpos"]
                missing = [k for k in [*src_names, *ROOT_KEYS] if k not in qp]
                if missing:
                    raise DataFormatError(f"{f}: grasp {i} field 'qpos' lacks {missing[:4]}")
                try:
                    src_q[i] = [float(qp[k]) for k in src_names]
                    r = [float(qp[k]) for k in ROOT_KEYS]
                    scales[i] = float(g["scale"])
                except (TypeError, ValueError):
                    raise DataFormatError(
                        f"{f}: grasp {i} has a non-numeric value in 'qpos' or 'scale'"
                    ) from None
                pose[i, :3, :3] = Rotation.from_euler("xyz", r[:3]).as_matrix()  # static x, y, z = sxyz
                pose[i, :3, 3] = r[3:]
            q, root = mp.to_hand(src_q, pose)
            meta = {"source_format": "dexgraspnet", "source_file": str(f), "unpickled": "restricted"}
            if self.cfg.meshes:
                meta["objects"] = {
                    "set": "mesh_folder",
                    "options": {"path": str(Path(self.cfg.meshes).resolve()), "centre": False},
                }
            batches.append(
                GraspBatch(mp.hand.name, mp.hand.joint_names, [f.stem] * N, scales, root, q, meta=meta)
            )
        return [GraspBatch.concatenate(batches)] if len(batches) > 1 else batches

    def write(self, batches: list[GraspBatch], path: Path, **options) -> Path:
        """One ``<object>.npy`` per object into the folder ``path`` (a plain object array, as DexGraspNet writes)."""
        from intermash_core.files import atomic_write_bytes

        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        import io

        for b in batches:
            mp = self._mapping(b.hand)
            src, pose = mp.to_source(b.joints, b.root_pose)
            eul = Rotation.from_matrix(pose[:, :3, :3]).as_euler("xyz")
            by_obj: dict[str, list] = {}
            for i, oid in enumerate(b.object_ids):
                qp = {n: float(v) for n, v in zip(mp.source_joints, src[i])}
                qp.update({k: float(v) for k, v in zip(ROOT_KEYS, [*eul[i], *pose[i, :3, 3]])})
                by_obj.setdefault(oid, []).append({"qpos": qp, "scale": float(b.object_scales[i])})
            for oid, rows in by_obj.items():
                arr = np.empty(len(rows), dtype=object)
                arr[:] = rows
                buf = io.BytesIO()
                np.save(buf, arr, allow_pickle=True)
                atomic_write_bytes(path / f"{oid}.npy", buf.getvalue())
        return path
