"""``intermash encode``: fit tokens for every grasp of a dataset (sharded, resumable, parallel)."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import add_fabric_options

    p = subparsers.add_parser(
        "encode", help="fit tokens for every grasp of a dataset (sharded, resumable, parallel)"
    )
    p.add_argument("--representation", default="intermash", help="registered representation")
    p.add_argument("--data", type=Path, required=True, help="a grasp file or a folder of them")
    p.add_argument("--out", type=Path, required=True, help="output folder (shards, index.json, stats.json)")
    p.add_argument("--shard-size", type=int, default=256)
    p.add_argument("--objects", default="", help="object set or mesh folder (default: from each grasp file)")
    add_fabric_options(p, "auto", "the representation's device=...")
    p.add_argument("options", nargs="*", help="representation options key=value (e.g. n_anchors=128)")
    p.set_defaults(func=_cmd_encode)


def _cmd_encode(args) -> int:
    from intermash_core.config import component_config
    from intermash_core.registry import get_registry

    from .encode_job import EncodeJob, run_encode

    comp = get_registry().get("representations", args.representation)
    from omegaconf import OmegaConf

    opts = OmegaConf.to_container(OmegaConf.from_dotlist(list(args.options))) if args.options else {}
    cfg = component_config(comp, opts, where=lambda k: "command line")
    import dataclasses

    from intermash_core.errors import UsageError
    from intermash_core.files import check_output_folder

    from .encode_job import check_representation_options

    for opt, v in (
        ("--shard-size", args.shard_size),
        ("--devices", args.devices),
        ("--num-nodes", args.num_nodes),
    ):
        if v < 1:
            raise UsageError(f"{opt} must be >= 1, got {v}")
    check_representation_options(args.representation, dict(opts))  # before anything is written
    check_output_folder(args.out, "--out")
    job = EncodeJob(
        args.representation, dataclasses.asdict(cfg) if cfg is not None else {}, args.shard_size, args.objects
    )
    if args.devices * args.num_nodes > 1:
        import lightning as L

        from .encode_job import _fabric_main

        fabric = L.Fabric(
            accelerator=args.accelerator, devices=args.devices, num_nodes=args.num_nodes, strategy="ddp"
        )
        fabric.launch(_fabric_main, job, args.data, args.out)
        return 0
    from intermash_core.cli import progress_bar

    with progress_bar() as prog:
        task = prog.add_task("encode", total=None)
        res = run_encode(
            job,
            args.data,
            args.out,
            progress=lambda d, n, lab: prog.update(task, completed=d, total=n, description=f"encode {lab}"),
        )
    for f, i, loss in res.get("failed", []):
        print(
            f"warning: grasp {i} of {f} did not fit (mean patch loss {loss * 1000:.1f} mm); left out of the tokens"
        )
    print(json.dumps({k: v for k, v in res.items() if k != "failed"}, indent=2))
    return 0
