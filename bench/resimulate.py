#!/usr/bin/env python
"""Simulate grasps that a simulator accepted once again, here: how many are accepted again on this machine.

    python bench/resimulate.py FILE[:RESULTS] ... [--protocol dro] [--every 1] [--workers 2] [--json PATH]

Each FILE is a grasp file. Its accepted grasps are the rows whose ``success`` extra is true (a dataset's grasp
file), or every row when it has none (an adapt round's ``accepted.grasps.safetensors``). With ``:RESULTS`` (the
``results.jsonl`` of the run that judged them, in FILE's row order or indexed by ``index``) the grasps judged are
those that passed there, and the per-grasp displacements are compared too: ``identical`` counts the grasps
whose six displacements agree to 1e-9 m. ``--every K`` takes every K-th accepted grasp.

Within one machine the evaluation is deterministic (reruns, other worker counts and other orders give the same
displacements, to the bit); this measures what changes between machines or sessions. The CPU's model and its
SIMD flags are recorded beside the figures.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np
from common import print_table, write_json

from intermash_core import create, load_grasps
from intermash_core.interfaces import resolve_object_set
from intermash_core.stats import wilson


def cpu() -> dict:
    info = {"processor": platform.processor() or platform.machine()}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return info
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k.strip() == "model name" and "model" not in info:
            info["model"] = v.strip()
        if k.strip() == "flags" and "simd" not in info:
            info["simd"] = sorted(f for f in v.split() if f.startswith(("avx", "fma", "sse4")))
    return info


def _judged(path: str):
    file, _, results = path.partition(":")
    g = load_grasps(file)
    old = None
    if results:
        rows = [json.loads(line) for line in Path(results).read_text().splitlines() if line.strip()]
        old = {int(r.get("index", i)): r for i, r in enumerate(rows)}
        idx = [i for i in range(len(g)) if old.get(i, {}).get("success")]
    elif "success" in g.extras:
        idx = list(np.flatnonzero(np.asarray(g.extras["success"], dtype=bool)))
    else:
        idx = list(range(len(g)))
    return file, g, idx, old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--protocol", default="dro")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    for path in args.files:
        file, g, idx, old = _judged(path)
        idx = idx[:: args.every]
        hand = create("hands", g.hand)
        with create("evaluators", "sapien", {"protocol": args.protocol, "workers": args.workers}) as ev:
            rep = ev.evaluate(hand, g, resolve_object_set(meta=g.meta), indices=idx)
        ok = sum(bool(r.success) for r in rep.results)
        lo, hi = wilson(ok, len(idx))
        row = {"file": file, "hand": g.hand, "judged": len(idx), "accepted_again": ok, "rate": ok / max(len(idx), 1),
               "ci95": [lo, hi]}  # fmt: skip
        if old is not None:
            row["identical"] = sum(
                bool(np.allclose(old[r.index]["displacement_m"], r.displacement_m, atol=1e-9, rtol=0))
                for r in rep.results
            )
        rows.append(row)
    show = [
        {**r, "rate": f"{100 * r['rate']:.1f} % [{100 * r['ci95'][0]:.1f}, {100 * r['ci95'][1]:.1f}]"}
        for r in rows
    ]
    print_table(
        show, ["file", "hand", "judged", "accepted_again", "rate", "identical"], f"{args.protocol} again"
    )
    write_json(args.json, rows, protocol=args.protocol, cpu=cpu())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
