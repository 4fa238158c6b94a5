"""Where sampled hands sit against the object: decoded hand points of sampled tokens against encoded ones.

    python bench/sample_geometry.py --tokens TOKEN_FOLDER [--ckpt CKPT] [--objects 3] [--samples 32] [--json PATH]

``TOKEN_FOLDER`` is an ``intermash encode`` folder of one hand (InterMASH tokens of synthesized grasps, on train
objects). For its first ``--objects`` objects, the encoded grasps' tokens and ``--samples`` tokens sampled from the
checkpoint (default: the shipped one; DDIM, its sampling config, seed = the object's index) for the same object
are decoded (16 points per patch) and measured against the object's SDF grid (resolution 32):

* ``inside``: the fraction of decoded hand points inside the object;
* ``deepest_mm``: the mean over grasps of the deepest point inside;
* ``near_5mm``: the fraction of points within 5 mm of the surface.

The table says how far the generator's geometry is from the data's before any IK.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from common import print_table, write_json

COLUMNS = ["hand", "object", "tokens", "grasps", "inside", "deepest_mm", "near_5mm"]


def _measure(rep, tokens, sdf) -> dict:
    h = rep.decode(tokens.double(), resolution=16).hand_points  # (B, n, R, 3)
    d = sdf(h.reshape(h.shape[0], -1, 3))  # (B, n R) signed distance, negative inside
    return {
        "grasps": int(h.shape[0]),
        "inside": float((d < 0).double().mean()),
        "deepest_mm": float((-d).clamp_min(0).amax(-1).mean() * 1e3),
        "near_5mm": float((d.abs() < 0.005).double().mean()),
    }


def main(argv=None) -> int:
    import torch

    from intermash_core.geometry.sdf_grid import SdfBank
    from intermash_core.interfaces import resolve_object_set
    from intermash_core.token_data import open_token_folder
    from intermash_dit.generator import DiTGenerator
    from intermash_pipeline.quickstart import default_checkpoint

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tokens", type=Path, required=True, help="an `intermash encode` folder of one hand")
    ap.add_argument("--ckpt", type=Path, default=default_checkpoint())
    ap.add_argument("--objects", type=int, default=3, help="the folder's first N objects")
    ap.add_argument("--samples", type=int, default=32, help="sampled grasps per object")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    torch.set_num_threads(1)
    folder = open_token_folder(args.tokens)
    shards = folder.shards()
    hand = shards[0].hand
    gen = DiTGenerator.from_checkpoint(args.ckpt)
    if hand not in gen.templates:
        raise SystemExit(f"{args.tokens}: hand {hand!r} is not one of the checkpoint's {gen.hands}")
    rep = gen.representation
    objects = resolve_object_set("primitives")
    tokens = torch.cat([s.tokens for s in shards])  # (N, n, D)
    ids = [o for s in shards for o in s.object_ids]
    chosen = sorted(set(ids))[: args.objects]
    bank = SdfBank(objects, chosen, 32)
    rows = []
    for k, oid in enumerate(chosen):
        enc = tokens[[i for i, o in enumerate(ids) if o == oid]]
        cond = rep.condition_tokens(objects[oid], 1.0).float()[None]  # (1, n, Dc)
        smp = gen.sample(cond, gen.templates[hand].float(), args.samples, torch.Generator().manual_seed(k))[0]
        for kind, t in (("encoded", enc), ("sampled", smp)):
            sdf = bank.stack([oid] * len(t), dtype=torch.float64)
            rows.append({"hand": hand, "object": oid, "tokens": kind, **_measure(rep, t, sdf)})
    print_table(rows, COLUMNS, f"decoded hand points against the object ({args.ckpt.name}, {hand})")
    write_json(args.json, rows, checkpoint=str(args.ckpt), tokens=str(args.tokens))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
