#!/usr/bin/env python
"""Grasp synthesis: accepted grasps, dro success before/after the SAPIEN filter, penetration, seconds per grasp.

    python bench/synthesis.py [--runs runs/synth] [--hands allegro,barrett,shadow,human] [--json PATH]
    python bench/synthesis.py --fresh 2 [--per-object 8] [--iterations 800]    # a small fresh run per hand

Default: the figures of full ``intermash data synth`` runs found in ``--runs/<hand>/summary.json`` (the
synthesis seconds there are measured by the job, per object, on this machine). ``--fresh N``: instead run a
fresh job per hand on N built-in train objects (spread over the split) into a temporary folder and report it.
``seconds_per_accepted_grasp`` = optimisation time / accepted grasps (the SAPIEN filter is timed separately
as ``filter_s_per_candidate``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SYNTH_ROOT, print_table, write_json  # noqa: E402

COLUMNS = [
    "hand",
    "objects",
    "candidates",
    "accepted",
    "success_before",
    "success_after",
    "seconds_per_accepted_grasp",
    "seconds_per_candidate",
    "penetration_mm_mean",
    "penetration_mm_p95",
    "penetration_mm_max",
    "iterations",
]


def row_from_summary(s: dict, source: str) -> dict:
    r = {k: s.get(k) for k in COLUMNS}
    r["source"] = source
    if "filter_seconds" in s and s.get("candidates"):
        r["filter_s_per_candidate"] = s["filter_seconds"] / s["candidates"]
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=SYNTH_ROOT)
    ap.add_argument("--hands", default="allegro,barrett,shadow,human")
    ap.add_argument("--fresh", type=int, default=0, help="run a fresh job on this many objects per hand")
    ap.add_argument("--per-object", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=800)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    for h in args.hands.split(","):
        if args.fresh:
            from intermash_data.synth_job import SynthJobConfig, run_synthesis
            from intermash_data.synthesis import SynthesisConfig

            cfg = SynthJobConfig(
                hand=h,
                per_object=args.per_object,
                max_objects=args.fresh,
                workers=args.workers,
                synthesis=SynthesisConfig(iterations=args.iterations),
            )
            t = time.perf_counter()
            s = run_synthesis(cfg, Path(tempfile.mkdtemp(prefix=f"intermash-bench-synth-{h}-")))
            r = row_from_summary(s, "fresh")
            r["wall_s"] = time.perf_counter() - t
            rows.append(r)
            continue
        p = args.runs / h / "summary.json"
        if not p.is_file():
            print(f"{h}: no {p} (run `intermash data synth --hand {h} --out {args.runs / h}`); skipped")
            continue
        rows.append(row_from_summary(json.loads(p.read_text()), str(p)))
    if not rows:
        print("nothing to report")
        return 1
    print_table(rows, COLUMNS, "Grasp synthesis (dro filter)")
    write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
