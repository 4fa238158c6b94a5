"""``intermash quickstart``: the main job on the built-in defaults, small enough for a laptop CPU.

Stages (each uses registered components only; results go to ``--out``: ``report.json`` plus each stage's files;
a rerun resumes finished stages, and the synthesis and encoding stages resume inside themselves):

1. ``hands``: every built-in hand loads and poses (FK + surface points).
2. ``synth``: grasps for one hand on a few built-in objects, optimised and filtered in SAPIEN.
3. ``encode``: the accepted grasps as InterMASH tokens (token shards + statistics), with the decoded hand
   surface's L1 Chamfer distance to the real one.
4. ``ik``: the tokens decoded and solved back to joint angles (patch-wise IK).
5. ``eval_ik``: the IK grasps evaluated in SAPIEN again (does geometry -> joints keep the grasp?).

The generator stage joins when the generator lands.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from intermash_core.files import atomic_write_json
from intermash_synth.job import SynthJobConfig
from intermash_synth.synthesis import SynthesisConfig

__all__ = ["QuickstartConfig", "run_quickstart"]


def _small_synth() -> SynthJobConfig:
    return SynthJobConfig(
        hand="allegro", per_object=8, max_objects=4, workers=2, synthesis=SynthesisConfig(iterations=800)
    )


@dataclasses.dataclass
class QuickstartConfig:
    """The quickstart run (``intermash quickstart key=value ...``, e.g. ``synth.hand=shadow``)."""

    out: str = "runs/quickstart"
    hands: list[str] = dataclasses.field(default_factory=lambda: ["allegro", "barrett", "shadow", "human"])
    seed: int = 0
    synth: SynthJobConfig = dataclasses.field(default_factory=_small_synth)
    representation: str = "intermash"
    ik_batch_size: int = 64


def _stage_hands(cfg: QuickstartConfig, out: Path) -> dict:
    import torch

    from intermash_core import create

    rows = {}
    for name in cfg.hands:
        h = create("hands", name, {"dtype": "float32"})
        q = h.random_q(256, generator=torch.Generator().manual_seed(cfg.seed))
        s = h.surface_samples(2048, seed=cfg.seed)
        t = time.perf_counter()
        pts = h.surface_points(q, s)
        dt = time.perf_counter() - t
        rows[name] = {
            "dof": h.num_dof,
            "joints": h.num_joints,
            "links": len(h.link_names),
            "fingers": list(getattr(h, "finger_names", ())),
            "fk_plus_2048_points_ms_per_256_configs": round(dt * 1000, 2),
            "extent_cm": round(float((pts.amax(1) - pts.amin(1)).norm(dim=-1).mean()) * 100, 1),
        }
    return rows


def _stage_synth(cfg: QuickstartConfig, out: Path) -> dict:
    from intermash_synth.job import run_synthesis

    s = dataclasses.replace(cfg.synth, seed=cfg.seed)
    summary = run_synthesis(s, out / "synth")
    keys = ("hand", "objects", "candidates", "accepted", "success_before", "success_after")
    return {**{k: summary[k] for k in keys}, "penetration_mm_mean": summary["penetration_mm_mean"]}


def _grasps_to_encode(out: Path) -> Path:
    merged = out / "synth" / "grasps.grasps.safetensors"
    if merged.is_file():
        return merged
    from intermash_core.errors import DataFormatError

    raise DataFormatError(
        f"{out / 'synth'}: no grasp passed the SAPIEN filter, so there is nothing to encode; "
        "raise synth.per_object or synth.synthesis.iterations and rerun"
    )


def _stage_encode(cfg: QuickstartConfig, out: Path) -> dict:
    import torch

    from intermash_core import create, load_grasps
    from intermash_core.interfaces import resolve_object_set
    from intermash_core.token_file import SUFFIX, load_tokens
    from intermash_tokens.encode_job import EncodeJob, run_encode

    src = _grasps_to_encode(out)
    t = time.perf_counter()
    summary = run_encode(EncodeJob(representation=cfg.representation), src, out / "tokens")
    dt = time.perf_counter() - t
    shards = [load_tokens(f) for f in sorted((out / "tokens").rglob(f"*{SUFFIX}"))]
    g = load_grasps(src)
    rep = create("representations", cfg.representation)
    h = create("hands", g.hand, {"dtype": "float64"})
    samples = h.surface_samples(20_000, seed=cfg.seed)
    objects = resolve_object_set(None, g.meta)
    object_gt = {}  # (object id, scale) -> ground-truth object points, shared by the grasps on one object
    hand_cd, obj_cd = [], []
    from scipy.spatial import cKDTree

    for sh in shards:
        dec = rep.decode(sh.tokens.double(), resolution=160)
        with torch.no_grad():
            gt = h.surface_points(torch.as_tensor(sh.joints), samples, torch.as_tensor(sh.root_pose)).numpy()
        for i in range(len(sh)):
            p = dec.hand_points[i].reshape(-1, 3).numpy()
            hand_cd.append(cKDTree(gt[i]).query(p)[0].mean() + cKDTree(p).query(gt[i])[0].mean())
            o = dec.object_points[i].reshape(-1, 3).numpy()
            key = (sh.object_ids[i], float(sh.object_scales[i]))
            if key not in object_gt:
                object_gt[key] = objects[key[0]].sample_points(20_000, seed=cfg.seed, scale=key[1])[0]
            og = object_gt[key]
            obj_cd.append(cKDTree(og).query(o)[0].mean() + cKDTree(o).query(og)[0].mean())
    return {
        "grasps": len(g),
        "tokens": int(summary.get("tokens", sum(len(s) for s in shards))),
        "failed_left_out": summary.get("failed_left_out", len(summary["failed"])),
        "seconds": round(dt, 2),
        "hand_cd_l1_mm": round(float(np.mean(hand_cd)) * 1000, 3) if hand_cd else None,
        "object_cd_l1_mm": round(float(np.mean(obj_cd)) * 1000, 3) if obj_cd else None,
        "floats_per_grasp": rep.floats_per_grasp(),
    }


def _stage_ik(cfg: QuickstartConfig, out: Path) -> dict:
    from intermash_core import save_grasps
    from intermash_core.interfaces import solve_token_shards
    from intermash_core.token_file import SUFFIX, load_tokens

    shards = [load_tokens(f) for f in sorted((out / "tokens").rglob(f"*{SUFFIX}"))]
    t = time.perf_counter()
    batch = solve_token_shards(shards, "patch", {"batch_size": cfg.ik_batch_size})
    dt = time.perf_counter() - t
    save_grasps(out / "ik.grasps.safetensors", batch)
    truth = np.concatenate([s.joints for s in shards])
    return {
        "grasps": len(batch),
        "residual_mm_mean": round(float(batch.extras["ik_residual_m"].mean()) * 1000, 3),
        "success_rate": float(batch.extras["ik_success"].mean()),
        "joint_err_rad_mean": round(float(np.abs(batch.joints - truth).mean()), 4),
        "seconds_per_sample": round(dt / max(1, len(batch)), 4),
    }


def _stage_eval_ik(cfg: QuickstartConfig, out: Path) -> dict:
    from intermash_core import create, load_grasps
    from intermash_core.interfaces import resolve_object_set

    g = load_grasps(out / "ik.grasps.safetensors")
    ev = create(
        "evaluators",
        "sapien",
        {"protocol": cfg.synth.protocol, "workers": cfg.synth.workers, "seed": cfg.seed},
    )
    hand = create("hands", g.hand, {"dtype": "float64"})
    rep = ev.evaluate(hand, g, resolve_object_set(None, g.meta), out_dir=out / "eval_ik")
    s = rep.summary
    return {
        "protocol": cfg.synth.protocol,
        "grasps": len(g),
        "success_rate": s.success_rate,
        "penetration_mm_mean": s.penetration_mm_mean,
        "note": "the encoded grasps all passed this protocol before encoding",
    }


def run_quickstart(cfg: QuickstartConfig, progress=print) -> dict:
    """Run every available stage; returns the report (also written to ``out/report.json``)."""
    from intermash_core.config import save_resolved

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_resolved(cfg, out)
    report_path = out / "report.json"
    report = json.loads(report_path.read_text()) if report_path.is_file() else {"stages": {}}
    stages = [
        ("hands", _stage_hands),
        ("synth", _stage_synth),
        ("encode", _stage_encode),
        ("ik", _stage_ik),
        ("eval_ik", _stage_eval_ik),
    ]
    for name, fn in stages:
        if name in report["stages"]:
            progress(f"[{name}] done earlier (resuming)")
            continue
        progress(f"[{name}] running")
        t = time.perf_counter()
        report["stages"][name] = {"result": fn(cfg, out), "seconds": round(time.perf_counter() - t, 2)}
        atomic_write_json(report_path, report)
    return report
