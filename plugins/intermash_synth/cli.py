"""``intermash data synth``, ``intermash data refine``, ``intermash data rebuild`` and ``intermash data pack``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import add_fabric_options, command_group

    g = command_group(subparsers, "data", "objects, grasp synthesis, dataset import/export")
    p = g.add_parser(
        "synth", help="synthesise grasps for a hand on an object set, filtered in SAPIEN (resumable)"
    )
    p.add_argument("--hand", default=None, help="registered hand (default: the config file's)")
    p.add_argument("--objects", default=None, help="object set name or mesh folder (default: primitives)")
    p.add_argument("--per-object", type=int, default=None, help="candidates per object")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--config", action="append", help="YAML config file(s)")
    add_fabric_options(p, "cpu", "the config's device=...")
    p.add_argument(
        "overrides", nargs="*", help="key=value overrides (e.g. synthesis.iterations=3000 split=test)"
    )
    p.set_defaults(func=_cmd_synth)

    p = g.add_parser(
        "refine", help="optimise given grasps (e.g. sampled ones) further with the synthesis energy"
    )
    p.add_argument("grasps", type=Path, help="a .grasps.safetensors file")
    p.add_argument("--out", type=Path, required=True, help="the refined .grasps.safetensors file")
    p.add_argument("--objects", default=None, help="object set name or mesh folder (default: from the file)")
    p.add_argument("--config", action="append", help="YAML config file(s) (RefineConfig)")
    p.add_argument(
        "overrides", nargs="*", help="key=value overrides (e.g. iterations=300 synthesis.step_size=0.002)"
    )
    p.set_defaults(func=_cmd_refine)

    p = g.add_parser(
        "rebuild",
        help="a new dataset version from a dataset's accepted grasps: refined inside the joint limits, simulated "
        "again (resumable)",
    )
    p.add_argument("source", type=Path, help="the dataset folder to rebuild (e.g. data/intermash-synth-v1)")
    p.add_argument(
        "--out", type=Path, required=True, help="the new dataset folder (written when all is done)"
    )
    p.add_argument("--work", type=Path, default=None, help="work folder (default: .OUT.work beside OUT)")
    p.add_argument("--config", action="append", help="YAML config file(s) (RebuildConfig)")
    p.add_argument("overrides", nargs="*", help="key=value overrides (e.g. iterations=200 hands=[allegro])")
    p.set_defaults(func=_cmd_rebuild)

    p = g.add_parser(
        "pack", help="pack finished synthesis runs (one per hand) into a versioned dataset folder"
    )
    p.add_argument("runs", nargs="+", type=Path, help="synthesis output folders")
    p.add_argument("--name", required=True, help="dataset name, e.g. intermash-synth-v1")
    p.add_argument("--version", dest="dataset_version", type=int, default=1, help="dataset version number")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (replaced when the pack succeeds)")
    p.add_argument(
        "--synthesis-commit", default=None, help="commit the runs were made with (if they lack job.json's)"
    )
    p.set_defaults(func=_cmd_pack)


def _cmd_synth(args) -> int:
    from intermash_core.cli import progress_bar
    from intermash_core.config import load_config

    from .job import SynthJobConfig, run_synthesis

    ov = list(args.overrides) + ([f"hand={args.hand}"] if args.hand else [])
    ov += [f"objects={args.objects}"] if args.objects else []
    if args.per_object is not None:
        ov.append(f"per_object={args.per_object}")
    cfg, _ = load_config(SynthJobConfig, args.config or [], ov)
    cfg.validate()
    if args.devices * args.num_nodes > 1:
        import lightning as L

        from .job import _fabric_main

        fabric = L.Fabric(
            accelerator=args.accelerator, devices=args.devices, num_nodes=args.num_nodes, strategy="ddp"
        )
        fabric.launch(_fabric_main, cfg, args.out)
        return 0
    with progress_bar() as prog:
        tasks = {}

        def progress(kind, done, total, label):
            if kind not in tasks:
                tasks[kind] = prog.add_task(kind, total=total)
            prog.update(tasks[kind], completed=done, total=total, description=f"{kind}: {label}")

        summary = run_synthesis(cfg, args.out, progress)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_refine(args) -> int:
    import shutil

    import numpy as np

    from intermash_core import load_grasps, save_grasps
    from intermash_core.cli import progress_bar
    from intermash_core.config import load_config
    from intermash_core.files import check_output_file
    from intermash_core.interfaces import resolve_object_set

    from .refine import RefineConfig, refine_grasps

    check_output_file(args.out, "--out", ".grasps.safetensors file")  # before any work
    work = args.out.with_name(f".{args.out.name}.parts")  # finished batches: a rerun after a kill resumes
    cfg, _ = load_config(RefineConfig, args.config or [], list(args.overrides))
    cfg.validate()
    grasps = load_grasps(args.grasps)
    objects = resolve_object_set(args.objects, grasps.meta)
    with progress_bar(transient=True) as prog:
        task = prog.add_task("refine", total=len(grasps))
        out = refine_grasps(
            grasps, objects, cfg, progress=lambda d, n: prog.update(task, completed=d), work_dir=work
        )
    save_grasps(args.out, out)
    shutil.rmtree(work, ignore_errors=True)  # the result is saved: the finished batches are no longer needed
    e = out.extras.get("E")
    print(
        json.dumps(
            {
                "grasps": len(out),
                "iterations": cfg.iterations,
                "seconds": out.meta["refine"]["seconds"],
                "energy_mean": float(np.nanmean(e)) if e is not None and len(e) else None,
                "out": str(args.out),
            },
            indent=2,
        )
    )
    return 0


def _cmd_rebuild(args) -> int:
    from intermash_core.cli import progress_bar
    from intermash_core.config import load_config
    from intermash_core.files import check_output_folder

    from .rebuild import RebuildConfig, rebuild_dataset

    check_output_folder(args.out, "--out")  # before any work
    cfg, _ = load_config(RebuildConfig, args.config or [], list(args.overrides))
    cfg.validate()
    with progress_bar() as prog:
        tasks = {}

        def progress(hand, stage, done, total):
            key = (hand, stage)
            if key not in tasks:
                tasks[key] = prog.add_task(f"{hand}: {stage}", total=total)
            prog.update(tasks[key], completed=done, total=total)

        hands = rebuild_dataset(args.source, args.out, cfg, args.work, progress)
    for h, e in hands.items():
        print(f"{h}: {e['accepted']} of {e['candidates']} pass again ({e['success_before']:.1%})")
    print(f"dataset: {args.out}")
    return 0


def _cmd_pack(args) -> int:
    from .pack import pack_dataset

    hands = pack_dataset(args.runs, args.out, args.name, args.dataset_version, args.synthesis_commit)
    for h, e in hands.items():
        print(f"{h}: {e['accepted']} accepted of {e['candidates']} candidates on {e['objects']} objects")
    print(f"dataset: {args.out}")
    return 0
