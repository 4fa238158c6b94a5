"""``intermash data import | export | info | synth`` and ``intermash encode``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import command_group

    p = subparsers.add_parser(
        "encode", help="fit tokens for every grasp of a dataset (sharded, resumable, parallel)"
    )
    p.add_argument("--representation", default="intermash", help="registered representation")
    p.add_argument("--data", type=Path, required=True, help="a grasp file or a folder of them")
    p.add_argument("--out", type=Path, required=True, help="output folder (shards, index.json, stats.json)")
    p.add_argument("--shard-size", type=int, default=256)
    p.add_argument("--objects", default="", help="object set or mesh folder (default: from each grasp file)")
    p.add_argument("--devices", type=int, default=1, help="processes on this machine (Lightning Fabric DDP)")
    p.add_argument("--num-nodes", type=int, default=1, help="machines (Lightning Fabric; see docs/data.md)")
    p.add_argument("--accelerator", default="auto")
    p.add_argument("options", nargs="*", help="representation options key=value (e.g. n_anchors=128)")
    p.set_defaults(func=_cmd_encode)

    g = command_group(subparsers, "data", "objects, grasp synthesis, dataset import/export")
    p = g.add_parser("import", help="import a public grasp dataset into intermash grasp files")
    p.add_argument("format", help="registered grasp format (intermash plugins lists them)")
    p.add_argument("path", type=Path, help="the dataset file or folder")
    p.add_argument(
        "--meshes", default=None, help="folder with the dataset's object meshes (recorded as the object set)"
    )
    p.add_argument("--hand", default=None, help="target hand (default: the format's default)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=_cmd_import)

    p = g.add_parser("export", help="export intermash grasp files to a public format")
    p.add_argument("format")
    p.add_argument("data", type=Path, help="a grasp file or a folder of them")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=_cmd_export)

    p = g.add_parser(
        "synth", help="synthesise grasps for a hand on an object set, filtered in SAPIEN (resumable)"
    )
    p.add_argument("--hand", required=True)
    p.add_argument("--objects", default="primitives", help="object set name or mesh folder")
    p.add_argument("--per-object", type=int, default=None, help="candidates per object")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--config", action="append", help="YAML config file(s)")
    p.add_argument(
        "overrides", nargs="*", help="key=value overrides (e.g. synthesis.iterations=3000 split=test)"
    )
    p.set_defaults(func=_cmd_synth)

    p = g.add_parser("info", help="summarise a folder of grasp files")
    p.add_argument("data", type=Path)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_info)


def _format(name: str, **options):
    from intermash_core import create
    from intermash_core.registry import get_registry

    comp = get_registry().get("grasp_formats", name)
    valid = {
        k: v
        for k, v in options.items()
        if v is not None and comp.config is not None and k in comp.config.__dataclass_fields__
    }
    return create("grasp_formats", name, valid or None)


def _cmd_import(args) -> int:
    from intermash_core import save_grasps

    fmt = _format(args.format, meshes=args.meshes, hand=args.hand)
    if getattr(fmt, "pickled", False):
        print(
            f"note: {args.format} files are pickles; they are read with a restricted unpickler (arrays and plain "
            f"containers only, no code runs)"
        )
    batches = fmt.read(args.path)
    args.out.mkdir(parents=True, exist_ok=True)
    for b in batches:
        p = save_grasps(args.out / f"{args.format}_{b.hand}.grasps.safetensors", b)
        print(f"{p}: {len(b)} grasps of hand {b.hand!r} on {len(set(b.object_ids))} objects")
    return 0


def _cmd_export(args) -> int:
    from intermash_core import load_grasps
    from intermash_core.grasp_file import grasp_files

    fmt = _format(args.format)
    batches = [load_grasps(f) for f in grasp_files(args.data)]
    out = fmt.write(batches, args.out)
    print(f"wrote {sum(len(b) for b in batches)} grasps to {out}")
    return 0


def data_info(path: Path) -> dict:
    """Counts per file, hand and object of a grasp file or folder."""
    import numpy as np

    from intermash_core import load_grasps
    from intermash_core.grasp_file import grasp_files

    rows = []
    for f in grasp_files(path):
        b = load_grasps(f)
        objs = {}
        for o in b.object_ids:
            objs[o] = objs.get(o, 0) + 1
        rows.append(
            {
                "file": str(f),
                "hand": b.hand,
                "grasps": len(b),
                "objects": len(objs),
                "per_object": objs,
                "scales": sorted({float(s) for s in np.round(b.object_scales, 6)}),
                "extras": sorted(b.extras),
                "meta": b.meta,
            }
        )
    return {"files": rows, "grasps": sum(r["grasps"] for r in rows)}


def _cmd_synth(args) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from intermash_core.cli import console
    from intermash_core.config import load_config

    from .synth_job import SynthJobConfig, run_synthesis

    ov = list(args.overrides) + [f"hand={args.hand}", f"objects={args.objects}"]
    if args.per_object is not None:
        ov.append(f"per_object={args.per_object}")
    cfg, _ = load_config(SynthJobConfig, args.config or [], ov)
    con = console()
    with Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=con
    ) as prog:
        tasks = {}

        def progress(kind, done, total, label):
            if kind not in tasks:
                tasks[kind] = prog.add_task(kind, total=total)
            prog.update(tasks[kind], completed=done, total=total, description=f"{kind}: {label}")

        summary = run_synthesis(cfg, args.out, progress)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_encode(args) -> int:
    from intermash_core.config import component_config, save_resolved
    from intermash_core.registry import get_registry

    from .encode_job import EncodeJob, run_encode

    comp = get_registry().get("representations", args.representation)
    from omegaconf import OmegaConf

    opts = OmegaConf.to_container(OmegaConf.from_dotlist(list(args.options))) if args.options else {}
    cfg = component_config(comp, opts, where=lambda k: "command line")
    import dataclasses

    job = EncodeJob(
        args.representation, dataclasses.asdict(cfg) if cfg is not None else {}, args.shard_size, args.objects
    )
    args.out.mkdir(parents=True, exist_ok=True)
    save_resolved(job, args.out, "encode_config.yaml")
    if args.devices * args.num_nodes > 1:
        import lightning as L

        from .encode_job import _fabric_main

        fabric = L.Fabric(
            accelerator=args.accelerator, devices=args.devices, num_nodes=args.num_nodes, strategy="ddp"
        )
        fabric.launch(_fabric_main, job, args.data, args.out)
        return 0
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from intermash_core.cli import console

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console(),
    ) as prog:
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


def _cmd_info(args) -> int:
    info = data_info(args.data)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return 0
    for r in info["files"]:
        print(
            f"{r['file']}: {r['grasps']} grasps, hand {r['hand']}, {r['objects']} objects, scales {r['scales'][:6]}"
        )
        src = r["meta"].get("source_format")
        if src:
            print(f"  imported from {src} ({r['meta'].get('source_file', '')})")
    print(f"total: {info['grasps']} grasps")
    return 0
