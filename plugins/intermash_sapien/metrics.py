"""Summary figures of an evaluation run (definitions in docs/evaluation.md)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from intermash_core.metrics import joint_diversity
from intermash_core.types import EvalSummary, GraspBatch, GraspResult

__all__ = ["summarize"]


def _std_mean(x: np.ndarray, ddof: int) -> float:
    return joint_diversity(x, ddof)


def summarize(results: list[GraspResult], grasps: GraspBatch, protocol: str, spec_hash: str) -> EvalSummary:
    """Aggregate per-grasp results (in input order).

    * ``success_rate``: successes / evaluated grasps (errors excluded).
    * ``suc6`` / ``suc1``: every / at least one disturbance direction kept the object.
    * ``penetration_mm_mean`` / ``_max``: over evaluated grasps.
    * ``diversity``: mean over joints of the (unbiased) std of joint values over successful grasps, pooled
      over objects (D(R,O)); ``diversity_with_root`` adds the root translation and XYZ Euler angles.
      ``extra.diversity_dga``: per object std (ddof 0) over Suc.6 grasps, averaged (DexGrasp Anything).
    """
    ok = [r for r in results if r.error is None]
    n_ok = len(ok)
    succ = np.array([bool(r.success) for r in ok])
    suc6 = np.array([bool(r.per_direction_ok) and all(r.per_direction_ok) for r in ok])
    suc1 = np.array([bool(r.per_direction_ok) and any(r.per_direction_ok) for r in ok])
    pen = np.array([r.penetration_mm for r in ok], dtype=float)
    idx_s = np.array([r.index for r in ok])[succ] if n_ok else np.array([], dtype=int)
    q = grasps.joints[idx_s] if len(idx_s) else np.zeros((0, len(grasps.joint_names)))
    root = grasps.root_pose[idx_s] if len(idx_s) else np.zeros((0, 4, 4))
    eul = Rotation.from_matrix(root[:, :3, :3]).as_euler("XYZ") if len(root) else np.zeros((0, 3))
    full = np.concatenate([root[:, :3, 3], eul, q], axis=1) if len(root) else np.zeros((0, 6 + q.shape[1]))
    idx6 = np.array([r.index for r in ok])[suc6] if n_ok else np.array([], dtype=int)
    per_obj = []
    for oid in sorted({grasps.object_ids[i] for i in idx6}):
        sel = [i for i in idx6 if grasps.object_ids[i] == oid]
        if len(sel) >= 2:
            per_obj.append(_std_mean(grasps.joints[sel], 0))
    timing = {}
    for k in ("geometry", "build", "simulate", "decompose"):
        vals = [r.timing_s.get(k, 0.0) for r in ok]
        timing[f"{k}_s_mean"] = float(np.mean(vals)) if vals else 0.0

    def frac(a):
        return float(a.mean()) if len(a) else 0.0

    return EvalSummary(
        n=len(results),
        errors=len(results) - n_ok,
        success_rate=frac(succ),
        suc6=frac(suc6),
        suc1=frac(suc1),
        penetration_mm_mean=float(pen.mean()) if len(pen) else float("nan"),
        penetration_mm_max=float(pen.max()) if len(pen) else float("nan"),
        diversity=_std_mean(q, 1),
        diversity_with_root=_std_mean(full, 1),
        contacts_mean=float(np.mean([r.contacts for r in ok])) if ok else 0.0,
        protocol=protocol,
        spec_hash=spec_hash,
        extra={
            "diversity_dga": float(np.mean(per_obj)) if per_obj else float("nan"),
            "successes": int(succ.sum()),
        },
        timing=timing,
    )
