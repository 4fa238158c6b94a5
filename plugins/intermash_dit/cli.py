"""``intermash train CONFIG.yaml [key=value ...]`` and ``intermash sample --ckpt CKPT --hand H --objects SET ...``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands", "CONFIG_DIR"]

CONFIG_DIR = Path(__file__).parent / "configs"


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("train", help="train the conditional DiT on token folders (Lightning; resumes)")
    p.add_argument(
        "config", nargs="?", default=None, help=f"a YAML config, or a preset name ({', '.join(_presets())})"
    )
    p.add_argument(
        "overrides", nargs="*", help="key=value overrides (e.g. data=[tokens/allegro] max_steps=500)"
    )
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser(
        "sample", help="sample grasps from a checkpoint: sample -> decode -> IK -> grasp file"
    )
    p.add_argument(
        "--ckpt", type=Path, required=True, help="a model.ckpt (or last.ckpt) of `intermash train`"
    )
    p.add_argument("--hand", required=True, help="any registered hand (untrained hands sample zero-shot)")
    p.add_argument("--objects", default="primitives", help="object set name or mesh file / folder")
    p.add_argument("--split", default="test", help="train | test | all (objects of the set)")
    p.add_argument("--num", type=int, default=16, help="grasps per object")
    p.add_argument(
        "--max-objects", type=int, default=0, help="at most this many objects, spread over the split"
    )
    p.add_argument("--out", type=Path, required=True, help="output .grasps.safetensors")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sampler", default=None, help="ddim | ddpm (default: the checkpoint's)")
    p.add_argument("--steps", type=int, default=None, help="reverse steps (default: the checkpoint's)")
    p.add_argument("--guidance", choices=["on", "off"], default=None, help="physics-guided sampling")
    p.add_argument(
        "--sampling",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a sampling setting over the checkpoint's (repeatable), e.g. cfg_scale=2 or guidance_scale=0.05 "
        "(fields of SamplingConfig: intermash_dit/generator.py)",
    )
    p.add_argument("--eval", default=None, help="evaluate the samples with this protocol (e.g. dro)")
    p.add_argument("--workers", type=int, default=2, help="simulation workers for --eval")
    p.add_argument(
        "--tokens",
        type=Path,
        default=None,
        help="also write the sampled tokens as a token shard (for `intermash ik`)",
    )
    p.add_argument(
        "--ik",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the patch IK solver (repeatable), merged over the default penetration=30 (the "
        "IK's object-aware phase); --ik penetration=0 gives the plain fit",
    )
    p.set_defaults(func=_cmd_sample)


def _eval_dir(out: Path, name: str) -> Path:
    """``samples.grasps.safetensors`` + protocol ``dro`` -> ``samples.eval_dro`` beside it."""
    return out.with_name(out.name.replace(".grasps.safetensors", "") + f".eval_{name}")


def _presets() -> list[str]:
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def _cmd_train(args) -> int:
    from intermash_core.config import load_config
    from intermash_core.errors import ConfigError

    from .lit import TrainConfig, train

    files = []
    if args.config:
        p = Path(args.config)
        if not p.suffix and (CONFIG_DIR / f"{args.config}.yaml").is_file():
            p = CONFIG_DIR / f"{args.config}.yaml"
        if "=" in args.config:
            args.overrides = [args.config, *args.overrides]
        elif not p.is_file():
            raise ConfigError(
                f"train: config {args.config!r} is neither a file nor a preset ({', '.join(_presets())})"
            )
        else:
            files = [p]
    cfg, resolved = load_config(TrainConfig, files, args.overrides)
    res = train(cfg, resolved)
    print(json.dumps(res, indent=2))
    return 0


def _cmd_sample(args) -> int:

    import numpy as np
    import torch

    from intermash_core import create, save_grasps
    from intermash_core.cli import key_values
    from intermash_core.errors import UsageError
    from intermash_core.files import check_output_file, check_output_folder
    from intermash_core.interfaces import resolve_object_set

    from .generator import DiTGenerator
    from .pipeline import DEFAULT_IK, sample_grasps

    if args.out.is_dir():
        raise UsageError(f"--out {args.out} is a folder; give a .grasps.safetensors file path")
    check_output_file(args.out, "--out", "grasp file")
    if args.tokens is not None:
        check_output_file(args.tokens, "--tokens", "token shard")
    eval_name = None
    if args.eval:
        eval_name = Path(args.eval).stem if Path(args.eval).suffix in (".yaml", ".yml") else args.eval
        check_output_folder(_eval_dir(args.out, eval_name), "--eval (its results folder)")
    if args.split not in ("train", "test", "all"):
        raise UsageError(f"--split must be train, test or all, got {args.split!r}")
    gen = DiTGenerator.from_checkpoint(args.ckpt)
    create("hands", args.hand)  # an unknown hand fails here, listing the known ones, before any work
    objects = resolve_object_set(args.objects)
    ids = objects.ids(None if args.split == "all" else args.split)
    if not ids:
        raise UsageError(f"object set {args.objects!r} has no {args.split!r} objects")
    if args.max_objects < 0:
        raise UsageError(f"--max-objects must be >= 0, got {args.max_objects}")
    if args.max_objects and args.max_objects < len(ids):
        ids = [ids[i] for i in np.linspace(0, len(ids) - 1, args.max_objects).round().astype(int)]
    over = key_values(args.sampling, "--sampling")
    if args.sampler:
        over["sampler"] = args.sampler
    if args.steps is not None:
        over["steps"] = args.steps
    if args.guidance:
        over["guidance"] = args.guidance == "on"
    s = gen.sampling.replace(over, "sample --sampling")
    ik_opts = key_values(args.ik, "--ik")
    create("ik_solvers", "patch", {**DEFAULT_IK, **ik_opts})  # a bad key or value fails here, before sampling
    res = sample_grasps(gen, args.hand, objects, ids, args.num, args.seed, s, ik_config=ik_opts or None)
    save_grasps(args.out, res.grasps)
    if args.tokens is not None:
        from intermash_core.token_file import TokenShard, save_tokens

        n = len(res.grasps)
        save_tokens(
            args.tokens,
            TokenShard(
                res.tokens.float(), torch.zeros(n, dtype=torch.float64), None, None, np.ones(n), np.arange(n),
                gen.representation_name, gen.representation_config, gen.layout.to_json(), args.hand,
                list(res.grasps.joint_names), list(res.grasps.object_ids), str(args.ckpt), [], objects.reference(),
            ),
        )  # fmt: skip
    out = {
        "grasps": len(res.grasps),
        "objects": len(ids),
        "hand": args.hand,
        "zero_shot": res.zero_shot,
        "trained_hands": gen.hands,
        "seconds": res.seconds,
        "ik_residual_mm_mean": float(res.grasps.extras["ik_residual_m"].mean() * 1000),
        "ik": res.grasps.meta["ik"],  # the patch-IK options the samples were solved with
        "out": str(args.out),
    }
    if args.eval:
        hand = create("hands", args.hand, {"dtype": "float64"})
        with create("evaluators", "sapien", {"protocol": args.eval, "workers": args.workers}) as ev:
            eval_dir = _eval_dir(args.out, eval_name)
            rep = ev.evaluate(hand, res.grasps, objects, out_dir=eval_dir)
        s = rep.summary
        out["eval"] = {
            "protocol": args.eval,
            "success_rate": s.success_rate,
            "suc6": s.suc6,
            "suc1": s.suc1,
            "penetration_mm_mean": s.penetration_mm_mean,
            "diversity": s.diversity,
            "results": str(eval_dir),
        }
    if res.zero_shot:
        print(
            f"note: {args.hand!r} was not in training ({', '.join(gen.hands)}); sampled zero-shot from its template"
        )
    print(json.dumps(out, indent=2))
    return 0
