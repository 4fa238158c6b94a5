"""``intermash quickstart``: the main job on the built-in defaults, small enough for a laptop CPU.

Each stage uses only registered components; stages whose plugins are not installed are skipped and say so.
Results go to ``--out`` (``report.json`` plus each stage's files); a rerun resumes finished stages.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from intermash_core.files import atomic_write_json

__all__ = ["QuickstartConfig", "run_quickstart"]


@dataclasses.dataclass
class QuickstartConfig:
    out: str = "runs/quickstart"
    hands: list[str] = dataclasses.field(default_factory=lambda: ["allegro", "barrett", "shadow", "human"])
    seed: int = 0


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


def run_quickstart(cfg: QuickstartConfig, progress=print) -> dict:
    """Run every available stage; returns the report (also written to ``out/report.json``)."""
    from intermash_core.config import save_resolved

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_resolved(cfg, out)
    report_path = out / "report.json"
    report = json.loads(report_path.read_text()) if report_path.is_file() else {"stages": {}}
    stages = [("hands", _stage_hands)]
    for name, fn in stages:
        if name in report["stages"]:
            progress(f"[{name}] done earlier (resuming)")
            continue
        progress(f"[{name}] running")
        t = time.perf_counter()
        report["stages"][name] = {"result": fn(cfg, out), "seconds": round(time.perf_counter() - t, 2)}
        atomic_write_json(report_path, report)
    return report
