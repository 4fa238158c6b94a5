"""The ``geometric`` evaluator: penetration and contact checks without a simulator."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from intermash_core.files import atomic_write_json
from intermash_core.interfaces import EvalReport, Evaluator
from intermash_core.interfaces.embodiment import FINGER_NAMES, KEYPOINT_NAMES
from intermash_core.types import GraspResult

__all__ = ["GeometricConfig", "GeometricEvaluator"]


@dataclasses.dataclass
class GeometricConfig:
    """Options of the ``geometric`` evaluator."""

    surface_points: int = 4096
    contact_threshold_mm: float = 2.0  # a link with a surface point this close to the object touches it
    max_penetration_mm: float = 5.0  # success: penetration at most this ...
    min_contacts: int = 2  # ... and at least this many links touching
    seed: int = 0


class GeometricEvaluator(Evaluator):
    """Per grasp: penetration depth (exact inside test), links in contact, fingertip distance to the surface,
    self-penetration of the hand's proxies. ``success`` = penetration and contact thresholds both met."""

    name = "geometric"

    def __init__(self, cfg: GeometricConfig | None = None):
        self.cfg = cfg or GeometricConfig()

    def evaluate(self, hand, grasps, objects, out_dir=None, progress=None) -> EvalReport:
        import hashlib
        import json

        from intermash_core.geometry.mesh_query import MeshQuery

        from .metrics import summarize

        h = hand.to(dtype="float64")
        s = h.surface_samples(self.cfg.surface_points, seed=self.cfg.seed)
        link = s.link_index.numpy()
        tips = [KEYPOINT_NAMES.index(f"{f}_tip") for f in FINGER_NAMES]
        tips = [t for t in tips if bool(h.keypoint_mask[t])]
        results, queries = [], {}
        for i in range(len(grasps)):
            key = (grasps.object_ids[i], float(grasps.object_scales[i]))
            if key not in queries:
                o = objects[key[0]]
                queries = {key: MeshQuery(o.vertices * key[1], o.faces)}
            q_ = queries[key]
            q = torch.as_tensor(grasps.joints[i])[None]
            root = torch.as_tensor(grasps.root_pose[i])[None]
            with torch.no_grad():
                pts = h.surface_points(q, s, root)[0].numpy()
                kp = h.keypoints(q, root)[0].numpy()
                selfpen = float(h.self_penetration(q, root)[0]) if hasattr(h, "self_penetration") else 0.0
            sd = q_.signed_distance(pts)
            depth = float(np.clip(-sd, 0, None).max(initial=0.0) * 1000)
            touching = {int(lk) for lk in np.unique(link[sd <= self.cfg.contact_threshold_mm / 1000])}
            tip_d = float(np.mean(np.abs(q_.signed_distance(kp[tips]))) * 1000) if tips else float("nan")
            ok = depth <= self.cfg.max_penetration_mm and len(touching) >= self.cfg.min_contacts
            results.append(
                GraspResult(
                    i,
                    bool(ok),
                    [],
                    [],
                    depth,
                    len(touching),
                    None,
                    {},
                    {"fingertip_distance_mm": tip_d, "self_penetration_mm": selfpen * 1000},
                )
            )
            if progress is not None:
                progress(i + 1, len(grasps))
        sh = hashlib.sha256(json.dumps(dataclasses.asdict(self.cfg), sort_keys=True).encode()).hexdigest()[
            :16
        ]
        summary = summarize(results, grasps, "geometric", sh)
        if out_dir is not None:
            from intermash_core.files import append_jsonl

            out = Path(out_dir)
            out.mkdir(parents=True, exist_ok=True)
            (out / "results.jsonl").unlink(missing_ok=True)
            append_jsonl(out / "results.jsonl", [r.to_json() for r in results])
            atomic_write_json(out / "summary.json", summary.to_json())
        return EvalReport(results, summary)
