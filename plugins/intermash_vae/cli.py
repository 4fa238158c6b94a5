"""The ``vae`` plugin's command: ``intermash vae train``."""

from __future__ import annotations

from pathlib import Path

__all__ = ["add_commands"]


def _cmd_train(args) -> int:
    import numpy as np

    from intermash_core import create, load_grasps
    from intermash_core.errors import UsageError
    from intermash_core.files import check_output_file
    from intermash_core.grasp_file import grasp_files
    from intermash_core.interfaces import resolve_object_set

    from .representation import VAEConfig, VAERepresentation, collect_patches, train_vae

    if args.steps < 1:  # Lightning reads max_steps=-1 as "no limit" and 0 as "no training"
        raise UsageError(f"vae train: --steps must be >= 1, got {args.steps}")
    if args.max_grasps < 0:
        raise UsageError(f"vae train: --max-grasps must be >= 0 (0: every grasp), got {args.max_grasps}")
    check_output_file(args.out, "--out", ".safetensors weights file")  # before the patches are collected
    check_output_file(Path(args.out).with_suffix(".json"), "--out (its .json config beside it)", ".json file")
    cfg = VAEConfig(seed=args.seed)
    rep = VAERepresentation(cfg)
    data = []
    for f in [g for d in args.data for g in grasp_files(d)]:
        b = load_grasps(f)
        if args.max_grasps:
            b = b.select(np.arange(min(len(b), args.max_grasps)))
        data.append((create("hands", b.hand, {"dtype": "float32"}), b))
    objects = resolve_object_set(args.objects, data[0][1].meta)
    patches = collect_patches(rep, data, objects)
    out = train_vae(patches, args.out, cfg, max_steps=args.steps)
    print(f"trained on {len(patches)} patches; weights: {out} (config {Path(out).with_suffix('.json')})")
    return 0


def add_commands(subparsers) -> None:
    from intermash_core.cli import command_group

    g = command_group(subparsers, "vae", "the VAE patch-embedding baseline")
    p = g.add_parser("train", help="train the patch VAE with Lightning on the patches of grasp files")
    p.add_argument("data", nargs="+", type=Path, help="grasp files or folders")
    p.add_argument(
        "--objects", default=None, help="object set or mesh folder (default: from the grasp files)"
    )
    p.add_argument("--out", type=Path, required=True, help="weights file (.safetensors)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--max-grasps", type=int, default=0, help="use at most this many grasps per file (0: all)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_train)
