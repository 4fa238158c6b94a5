"""``intermash train CONFIG.yaml [key=value ...]`` and ``intermash sample --ckpt CKPT --hand H --objects SET ...``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands", "CONFIG_DIR"]

CONFIG_DIR = Path(__file__).parent / "configs"


def add_commands(subparsers) -> None:
    from intermash_core.cli import add_ik_option

    p = subparsers.add_parser("train", help="train the conditional DiT on token folders (Lightning; resumes)")
    p.add_argument(
        "config", nargs="?", default=None, help=f"a YAML config, or a preset name ({', '.join(_presets())})"
    )
    p.add_argument(
        "overrides", nargs="*", help="key=value overrides (e.g. data=[tokens/allegro] max_steps=500)"
    )
    p.add_argument(
        "--identity",
        action="store_true",
        help="print the run's result identity (what its weights depend on: settings, data and init_from by "
        "content) as JSON and stop, without training",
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
    p.add_argument(
        "--split",
        default=None,
        help="train | test | all (objects of the set; default: test for a named set, all for a mesh file or folder)",
    )
    p.add_argument("--num", type=int, default=16, help="grasps per object")
    p.add_argument(
        "--max-objects", type=int, default=0, help="at most this many objects, spread over the split (0: all)"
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
    add_ik_option(
        p,
        "merged over the default penetration=30 (the IK's object-aware phase); --ik penetration=0 gives the "
        "plain fit",
    )
    p.set_defaults(func=_cmd_sample)


def _eval_dir(out: Path, name: str) -> Path:
    """``samples.grasps.safetensors`` + protocol ``dro`` -> ``samples.eval_dro`` beside it."""
    return out.with_name(out.name.replace(".grasps.safetensors", "") + f".eval_{name}")


def _object_ids(objects, spec: str, split: str | None) -> list[str]:
    """The object ids ``sample`` draws from: ``split`` of the set (default: ``test`` for a named set, every mesh
    of a mesh file or folder, which has no split of its own unless its options give one)."""
    from intermash_core.errors import UsageError
    from intermash_core.interfaces.objects import PATH_OBJECT_SET

    if split is None:
        split = "all" if objects.name == PATH_OBJECT_SET else "test"
    ids = objects.ids(None if split == "all" else split)
    if not ids:
        sizes = ", ".join(f"{k} {len(objects.ids(k))}" for k in ("train", "test"))
        raise UsageError(
            f"--objects {spec}: the object set {objects.name!r} has no {split!r} objects ({sizes}, all "
            f"{len(objects.ids(None))}); pass --split all to sample every object, or --split train"
        )
    return ids


def _sample_request(args, gen, objects, ids, sampling, ik_opts) -> dict:
    """What the grasps of ``sample`` are made from (recorded in the grasp file's meta as ``sample_request``): the
    checkpoint's bytes, the hand, the objects, the counts, the seed and every sampling and IK setting."""
    import dataclasses

    from intermash_core.files import sha256_file

    req = {
        "ckpt_sha256": sha256_file(args.ckpt)[:16],
        "hand": args.hand,
        "objects": objects.reference(),
        "object_ids": list(ids),
        "num": args.num,
        "seed": args.seed,
        "sampling": dataclasses.asdict(sampling),
        "ik": dict(ik_opts),
    }
    return json.loads(json.dumps(req, default=str))  # as the grasp file's meta reads back


def _check_eval_folder(eval_dir: Path, out: Path, request: dict, new=None) -> None:
    """Refuse to sample into ``out`` when its evaluation folder holds results of other grasps.

    Before sampling (``new`` None) the folder must be empty, or hold the results of ``out`` as it is, sampled by
    the same ``request``; after sampling, ``new`` must be the grasps the folder evaluated. So a rerun with
    another seed or setting never replaces the grasp file beside results that are not its own.

    Raises
    ------
    UsageError
        The evaluation folder holds results of other grasps; the message names them and the fix.
    """
    from intermash_core import load_grasps
    from intermash_core.errors import IntermashError, UsageError
    from intermash_core.grasp_file import grasps_hash

    run_path = eval_dir / "run.json"
    if not run_path.is_file() and not (eval_dir / "results.jsonl").is_file():
        return
    fix = (
        f"give another --out file (its results folder is named after it: NAME{eval_dir.name[eval_dir.name.index('.eval_') :]} "
        f"beside NAME.grasps.safetensors), rerun with the settings the folder's grasps were sampled with, or "
        f"delete {eval_dir}"
    )
    try:
        want = json.loads(run_path.read_text()).get("grasps_hash")
    except (OSError, ValueError) as exc:
        raise UsageError(f"--eval: {run_path} is not readable ({exc}); {fix}") from None
    if new is not None:
        if grasps_hash(new) != want:
            raise UsageError(
                f"--eval: the grasps sampled now differ from the ones evaluated in {eval_dir} (grasps_hash "
                f"{grasps_hash(new)}, its run.json has {want}); {out} is left as it was; {fix}"
            )
        return
    why = None
    if not out.is_file():
        why = f"{out} does not exist"
    else:
        try:
            old = load_grasps(out)
        except IntermashError as exc:
            raise UsageError(
                f"--eval: {eval_dir} holds results, and {out} is not readable ({exc}); {fix}"
            ) from None
        if grasps_hash(old) != want:
            why = f"{out} is not the grasp file evaluated there (grasps_hash {grasps_hash(old)}, run.json {want})"
        else:
            before = old.meta.get("sample_request")
            if before != request:
                if isinstance(before, dict):
                    keys = sorted(k for k in set(before) | set(request) if before.get(k) != request.get(k))
                    shown = ", ".join(
                        f"{k} (file: {before.get(k)!r}, this run: {request.get(k)!r})"
                        if not isinstance(request.get(k), (dict, list))
                        else k
                        for k in keys
                    )
                    why = f"{out} was sampled with other settings: {shown} differ"
                else:
                    why = f"{out} records no sample_request (written by another command or an older version)"
    if why:
        raise UsageError(
            f"--eval: {eval_dir} holds the results of other grasps than this run would sample ({why}); sampling "
            f"would replace {out} and leave those results beside the wrong grasps. Nothing was sampled; {fix}"
        )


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
    if args.identity:
        from .lit import result_identity

        cfg.validate()
        print(json.dumps({"identity": result_identity(cfg)}, indent=2, default=str))
        return 0
    if cfg.out:
        from intermash_core.files import check_output_folder

        check_output_folder(cfg.out, "out")  # a file or an unwritable place: before the data is read
    res = train(cfg, resolved)
    print(json.dumps(res, indent=2))
    return 0


def _cmd_sample(args) -> int:
    import numpy as np

    from intermash_core import create, save_grasps
    from intermash_core.cli import key_values
    from intermash_core.errors import UsageError
    from intermash_core.interfaces import resolve_object_set

    from .generator import DiTGenerator
    from .pipeline import DEFAULT_IK, sample_grasps

    eval_dir = _check_sample_outputs(args)
    gen = DiTGenerator.from_checkpoint(args.ckpt)
    create("hands", args.hand)  # an unknown hand fails here, listing the known ones, before any work
    objects = resolve_object_set(args.objects)
    ids = _object_ids(objects, args.objects, args.split)
    if args.max_objects < 0:
        raise UsageError(f"--max-objects must be >= 0, got {args.max_objects}")
    if args.max_objects and args.max_objects < len(ids):
        ids = [ids[i] for i in np.linspace(0, len(ids) - 1, args.max_objects).round().astype(int)]
    s = _sampling_options(args, gen)
    ik_opts = key_values(args.ik, "--ik")
    create("ik_solvers", "patch", {**DEFAULT_IK, **ik_opts})  # a bad key or value fails here, before sampling
    request = _sample_request(args, gen, objects, ids, s, ik_opts)
    if eval_dir is not None:  # before sampling: the results folder must be this file's (or empty)
        _check_eval_folder(eval_dir, args.out, request)
    res = sample_grasps(gen, args.hand, objects, ids, args.num, args.seed, s, ik_config=ik_opts or None)
    fell_back = res.init != s.init  # a hand the retrieval bank lacks samples from noise
    res.grasps.meta = {**res.grasps.meta, "sample_request": request}
    if eval_dir is not None:  # again before the grasp file is replaced (sampling may not be bit-equal)
        _check_eval_folder(eval_dir, args.out, request, res.grasps)
    save_grasps(args.out, res.grasps)
    if args.tokens is not None:
        _save_sampled_tokens(args, gen, res, objects)
    out = {
        "grasps": len(res.grasps),
        "objects": len(ids),
        "hand": args.hand,
        "zero_shot": res.zero_shot,
        "init": res.init,  # noise, retrieval (the nearest training objects' grasps, SDEdit) or bank (those grasps)
        "trained_hands": gen.hands,
        "seconds": res.seconds,
        "ik_residual_mm_mean": float(res.grasps.extras["ik_residual_m"].mean() * 1000),
        "ik": res.grasps.meta["ik"],  # the patch-IK options the samples were solved with
        "out": str(args.out),
    }
    if args.eval:
        out["eval"] = _evaluate_samples(args, res.grasps, objects, eval_dir)
    if res.zero_shot:
        print(
            f"note: {args.hand!r} was not in training ({', '.join(gen.hands)}); sampled zero-shot from its template"
        )
    if fell_back:
        print(
            f"note: the checkpoint holds no training grasps of {args.hand!r}; sampled from noise (init=noise)"
        )
    print(json.dumps(out, indent=2))
    return 0


def _check_sample_outputs(args) -> Path | None:
    """``--out``, ``--tokens`` and the ``--eval`` results folder must be writable (and ``--split`` valid) before
    any work; returns the results folder (``None`` without ``--eval``)."""
    from intermash_core.errors import UsageError
    from intermash_core.files import check_output_file, check_output_folder

    if args.out.is_dir():
        raise UsageError(f"--out {args.out} is a folder; give a .grasps.safetensors file path")
    check_output_file(args.out, "--out", "grasp file")
    if args.tokens is not None:
        check_output_file(args.tokens, "--tokens", "token shard")
    eval_dir = None
    if args.eval:
        eval_name = Path(args.eval).stem if Path(args.eval).suffix in (".yaml", ".yml") else args.eval
        eval_dir = check_output_folder(_eval_dir(args.out, eval_name), "--eval (its results folder)")
    if args.split not in (None, "train", "test", "all"):
        raise UsageError(f"--split must be train, test or all, got {args.split!r}")
    return eval_dir


def _sampling_options(args, gen):
    """The checkpoint's sampling options with ``--sampling KEY=VALUE``, ``--sampler``, ``--steps`` and
    ``--guidance`` applied (checked)."""
    from intermash_core.cli import key_values

    over = key_values(args.sampling, "--sampling")
    if args.sampler:
        over["sampler"] = args.sampler
    if args.steps is not None:
        over["steps"] = args.steps
    if args.guidance:
        over["guidance"] = args.guidance == "on"
    return gen.sampling.replace(over, "sample --sampling")


def _save_sampled_tokens(args, gen, res, objects) -> None:
    """``--tokens``: the sampled raw tokens as a token shard of kind sampled (no ground-truth pose)."""
    import numpy as np
    import torch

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


def _evaluate_samples(args, grasps, objects, eval_dir: Path) -> dict:
    """``--eval PROTOCOL``: the sampled grasps simulated into ``eval_dir``; returns the summary's headline."""
    from intermash_core import create

    hand = create("hands", args.hand, {"dtype": "float64"})
    with create("evaluators", "sapien", {"protocol": args.eval, "workers": args.workers}) as ev:
        rep = ev.evaluate(hand, grasps, objects, out_dir=eval_dir)
    s = rep.summary
    return {
        "protocol": args.eval,
        "success_rate": s.success_rate,
        "suc6": s.suc6,
        "suc1": s.suc1,
        "penetration_mm_mean": s.penetration_mm_mean,
        "diversity": s.diversity,
        "results": str(eval_dir),
    }
