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
    from intermash_core import create, save_grasps
    from intermash_core.errors import DataFormatError, UsageError
    from intermash_core.interfaces import solve_token_shards
    from intermash_core.token_file import SUFFIX, load_tokens

    if args.out.is_dir():
        raise UsageError(f"--out {args.out} is a folder; give the path of a {'.grasps.safetensors'} file")
    if not args.tokens.exists():
        raise DataFormatError(f"{args.tokens} does not exist (a {SUFFIX} file or a folder of them)")
    files = sorted(args.tokens.rglob(f"*{SUFFIX}")) if args.tokens.is_dir() else [args.tokens]
    if not files:
        raise DataFormatError(f"{args.tokens}: no {SUFFIX} files found (write them with `intermash encode`)")
    shards = [load_tokens(f) for f in files]
    opts = {"method": args.method, "device": args.device, "batch_size": args.batch_size}
    if args.iterations is not None:
        opts["iterations"] = args.iterations
    hand = create("hands", args.hand, {"device": args.device}) if args.hand else None
    solver = create("ik_solvers", "patch", opts)  # checks the options before any work
    batch = solve_token_shards(shards, "patch", solver.cfg, hand)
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
    return 0
