#!/usr/bin/env python
"""One grasp set under every protocol: dro, dga, dexgraspnet and geometric side by side.

    python bench/protocol_table.py --set dgn [--every 10] [--workers 2] [--json PATH]
    python bench/protocol_table.py --set dataset --hand allegro [--every 20]
    python bench/protocol_table.py --set FILE.grasps.safetensors

Sets: ``dgn`` = DexGraspNet's released, Isaac-validated grasps (../shared/assets, MJCF Shadow added with
``hand add``); ``dataset`` = the shipped dataset's accepted grasps of ``--hand`` (data/intermash-synth-v1); a
grasp file (e.g. from ``intermash sample``). ``--every k`` takes every k-th grasp.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from common import print_table, write_json  # the script's folder is on sys.path

from intermash_core import create, load_grasps

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ("dro", "dga", "dexgraspnet", "geometric")


def grasp_set(name: str, hand: str | None):
    """(label, hand, grasps, objects) of a set name or a grasp file."""
    from intermash_core.interfaces import resolve_object_set

    if name == "dgn":
        sys.path.insert(0, str(Path(__file__).parent))
        from dexgraspnet_diagnosis import _inputs

        h, g, objects = _inputs()
        return "DexGraspNet released (MJCF Shadow)", h, g, objects
    path = (
        ROOT / "data/intermash-synth-v1" / hand / "grasps.grasps.safetensors"
        if name == "dataset"
        else Path(name)
    )
    g = load_grasps(path)
    h = create("hands", hand or g.hand, {"dtype": "float64"})
    return (
        str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path),
        h,
        g,
        resolve_object_set(None, g.meta),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", required=True, help="dgn | dataset | a .grasps.safetensors file")
    ap.add_argument("--hand", default=None, help="the dataset's hand (--set dataset)")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--protocols", default=",".join(PROTOCOLS))
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    label, hand, grasps, objects = grasp_set(args.set, args.hand)
    grasps = grasps.select(np.arange(0, len(grasps), args.every))
    rows = []
    for proto in args.protocols.split(","):
        if proto == "geometric":
            ev = create("evaluators", "geometric", {})
        else:
            ev = create("evaluators", "sapien", {"protocol": proto, "workers": args.workers})
        t = time.perf_counter()
        with ev:
            s = ev.evaluate(hand, grasps, objects).summary
        rows.append(
            {
                "set": label,
                "hand": hand.name,
                "protocol": proto,
                "grasps": s.n,
                "errors": s.errors,
                "success": s.success_rate,
                "suc6": s.suc6,
                "suc1": s.suc1,
                "pen_mm_mean": s.penetration_mm_mean,
                "diversity": s.diversity,
                "seconds": time.perf_counter() - t,
            }
        )
        print(rows[-1], file=sys.stderr, flush=True)
    cols = [
        "set",
        "hand",
        "protocol",
        "grasps",
        "errors",
        "success",
        "suc6",
        "suc1",
        "pen_mm_mean",
        "diversity",
    ]
    print_table(rows, cols + ["seconds"], f"{label}: every {args.every}")
    write_json(args.json, rows, every=args.every)
    return 0


if __name__ == "__main__":
    sys.exit(main())
