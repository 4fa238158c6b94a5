"""``intermash data synth``: synthesise grasps object by object, filter them in SAPIEN, resume after interruption."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from intermash_core.files import atomic_write_json
from intermash_core.types import GraspBatch

from .synthesis import GraspSynthesizer, SynthesisConfig

__all__ = ["SynthJobConfig", "run_synthesis"]


@dataclasses.dataclass
class SynthJobConfig:
    """A synthesis run (``intermash data synth``; every field can be given as ``key=value``)."""

    hand: str = "allegro"
    objects: str = "primitives"  # object set name or a mesh folder
    split: str = "train"  # train | test | all
    per_object: int = 12  # candidates optimised per object
    max_objects: int = 0  # 0: every object of the split; N: N objects spread evenly over it
    seed: int = 0
    protocol: str = "dro"  # SAPIEN protocol used to filter
    workers: int = 2
    device: str = "cpu"
    synthesis: SynthesisConfig = dataclasses.field(default_factory=SynthesisConfig)


def _objects(cfg: SynthJobConfig):
    from intermash_sapien.cli import resolve_objects

    return resolve_objects(cfg.objects, {})


def run_synthesis(cfg: SynthJobConfig, out: Path, progress=None) -> dict:
    """Run (or resume) a synthesis job into ``out``; returns the summary (also ``out/summary.json``).

    ``progress(kind, done, total, label)`` is called with kind ``"objects"`` and ``"iterations"``.
    """
    from intermash_core import create, load_grasps, save_grasps
    from intermash_core.config import save_resolved
    from intermash_core.geometry.sdf_grid import build_sdf_grid
    from intermash_sapien.cli import objects_reference

    out = Path(out)
    (out / "raw").mkdir(parents=True, exist_ok=True)
    (out / "accepted").mkdir(parents=True, exist_ok=True)
    save_resolved(cfg, out)
    hand = create("hands", cfg.hand, {"dtype": "float32", "device": cfg.device})
    objects = _objects(cfg)
    all_ids = objects.ids(None if cfg.split == "all" else cfg.split)
    ids = all_ids
    if cfg.max_objects and cfg.max_objects < len(all_ids):
        ids = [all_ids[i] for i in np.linspace(0, len(all_ids) - 1, cfg.max_objects).round().astype(int)]
    seed_index = {oid: i for i, oid in enumerate(all_ids)}  # an object's seed does not depend on the subset
    meta_objects = objects_reference(cfg.objects, {})
    synth = GraspSynthesizer(hand, cfg.synthesis, device=cfg.device)
    timing = {}
    for k, oid in enumerate(ids):
        raw_path = out / "raw" / f"{_safe(oid)}.grasps.safetensors"
        if progress:
            progress("objects", k, len(ids), oid)
        if raw_path.is_file():
            continue  # finished before: resume
        o = objects[oid]
        t0 = time.perf_counter()
        sdf = build_sdf_grid(o.vertices, o.faces, resolution=cfg.synthesis.sdf_resolution)
        hull = o.to_trimesh().convex_hull
        rng = np.random.default_rng([cfg.seed, seed_index[oid]])
        face = rng.choice(len(hull.faces), size=2000, p=hull.area_faces / hull.area_faces.sum())
        w = rng.dirichlet([1, 1, 1], size=2000)
        pts = np.einsum("nj,njd->nd", w, hull.triangles[face])
        gen = torch.Generator().manual_seed(
            int(np.random.SeedSequence([cfg.seed, seed_index[oid]]).generate_state(1)[0])
        )
        res = synth.optimize(
            sdf,
            pts,
            hull.face_normals[face],
            cfg.per_object,
            gen,
            progress=(lambda d, n, _o=oid: progress("iterations", d, n, _o)) if progress else None,
        )
        dt = time.perf_counter() - t0
        B = len(res.joints)
        b = GraspBatch(
            hand.name,
            hand.joint_names,
            [oid] * B,
            np.ones(B),
            res.root_pose,
            res.joints,
            extras={**res.energy, "synthesis_seconds": np.full(B, dt / B)},
            meta={"source": "intermash data synth", "objects": meta_objects, "seed": cfg.seed},
        )
        save_grasps(raw_path, b)
        timing[oid] = dt
    # filter in SAPIEN (resumable per object)
    ev = create("evaluators", "sapien", {"protocol": cfg.protocol, "workers": cfg.workers, "seed": cfg.seed})
    h64 = create("hands", cfg.hand, {"dtype": "float64"})
    n_raw = n_acc = 0
    pen, synth_s = [], 0.0
    t_filter = time.perf_counter()
    for k, oid in enumerate(ids):
        raw = load_grasps(out / "raw" / f"{_safe(oid)}.grasps.safetensors")
        if progress:
            progress("filter", k, len(ids), oid)
        rep = ev.evaluate(h64, raw, objects, out_dir=out / "eval" / _safe(oid))
        ok = np.array([bool(r.success) for r in rep.results])
        n_raw += len(raw)
        n_acc += int(ok.sum())
        synth_s += float(raw.extras["synthesis_seconds"].sum())
        pen.extend(r.penetration_mm for r in rep.results if r.success)
        acc = raw.select(np.where(ok)[0])
        acc.extras["penetration_mm"] = np.array([r.penetration_mm for r in rep.results if r.success])
        save_grasps(out / "accepted" / f"{_safe(oid)}.grasps.safetensors", acc)
    filter_s = time.perf_counter() - t_filter
    accepted = [load_grasps(p) for p in sorted((out / "accepted").glob("*.grasps.safetensors"))]
    accepted = [a for a in accepted if len(a)]
    merged = GraspBatch.concatenate(accepted) if accepted else None
    if merged is not None:
        save_grasps(out / "grasps.grasps.safetensors", merged)
        # success after filtering: the accepted set evaluated again from scratch
        after = ev.evaluate(h64, merged, objects, out_dir=out / "eval_accepted").summary.success_rate
    else:
        after = float("nan")
    summary = {
        "hand": cfg.hand,
        "objects": len(ids),
        "candidates": n_raw,
        "accepted": n_acc,
        "success_before": n_acc / n_raw if n_raw else float("nan"),
        "success_after": after,
        "penetration_mm_mean": float(np.mean(pen)) if pen else float("nan"),
        "penetration_mm_max": float(np.max(pen)) if pen else float("nan"),
        "penetration_mm_p95": float(np.percentile(pen, 95)) if pen else float("nan"),
        "synthesis_seconds": synth_s,
        "seconds_per_candidate": synth_s / n_raw if n_raw else float("nan"),
        "seconds_per_accepted_grasp": synth_s / n_acc if n_acc else float("nan"),
        "filter_seconds": filter_s,  # wall time of this call's filtering (less after a resume)
        "protocol": cfg.protocol,
        "iterations": cfg.synthesis.iterations,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary


def _safe(oid: str) -> str:
    return oid.replace("/", "__")
