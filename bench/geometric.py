#!/usr/bin/env python
"""The `geometric` evaluator's throughput on DexGraspNet's released grasps (their MJCF Shadow hand and meshes).

    python bench/geometric.py [--assets ../shared/assets] [--grasps 200] [--json PATH]

Imports the released grasps with the `dexgraspnet` format, adds the MJCF hand they were made for (as `intermash
hand add` does) and evaluates N grasps spread over the set twice with a fresh cache folder: ``cold`` builds every
per-object structure (as on a fresh clone), ``warm`` finds them cached. Reports grasps per second of each pass.
Needs the reference assets (they are not shipped).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from common import print_table, write_json  # the script's folder is on sys.path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--assets", default=str(REPO.parent / "shared" / "assets"))
    ap.add_argument("--grasps", type=int, default=200)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    assets = Path(args.assets)
    if not (assets / "grasps" / "dexgraspnet_samples").is_dir():
        print(f"bench/geometric.py: the reference assets are not at {assets} (--assets)", file=sys.stderr)
        return 2
    tmp = Path(tempfile.mkdtemp(prefix="intermash-bench-geometric-"))
    os.environ["INTERMASH_CACHE_DIR"] = str(tmp / "cache")  # cold: nothing cached yet
    os.environ["INTERMASH_HOME"] = str(tmp / "home")

    import numpy as np

    from intermash_core import create
    from intermash_hands.cli import add_hand
    from intermash_hands.embodiment import load_embodiment

    mp, _ = add_hand(
        assets / "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml",
        "bench_shadow_mjcf",
        out=tmp,
    )
    hand = load_embodiment(mp, dtype="float64")
    fmt = create(
        "grasp_formats",
        "dexgraspnet",
        {"meshes": str(assets / "objects/dexgraspnet_samples"), "hand": "bench_shadow_mjcf"},
    )
    [batch] = fmt.read(assets / "grasps" / "dexgraspnet_samples")
    n = min(args.grasps, len(batch))
    batch = batch.select(np.linspace(0, len(batch) - 1, n).round().astype(int))  # spread over every object
    objects = create("object_sets", "mesh_folder", batch.meta["objects"]["options"])
    rows = []
    for label in ("cold", "warm"):
        ev = create("evaluators", "geometric")
        t = time.perf_counter()
        rep = ev.evaluate(hand, batch, objects)
        dt = time.perf_counter() - t
        rows.append(
            {
                "pass": label,
                "grasps": len(batch),
                "objects": len(set(batch.object_ids)),
                "seconds": round(dt, 2),
                "grasps_per_s": round(len(batch) / dt, 1),
                "success_rate": round(rep.summary.success_rate, 4),
                "penetration_mm_mean": round(rep.summary.penetration_mm_mean, 3),
            }
        )
    rows[1]["warm_over_cold"] = round(rows[0]["seconds"] / rows[1]["seconds"], 2)
    print_table(rows, list(rows[1]), "geometric evaluator on DexGraspNet's released grasps")
    if args.json:
        write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
