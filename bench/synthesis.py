#!/usr/bin/env python
"""Grasp synthesis: accepted grasps, dro success before/after the filter, diversity, penetration, seconds per grasp.

    python bench/synthesis.py [--runs DATASET_OR_RUNS] [--hands allegro,barrett,shadow,human] [--json PATH]
    python bench/synthesis.py --fresh 8 [--per-object 8] [--iterations 800] [--recipes]   # new runs, cold + warm

Default: the figures of the runs a dataset was made from (``--runs``: the shipped ``data/intermash-synth-v1``,
whose ``<hand>/summary.json`` the synthesis job measured, or a folder of ``intermash data synth`` runs).
``--fresh N``: run a job per hand on N train objects (spread over the split) twice, first with an empty cache
folder (``cold``: every SDF grid and convex decomposition is built, as on a fresh clone) and then again with
that cache filled (``warm``), and report both. ``seconds_per_accepted_grasp`` is the optimisation time per
accepted grasp (as the job measures it); ``cold_s_per_accepted`` / ``warm_s_per_accepted`` are the job's whole
wall time (grids, decompositions, optimisation, simulation) per accepted grasp. ``--recipes`` uses each hand's
dataset recipe (data/recipes/intermash-synth-v1: its per-object count and iterations; ``--per-object`` and
``--iterations`` are then ignored) with the given object count.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import print_table, write_json  # the script's folder is on sys.path

REPO = Path(__file__).resolve().parents[1]
COLUMNS = [
    "hand",
    "objects",
    "candidates",
    "accepted",
    "success_before",
    "success_after",
    "diversity",
    "seconds_per_accepted_grasp",
    "seconds_per_candidate",
    "penetration_mm_mean",
    "penetration_mm_p95",
    "penetration_mm_max",
    "iterations",
]
FRESH = ["cold_s_per_accepted", "warm_s_per_accepted", "cold_wall_s", "warm_wall_s"]


def row_from_summary(s: dict, source: str) -> dict:
    r = {k: s.get(k) for k in COLUMNS}
    r["source"] = source
    if s.get("filter_seconds") and s.get("candidates"):
        r["filter_s_per_candidate"] = s["filter_seconds"] / s["candidates"]
    return r


def _summary_path(root: Path, hand: str) -> Path:
    from intermash_core.dataset import is_dataset

    return root / hand / "summary.json" if not is_dataset(root) else root / hand / "summary.json"


def _fresh_run(hand: str, args, cache: Path, out: Path) -> tuple[dict, float]:
    cmd = [sys.executable, "-m", "intermash_core.cli", "data", "synth", "--hand", hand, "--out", str(out)]
    if args.recipes:
        cmd += ["--config", str(REPO / "data" / "recipes" / "intermash-synth-v1" / f"{hand}.yaml")]
    else:
        cmd += ["--per-object", str(args.per_object), f"synthesis.iterations={args.iterations}"]
    cmd += [
        f"max_objects={args.fresh}",
        f"batch_objects={args.fresh}",
        f"workers={args.workers}",
        "recheck=false",
    ]
    env = {**os.environ, "INTERMASH_CACHE_DIR": str(cache)}
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"{hand}: synthesis failed:\n{r.stderr[-3000:]}")
    return json.loads((out / "summary.json").read_text()), wall


def main(argv=None) -> int:
    from intermash_core.dataset import default_dataset

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--runs", type=Path, default=default_dataset(), help="a dataset folder or a folder of runs"
    )
    ap.add_argument("--hands", default="allegro,barrett,shadow,human")
    ap.add_argument(
        "--fresh", type=int, default=0, help="run fresh jobs (cold, then warm) on this many objects"
    )
    ap.add_argument("--per-object", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=800)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--recipes", action="store_true", help="fresh runs use the dataset recipes")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    for h in args.hands.split(","):
        if args.fresh:
            with tempfile.TemporaryDirectory(prefix=f"intermash-bench-synth-{h}-") as tmp:
                cache = Path(tmp) / "cache"
                s_cold, w_cold = _fresh_run(h, args, cache, Path(tmp) / "cold")
                s_warm, w_warm = _fresh_run(h, args, cache, Path(tmp) / "warm")
            r = row_from_summary(s_warm, "fresh")
            acc = max(1, s_warm["accepted"])
            r.update(
                cold_wall_s=w_cold,
                warm_wall_s=w_warm,
                cold_s_per_accepted=w_cold / max(1, s_cold["accepted"]),
                warm_s_per_accepted=w_warm / acc,
            )
            rows.append(r)
            continue
        p = _summary_path(args.runs, h)
        if not p.is_file():
            print(f"{h}: no {p}; skipped")
            continue
        rows.append(row_from_summary(json.loads(p.read_text()), str(p)))
    if not rows:
        print("nothing to report")
        return 1
    print_table(rows, COLUMNS + (FRESH if args.fresh else []), "Grasp synthesis (dro filter)")
    write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
