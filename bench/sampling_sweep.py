"""Sampling settings against the geometry of held-out grasps, without a simulator (seconds per setting).

    python bench/sampling_sweep.py --ckpt CKPT --tokens runs/tok/intermash [--hands allegro,shadow] \\
        [--samples 16] [--set "cfg_scale=2" --set "sampler=ddpm steps=32" ...] [--json PATH]

For every (held-out object, hand) of the encode folders ``--tokens/<hand>`` (the validation split the training
used: every 10th train object), ``--samples`` grasps are sampled with the checkpoint's sampling settings and with
each ``--set`` (space-separated ``KEY=VALUE`` fields of ``SamplingConfig`` over the checkpoint's), decoded and
measured (``intermash_dit.geometry_metrics``): the fraction of decoded hand points inside the object, the deepest
point, the patch-centre radius bias against the held-out grasps of the same object and hand, and the distance to the
nearest of them. The ``data`` row is the held-out grasps themselves (leave-one-out for the nearest distance): what a
sampler that reproduces the data would score.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from common import print_table, write_json

COLUMNS = ["setting", "grasps", "inside", "deepest_mm", "radius_bias_mm", "nearest_mm", "s_per_grasp"]


def main(argv=None) -> int:
    from intermash_core.cli import key_values
    from intermash_core.geometry.sdf_grid import SdfBank
    from intermash_core.interfaces import resolve_object_set
    from intermash_core.token_data import TokenDataset
    from intermash_dit.generator import DiTGenerator
    from intermash_dit.geometry_metrics import decoded_hand, hand_geometry, nearest_grasp
    from intermash_dit.pipeline import hand_template

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--tokens", type=Path, required=True, help="folder of encode folders <hand>/")
    ap.add_argument("--hands", default="allegro,shadow")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument(
        "--set", action="append", default=[], help="sampling overrides, e.g. 'cfg_scale=2 steps=32'"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    from intermash_core import create

    gen = DiTGenerator.from_checkpoint(args.ckpt)
    rep = gen.representation
    hands = args.hands.split(",")
    ds = TokenDataset([args.tokens / h for h in hands], split="test", normalize=False, hands=sorted(hands))
    objects = resolve_object_set(None, {"objects": ds.objects_refs[0]})
    groups: dict = {}
    for i, (o, h) in enumerate(zip(ds.object_ids, ds.hand_index.tolist())):
        groups.setdefault((o, ds.hands[h]), []).append(i)
    ids = sorted({o for o, _ in groups})
    bank = SdfBank(objects, ids, 32)
    truth = {}
    for key, idx in groups.items():
        pts = decoded_hand(rep, ds.raw[idx].double(), 16)
        truth[key] = hand_geometry(pts, bank.stack([key[0]] * len(idx), dtype=torch.float64))
    settings = [("checkpoint", {})] + [(s, key_values(s.split(), "--set")) for s in args.set]
    rows = []
    # the data itself: leave-one-out nearest distance, radius bias 0 by definition
    inside = torch.cat([t["inside"] for t in truth.values()])
    deepest = torch.cat([t["deepest"] for t in truth.values()])
    loo = []
    for t in truth.values():
        c = t["centres"]
        for j in range(len(c)):
            rest = torch.cat([c[:j], c[j + 1 :]])
            if len(rest):
                loo.append(nearest_grasp(c[j : j + 1], rest))
    rows.append({"setting": "data (held-out grasps)", "grasps": len(inside), "inside": float(inside.mean()),
                 "deepest_mm": float(deepest.mean() * 1e3), "radius_bias_mm": 0.0,
                 "nearest_mm": float(torch.cat(loo).mean() * 1e3), "s_per_grasp": 0.0})  # fmt: skip
    for name, over in settings:
        s = gen.sampling.replace(over)
        stats = {"inside": [], "deepest": [], "bias": [], "near": []}
        t0, n = time.perf_counter(), 0
        for k, (oid, hname) in enumerate(sorted(groups)):
            hand = create("hands", hname, {"dtype": "float32"})
            tpl, _ = hand_template(gen, hand)
            cond = rep.condition_tokens(objects[oid], 1.0).float()[None]
            guidance = None
            if s.guidance:
                from intermash_dit.physics import PhysicsLoss
                from intermash_dit.pipeline import guidance_physics

                phys = PhysicsLoss(rep, guidance_physics(gen, s))
                sdf = bank.stack([oid] * args.samples, dtype=torch.float64)

                def guidance(raw, _sdf=sdf, _p=phys):
                    return _p(raw.double(), _sdf).float()

            g = torch.Generator().manual_seed(args.seed * 1000 + k)
            tok = gen.sample(cond, tpl, args.samples, g, sampling=s, guidance_loss=guidance)[0]
            n += len(tok)
            geo = hand_geometry(
                decoded_hand(rep, tok.double(), 16), bank.stack([oid] * len(tok), dtype=torch.float64)
            )
            tr = truth[(oid, hname)]
            stats["inside"].append(geo["inside"])
            stats["deepest"].append(geo["deepest"])
            stats["bias"].append(geo["radius"] - tr["radius"].mean())
            stats["near"].append(nearest_grasp(geo["centres"], tr["centres"]))
        secs = (time.perf_counter() - t0) / n
        cat = {k: torch.cat(v) for k, v in stats.items()}
        rows.append({"setting": name, "grasps": n, "inside": float(cat["inside"].mean()),
                     "deepest_mm": float(cat["deepest"].mean() * 1e3), "radius_bias_mm": float(cat["bias"].mean() * 1e3),
                     "nearest_mm": float(cat["near"].mean() * 1e3), "s_per_grasp": secs})  # fmt: skip
        print_table(rows[-1:], COLUMNS, name)
    print_table(rows, COLUMNS, f"sampling settings against held-out grasps ({args.ckpt})")
    write_json(args.json, rows, checkpoint=str(args.ckpt), hands=hands, samples=args.samples)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
