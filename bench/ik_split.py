#!/usr/bin/env python
"""Where the IK ceiling loses grasps: the representation (what the tokens hold) or the optimisation (where it starts).

    python bench/ik_split.py GRASPS TOKENS [--iterations 90] [--copies 0] [--workers 2] [--json PATH]

GRASPS is a grasp file of simulator-accepted grasps (for example an adapt round's ``accepted.grasps.safetensors``)
and TOKENS their encoding (a token file or folder in the same order, e.g. the round's ``tokens``). Each grasp is
simulated under ``dro`` as stored (``truth``) and after patch IK from its decoded tokens, started three ways:

* ``cold``: from the template pose (the closed-form root of the template's patch centres; what sampling does),
  ``--iterations`` steps: the IK ceiling of docs/adapt.md;
* ``cold x3``: the same for three times the steps (is the optimisation budget the loss?);
* ``warm``: from the grasp itself, ``--iterations`` steps (what the objective moves a correct solution to: the
  representation's loss, with the optimisation's start removed).

With ``--copies K`` each grasp is also simulated as K perturbed copies (:func:`intermash_core.perturb.perturb_grasps`,
default scales: root 2 mm and 1 degree, joints 0.02 rad): a grasp is *robust* when every copy passes, and the rows
are repeated for the robust and the other grasps (``cold | robust`` ...): is the IK's loss the grasps' fragility?

Per row: the ``dro`` success with its 95 % Wilson interval, the mean absolute joint error against the stored
grasp (radians, independent DoF), the root translation (mm) and rotation (degrees) error, and the IK residual.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from common import print_table, write_json

from intermash_core import create, load_grasps
from intermash_core.interfaces import resolve_object_set
from intermash_core.stats import wilson
from intermash_core.token_file import SUFFIX, load_tokens


def _errors(hand, a, b) -> dict:
    qa = hand.reduce(torch.as_tensor(a.joints)).numpy()
    qb = hand.reduce(torch.as_tensor(b.joints)).numpy()
    dt = np.linalg.norm(a.root_pose[:, :3, 3] - b.root_pose[:, :3, 3], axis=1) * 1000
    R = np.einsum("nij,nkj->nik", a.root_pose[:, :3, :3], b.root_pose[:, :3, :3])
    ang = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return {
        "joint_mae_rad": float(np.abs(qa - qb).mean()),
        "root_mm": float(dt.mean()),
        "root_deg": float(ang.mean()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grasps", type=Path)
    ap.add_argument("tokens", type=Path)
    ap.add_argument("--iterations", type=int, default=90)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--copies", type=int, default=0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from intermash_ik.ik import IKConfig, PatchIK

    g = load_grasps(args.grasps)
    files = sorted(args.tokens.rglob(f"*{SUFFIX}")) if args.tokens.is_dir() else [args.tokens]
    shards = [load_tokens(f) for f in files]
    ids = [o for s in shards for o in s.object_ids]
    if ids != list(g.object_ids):
        raise SystemExit(
            f"{args.tokens}: its samples are not {args.grasps}'s grasps in order (object ids differ)"
        )
    tokens = torch.cat([s.tokens for s in shards])
    rep = create("representations", shards[0].representation, dict(shards[0].representation_config))
    hand = create("hands", g.hand)
    objects = resolve_object_set(meta=g.meta)
    variants = {
        "cold": (args.iterations, False),
        "cold x3": (3 * args.iterations, False),
        "warm": (args.iterations, True),
    }
    sets = {"truth": (g, {})}
    for name, (iters, warm) in variants.items():
        ik = PatchIK(hand, rep, IKConfig(iterations=iters))
        out = []
        for s in range(0, len(g), 64):
            sl = slice(s, s + 64)
            init = (g.root_pose[sl], g.joints[sl]) if warm else (None, None)
            res = ik.solve(tokens[sl], init_root=init[0], init_joints=init[1])
            out.append(ik.to_grasps(res, g.object_ids[sl], g.object_scales[sl], dict(g.meta)))
        from intermash_core.types import GraspBatch

        b = GraspBatch.concatenate(out)
        sets[name] = (b, {"ik_residual_m": float(np.mean(b.extras["ik_residual_m"])), "iterations": iters})
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": args.workers})
    rows, groups, robust = [], {"": np.arange(len(g))}, None
    try:
        if args.copies:
            from intermash_core.perturb import perturb_grasps

            p = perturb_grasps(g, hand, args.copies, seed=0)
            ok = np.array([r.success for r in ev.evaluate(hand, p, objects).results]).reshape(args.copies, -1)
            robust = ok.all(0)
            groups.update({" | robust": np.flatnonzero(robust), " | fragile": np.flatnonzero(~robust)})
        for name, (b, extra) in sets.items():
            res = ev.evaluate(hand, b, objects)
            passed = np.array([r.success for r in res.results])
            for tag, idx in groups.items():
                k, n = int(passed[idx].sum()), len(idx)
                lo, hi = wilson(k, n)
                rows.append({"start": name + tag, "success": k / max(n, 1), "ci95": [lo, hi], "n": n,
                             **_errors(hand, b.select(idx), g.select(idx)), **extra})  # fmt: skip
            rows[-len(groups)]["penetration_mm"] = res.summary.penetration_mm_mean
    finally:
        ev.close()
    show = [{**r, "success": f"{100 * r['success']:.1f} % [{100 * r['ci95'][0]:.1f}, {100 * r['ci95'][1]:.1f}]"}
            for r in rows]  # fmt: skip
    print_table(show, ["start", "success", "n", "joint_mae_rad", "root_mm", "root_deg", "penetration_mm",
                       "ik_residual_m"], f"IK split: {args.grasps} ({g.hand})")  # fmt: skip
    if args.json:
        extra = {} if robust is None else {"copies": args.copies, "robust": int(robust.sum())}
        write_json(args.json, rows, grasps=str(args.grasps), tokens=str(args.tokens), hand=g.hand, **extra)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
