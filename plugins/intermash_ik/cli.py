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
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output .grasps.safetensors file (written atomically at the end)",
    )
    p.add_argument("--method", default="patch", choices=["patch", "global"])
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument(
        "--device", default="cpu", help="torch device: cpu, cuda, cuda:N or mps (must be available)"
    )
    p.set_defaults(func=_cmd_ik)


def check_device(device: str, option: str = "--device") -> str:
    """Refuse a device torch does not know or this machine does not have (before any work)."""
    import torch

    from intermash_core.errors import UsageError

    try:
        d = torch.device(device)
    except (RuntimeError, ValueError, TypeError):
        raise UsageError(f"{option} {device!r} is not a torch device; use cpu, cuda, cuda:N or mps") from None
    if d.type == "cuda":
        if not torch.cuda.is_available():
            raise UsageError(
                f"{option} {device}: this torch ({torch.__version__}) has no usable CUDA device; use --device cpu"
            )
        if d.index is not None and d.index >= torch.cuda.device_count():
            raise UsageError(
                f"{option} {device}: only {torch.cuda.device_count()} CUDA device(s) are visible"
            )
    elif d.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise UsageError(f"{option} {device}: MPS is not available here; use --device cpu")
    elif d.type != "cpu":
        raise UsageError(f"{option} {device}: intermash runs on cpu, cuda or mps, not {d.type}")
    return device


def _cmd_ik(args) -> int:
    from intermash_core import create, save_grasps
    from intermash_core.errors import DataFormatError, UsageError
    from intermash_core.files import check_output_file
    from intermash_core.interfaces import solve_token_shards
    from intermash_core.token_file import SUFFIX, load_tokens

    # every option is checked before any work (loading shards, building the solver, solving)
    check_output_file(args.out, "--out", ".grasps.safetensors file")
    if args.batch_size < 1:
        raise UsageError(f"--batch-size must be >= 1, got {args.batch_size}")
    if args.iterations is not None and args.iterations < 0:
        raise UsageError(f"--iterations must be >= 0, got {args.iterations}")
    check_device(args.device)
    if not args.tokens.exists():
        raise DataFormatError(f"{args.tokens} does not exist (a {SUFFIX} file or a folder of them)")
    files = sorted(args.tokens.rglob(f"*{SUFFIX}")) if args.tokens.is_dir() else [args.tokens]
    if not files:
        raise DataFormatError(f"{args.tokens}: no {SUFFIX} files found (write them with `intermash encode`)")
    opts = {"method": args.method, "device": args.device, "batch_size": args.batch_size}
    if args.iterations is not None:
        opts["iterations"] = args.iterations
    solver = create("ik_solvers", "patch", opts)  # checks the options before any work
    shards = [load_tokens(f) for f in files]
    hand = create("hands", args.hand, {"device": args.device}) if args.hand else None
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
