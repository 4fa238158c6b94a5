#!/usr/bin/env python
"""Batched FK plus surface points for every built-in hand.

    python bench/hands.py [--configs 4096] [--points 2048] [--device cpu|cuda] [--json PATH]

Per hand: the time for one call computing link poses and posing ``--points`` surface samples for
``--configs`` random configurations, divided by the number of configurations.
"""

from __future__ import annotations

import argparse
import sys

import torch  # noqa: E402
from common import print_table, timeit, write_json

from intermash_core import create  # noqa: E402

HANDS = ("shadow", "allegro", "barrett", "human", "allegro_left")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", type=int, default=4096)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    for name in HANDS:
        h = create("hands", name, {"device": args.device, "dtype": args.dtype})
        s = h.surface_samples(args.points, seed=0)
        q = h.random_q(args.configs, generator=torch.Generator().manual_seed(0)).to(args.device)

        def run(h=h, q=q, s=s):
            with torch.no_grad():
                p = h.surface_points(q, s)
            if args.device.startswith("cuda"):
                torch.cuda.synchronize()
            return p

        def fk(h=h, q=q):
            with torch.no_grad():
                T = h.link_poses(q)
            if args.device.startswith("cuda"):
                torch.cuda.synchronize()
            return T

        t = timeit(run, repeats=5, warmup=2)
        t_fk = timeit(fk, repeats=5, warmup=2)
        rows.append(
            {
                "hand": name,
                "configs": args.configs,
                "seconds_per_config": t / args.configs,
                "points_per_config": args.points,
                "links": len(h.link_names),
                "seconds_total": t,
                "fk_only_seconds_total": t_fk,
            }
        )
    fastest = min(r["seconds_per_config"] for r in rows)
    for r in rows:
        r["ratio_to_fastest"] = r["seconds_per_config"] / fastest
    print_table(
        rows,
        [
            "hand",
            "configs",
            "points_per_config",
            "links",
            "fk_only_seconds_total",
            "seconds_total",
            "seconds_per_config",
            "ratio_to_fastest",
        ],
        f"FK + surface points, {args.device} {args.dtype}, threads={torch.get_num_threads()}",
    )
    write_json(args.json, rows, device=args.device, dtype=args.dtype)
    return 0


if __name__ == "__main__":
    sys.exit(main())
