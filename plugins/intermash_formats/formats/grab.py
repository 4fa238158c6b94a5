"""GRAB-style MANO parameter files (``.npz``; the layout intermash reads, docs/data.md):

``global_orient`` (N, 3) axis-angle, ``hand_pose`` (N, 45) axis-angle of the 15 finger joints (MANO order),
``transl`` (N, 3) metres, optional ``betas`` (10,) or (N, 10) (the first row is used), ``object_name`` (N,) str,
optional ``object_scale`` (N,). MANO's convention: ``v = R (v_shaped_posed - J0) + J0 + transl`` with ``R`` from
``global_orient``, so the wrist (base) pose is ``[R | J0 + transl]``. Target: the ``mano`` hand (needs the user's
MANO model file). Read with ``allow_pickle=False``.
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np
import torch

from intermash_core.errors import DataFormatError
from intermash_core.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from intermash_core.interfaces import GraspFormat
from intermash_core.types import GraspBatch

__all__ = ["GrabConfig", "GrabFormat"]


@dataclasses.dataclass
class GrabConfig:
    """Options of the ``grab`` format."""

    hand: str = "mano"
    model_path: str = ""  # MANO model for the target hand (default: $INTERMASH_MANO_MODEL)
    meshes: str = ""


class GrabFormat(GraspFormat):
    name = "grab"
    description = "GRAB-style MANO parameters .npz (global_orient, hand_pose, transl, betas, object_name)"
    pickled = False
    suffix = ".npz"  # write() makes one file

    def __init__(self, cfg: GrabConfig | None = None):
        self.cfg = cfg or GrabConfig()

    def _hand(self, betas):
        from intermash_core import create

        opts = {"dtype": "float64", "betas": [float(b) for b in betas]}
        if self.cfg.model_path:
            opts["model_path"] = self.cfg.model_path
        return create("hands", self.cfg.hand, opts)

    def read(self, path: Path, **options) -> list[GraspBatch]:
        path = Path(path)
        files = sorted(path.glob("*.npz")) if path.is_dir() else [path]
        out = []
        for f in files:
            try:
                z = dict(np.load(f, allow_pickle=False))
            except Exception as exc:
                raise DataFormatError(f"{f}: not a readable .npz ({exc})") from None
            for k, shape in (("global_orient", 3), ("hand_pose", 45), ("transl", 3)):
                if k not in z:
                    raise DataFormatError(f"{f}: field {k!r} is missing")
                if z[k].ndim != 2 or z[k].shape[1] != shape:
                    raise DataFormatError(f"{f}: field {k!r} has shape {z[k].shape}, expected (N, {shape})")
            N = len(z["global_orient"])
            for k in ("hand_pose", "transl"):
                if len(z[k]) != N:
                    raise DataFormatError(f"{f}: field {k!r} has {len(z[k])} rows, 'global_orient' has {N}")
            if "object_name" not in z or len(z["object_name"]) != N:
                raise DataFormatError(f"{f}: field 'object_name' must hold one name per grasp ({N})")
            betas = (
                np.asarray(z.get("betas", np.zeros(10)), dtype=np.float64).reshape(-1, 10)[0]
                if "betas" in z
                else np.zeros(10)
            )
            hand = self._hand(betas)
            J0 = hand._J[0].double().cpu().numpy()
            R = axis_angle_to_matrix(torch.as_tensor(z["global_orient"], dtype=torch.float64)).numpy()
            root = np.tile(np.eye(4), (N, 1, 1))
            root[:, :3, :3] = R
            root[:, :3, 3] = J0 + z["transl"]
            scales = np.asarray(z.get("object_scale", np.ones(N)), dtype=np.float64)
            meta = {"source_format": "grab", "source_file": str(f), "betas": betas.tolist()}
            if self.cfg.meshes:
                meta["objects"] = {
                    "set": "mesh_folder",
                    "options": {"path": str(Path(self.cfg.meshes).resolve())},
                }
            out.append(
                GraspBatch(
                    hand.name,
                    hand.joint_names,
                    [str(s) for s in z["object_name"]],
                    scales,
                    root,
                    np.asarray(z["hand_pose"], dtype=np.float64),
                    meta=meta,
                )
            )
        return [GraspBatch.concatenate(out)] if len(out) > 1 else out

    def write(self, batches: list[GraspBatch], path: Path, **options) -> Path:
        from intermash_core.files import atomic_write_bytes

        b = GraspBatch.concatenate(batches)
        betas = np.asarray(b.meta.get("betas", np.zeros(10)), dtype=np.float64)
        hand = self._hand(betas)
        J0 = hand._J[0].double().cpu().numpy()
        go = matrix_to_axis_angle(torch.as_tensor(b.root_pose[:, :3, :3])).numpy()
        buf = io.BytesIO()
        np.savez(
            buf,
            global_orient=go,
            hand_pose=b.joints,
            transl=b.root_pose[:, :3, 3] - J0,
            betas=betas,
            object_name=np.asarray(b.object_ids),
            object_scale=b.object_scales,
        )
        path = Path(path)
        if path.is_dir():  # a folder gets a file named after the format inside it
            path = path / f"{self.name}{self.suffix}"
        return atomic_write_bytes(path, buf.getvalue())
