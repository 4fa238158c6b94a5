"""How many `dro` verdicts flip when grasps move by a fraction of a millimetre.

    python bench/verdict_flips.py GRASPS.grasps.safetensors [--objects primitives] [--sigmas 0,0.0005,0.001,0.002]
                                  [--workers 2] [--seed 0] [--json PATH]

Simulates the grasps once as they are, then once per ``sigma`` with every grasp perturbed by Gaussian errors of
that size (``intermash_core.perturb``: root translation ``sigma`` m per axis, root rotation and every
independent joint ``sigma`` rad; inside the hand's limits, mimic joints following; one copy per grasp, seeded).
Per sigma: the success rate and the fraction of grasps whose verdict differs from the unperturbed run. Sigma 0
is the control: the same grasps again must flip none (the evaluator is deterministic on one machine).

Why: an IK that solves the same tokens through another checkpoint's normalisation (float32 round-off, 1e-7)
returns joints and roots about 1 mrad / 1 mm apart, and 13-16 % of a floor's verdicts then differ
(docs/results.md, "How much that moves a floor"); this measures that sensitivity directly.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from common import print_table, write_json  # the script's folder is on sys.path

from intermash_core import create, load_grasps
from intermash_core.perturb import Perturbation, perturb_grasps
from intermash_core.stats import wilson


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grasps", help="a .grasps.safetensors file")
    ap.add_argument("--objects", default="primitives", help="the object set its object ids belong to")
    ap.add_argument(
        "--sigmas", default="0,0.0005,0.001,0.002", help="error sizes (m and rad), comma-separated"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    g = load_grasps(args.grasps)
    hand = create("hands", g.hand, {"dtype": "float64"})
    objects = create("object_sets", args.objects)
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": args.workers})
    rows = []
    try:
        base = np.array([r.success for r in ev.evaluate(hand, g, objects).results])
        for sigma in (float(s) for s in args.sigmas.split(",")):
            p = (
                g
                if sigma == 0
                else perturb_grasps(g, hand, 1, Perturbation(sigma, sigma, sigma), seed=args.seed)
            )
            ok = np.array([r.success for r in ev.evaluate(hand, p, objects).results])  # (N,) copy 0 = row i
            flips = int((ok != base).sum())
            lo, hi = wilson(flips, len(ok))
            rows.append(
                {
                    "sigma": sigma,
                    "grasps": len(ok),
                    "success": float(ok.mean()),
                    "success_unperturbed": float(base.mean()),
                    "flips": flips,
                    "flip_rate": flips / len(ok),
                    "flip_ci95": [lo, hi],
                    "lost": int((base & ~ok).sum()),
                    "gained": int((~base & ok).sum()),
                }
            )
            print(rows[-1], file=sys.stderr, flush=True)
    finally:
        ev.close()
    cols = ["sigma", "grasps", "success_unperturbed", "success", "flips", "flip_rate", "lost", "gained"]
    print_table(rows, cols, f"dro verdict flips under perturbations ({args.grasps})")
    write_json(args.json, rows, grasps=args.grasps, objects=args.objects, seed=args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
