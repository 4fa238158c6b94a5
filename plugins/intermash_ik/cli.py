"""``intermash ik TOKENS --hand H --out GRASPS``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "ik", help="recover joint angles from tokens (patch-wise IK) and write a grasp file"
    )
    p.add_argument("tokens", type=Path, help="a .tokens.safetensors file or a folder of them")
    p.add_argument("--hand", default=None, help="hand (default: the tokens' hand)")
    p.add_argument("--out", type=Path, required=True, help="output .grasps.safetensors")
    p.add_argument("--method", default="patch", choices=["patch", "global"])
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=_cmd_ik)


def _cmd_ik(args) -> int:
    import dataclasses

    import torch

    from intermash_core import GraspBatch, create, save_grasps
    from intermash_data.token_files import SUFFIX, load_tokens

    from .ik import IKConfig, PatchIK

    files = sorted(args.tokens.rglob(f"*{SUFFIX}")) if args.tokens.is_dir() else [args.tokens]
    shards = [load_tokens(f) for f in files]
    rep = create(
        "representations",
        shards[0].representation,
        {k: v for k, v in shards[0].representation_config.items()},
    )
    hand = create("hands", args.hand or shards[0].hand, {"dtype": "float32", "device": args.device})
    cfg = IKConfig(method=args.method, device=args.device)
    if args.iterations:
        cfg = dataclasses.replace(cfg, iterations=args.iterations)
    ik = PatchIK(hand, rep, cfg)
    out = []
    for sh in shards:
        for s in range(0, len(sh), args.batch_size):
            res = ik.solve(sh.tokens[s : s + args.batch_size])
            out.append(
                ik.to_grasps(
                    res,
                    sh.object_ids[s : s + args.batch_size],
                    sh.object_scales[s : s + args.batch_size],
                    {"source": "intermash ik", "tokens": str(sh.source)},
                )
            )
    batch = GraspBatch.concatenate(out)
    batch.meta = {**batch.meta, "objects": None}
    save_grasps(args.out, batch)
    r = batch.extras["ik_residual_m"]
    print(
        json.dumps(
            {
                "grasps": len(batch),
                "residual_m_mean": float(np.mean(r)),
                "success_rate": float(np.mean(batch.extras["ik_success"])),
                "out": str(args.out),
            },
            indent=2,
        )
    )
    _ = torch
    return 0
