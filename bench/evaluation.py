#!/usr/bin/env python
"""SAPIEN evaluation throughput: grasps per second per protocol with 1 and 2 workers, and the per-grasp split.

    python bench/evaluation.py [--grasps 300] [--protocols dro,dga,dexgraspnet] [--workers 1,2] [--json PATH]

``cold``: a new evaluator (its worker processes start inside the timing); ``warm``: a second evaluation of the
same grasps by the same evaluator (its workers already running). ``start_s`` is cold minus warm.

Inputs: DexGraspNet's released grasps (every k-th of ../shared/assets/grasps/dexgraspnet_samples, on the MJCF
Shadow they were made for, added with `hand add`) when the assets exist; otherwise built-in Allegro poses
around built-in objects. Decompositions are cached before timing (a first pass fills the cache).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np  # noqa: E402
from common import dexgraspnet_released, print_table, write_json  # the script's folder is on sys.path

from intermash_core import create  # noqa: E402


def inputs(n: int):
    """The DexGraspNet samples (``INTERMASH_SHARED_ASSETS``) when present, else allegro poses on primitives."""
    from intermash_core.errors import UsageError

    try:
        hand, b, objects = dexgraspnet_released("bench_shadow_mjcf")
    except UsageError:
        hand = None
    if hand is not None:
        sel = b.select(np.linspace(0, len(b) - 1, n).astype(int))
        return "dexgraspnet samples / MJCF shadow", hand, sel, objects
    from intermash_core import GraspBatch

    hand = create("hands", "allegro", {"dtype": "float64"})
    objs = create("object_sets", "primitives")
    ids = objs.ids("train")[:10]
    pose = np.tile(np.eye(4), (n, 1, 1))
    pose[:, 0, 3] = -0.09
    q = np.tile(hand.template_q.numpy(), (n, 1))
    return (
        "allegro poses / primitives",
        hand,
        GraspBatch("allegro", hand.joint_names, [ids[i % len(ids)] for i in range(n)], np.ones(n), pose, q),
        objs,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=300)
    ap.add_argument("--json", default=None)
    ap.add_argument("--protocols", default="dro,dga,dexgraspnet")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args(argv)
    label, hand, grasps, objects = inputs(args.grasps)
    rows = []
    for proto in args.protocols.split(","):
        create("evaluators", "sapien", {"protocol": proto, "workers": 0}).evaluate(
            hand, grasps.select([0]), objects
        )
        for workers in (int(w) for w in args.workers.split(",")):
            ev = create("evaluators", "sapien", {"protocol": proto, "workers": workers})
            t = time.perf_counter()
            rep = ev.evaluate(hand, grasps, objects)
            cold = time.perf_counter() - t
            t = time.perf_counter()
            ev.evaluate(hand, grasps, objects)
            warm = time.perf_counter() - t
            ev.close()
            e = rep.summary.timing
            rows.append(
                {
                    "protocol": proto,
                    "workers": workers,
                    "grasps": len(grasps),
                    "grasps_per_s": len(grasps) / cold,
                    "warm_grasps_per_s": len(grasps) / warm,
                    "start_s": cold - warm,
                    "build_s": e["build_s_mean"],
                    "decompose_s": e["decompose_s_mean"],
                    "simulate_s": e["simulate_s_mean"],
                    "geometry_s": e["geometry_s_mean"],
                    "success_rate": rep.summary.success_rate,
                }
            )
            print(rows[-1], file=sys.stderr, flush=True)
    for r in rows:
        base = next(x for x in rows if x["protocol"] == r["protocol"])
        r["speedup_vs_1_worker"] = (
            r["grasps_per_s"] / base["grasps_per_s"] if base["workers"] == 1 else float("nan")
        )
    print_table(
        rows,
        [
            "protocol",
            "workers",
            "grasps",
            "grasps_per_s",
            "warm_grasps_per_s",
            "start_s",
            "speedup_vs_1_worker",
            "build_s",
            "decompose_s",
            "simulate_s",
            "geometry_s",
            "success_rate",
        ],
        f"SAPIEN evaluation ({label})",
    )
    write_json(args.json, rows, inputs=label)
    return 0


if __name__ == "__main__":
    sys.exit(main())
