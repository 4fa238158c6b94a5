"""``intermash eval GRASPS --protocol dro|dexgraspnet|dga|geometric [--workers N] --out DIR``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("eval", help="evaluate grasps in SAPIEN (dro, dexgraspnet) or geometrically")
    p.add_argument("grasps", type=Path, help="a .grasps.safetensors file")
    p.add_argument(
        "--protocol", default="dro", help="dro | dexgraspnet | dga | geometric | path/to/spec.yaml"
    )
    p.add_argument("--workers", type=int, default=1, help="worker subprocesses (0: in this process)")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder (results.jsonl, summary.json, run.json); a rerun resumes, a folder of another run "
        "(other grasps, hand, meshes, protocol or seed) is refused, and one run at a time holds its lock",
    )
    p.add_argument(
        "--objects", default=None, help="object set name or mesh folder (default: from the grasp file)"
    )
    p.add_argument("--hand", default=None, help="hand name (default: from the grasp file)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--devices", type=int, default=1, help="processes on this machine (Lightning Fabric)")
    p.add_argument(
        "--num-nodes", type=int, default=1, help="machines (Lightning Fabric; see docs/evaluation.md)"
    )
    p.set_defaults(func=_cmd_eval)


def _cmd_eval(args) -> int:
    from intermash_core import create, load_grasps
    from intermash_core.cli import console
    from intermash_core.errors import UsageError
    from intermash_core.files import check_output_folder
    from intermash_core.interfaces import resolve_object_set

    from .run_folder import check_joints

    for opt, v in (("--workers", args.workers), ("--devices", args.devices), ("--num-nodes", args.num_nodes)):
        if v < (0 if opt == "--workers" else 1):
            raise UsageError(f"{opt} must be >= {0 if opt == '--workers' else 1}, got {v}")
    check_output_folder(args.out, "--out")  # an existing file or an unwritable place: before any work
    grasps = load_grasps(args.grasps)
    hand = create("hands", args.hand or grasps.hand, {"dtype": "float64"})
    check_joints(hand, grasps)
    objects = resolve_object_set(args.objects, grasps.meta)
    name, options = _evaluator_choice(args)
    ev = create("evaluators", name, options)
    if args.devices * args.num_nodes > 1:
        _launch_processes(args, name, options, hand.name)
        return 0
    con = console()
    s = _evaluate_into_the_folder(args, ev, hand, grasps, objects, con).summary.to_json()
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    _print_summary(args, hand.name, s, con)
    return 0


def _evaluator_choice(args) -> tuple[str, dict]:
    """The evaluator ``--protocol`` names and its options: ``geometric``, else ``sapien`` with the protocol."""
    if args.protocol == "geometric":
        return "geometric", {"seed": args.seed}
    return "sapien", {"protocol": args.protocol, "workers": args.workers, "seed": args.seed}


def _launch_processes(args, name: str, options: dict, hand_name: str) -> None:
    """``--devices`` / ``--num-nodes``: one :func:`~intermash_sapien.eval_job._fabric_main` per process (rank 0
    prints the merged result)."""
    import lightning as L

    from .eval_job import _fabric_main

    fabric = L.Fabric(accelerator="cpu", devices=args.devices, num_nodes=args.num_nodes, strategy="ddp")
    fabric.launch(
        _fabric_main,
        {"name": name, "options": options},
        hand_name,
        str(args.grasps),
        args.objects,
        str(args.out),
    )


def _evaluate_into_the_folder(args, ev, hand, grasps, objects, con):
    """Check that ``--out`` is this run's (or new), hold its lock, record the run and evaluate with a progress
    bar; returns the evaluator's report."""
    from intermash_core.cli import progress_bar
    from intermash_core.files import atomic_write_json, folder_lock

    from .run_folder import check_run, write_run

    ident = ev.run_identity(hand, grasps, objects)
    check_run(args.out, ident)  # a folder of another run is refused before anything is written
    with folder_lock(args.out, "intermash eval"):
        write_run(args.out, ident)
        atomic_write_json(  # only after the identity check passed
            args.out / "eval_config.json",
            {
                "grasps": str(args.grasps),
                "protocol": args.protocol,
                "workers": args.workers,
                "hand": hand.name,
                "seed": args.seed,
                "objects": args.objects or grasps.meta.get("objects", "primitives"),
            },
        )
        with progress_bar(transient=True, remaining=True) as prog:
            task = prog.add_task(f"eval {args.protocol}", total=len(grasps))
            with ev:
                return ev.evaluate(
                    hand,
                    grasps,
                    objects,
                    out_dir=str(args.out),
                    progress=lambda d, n: prog.update(task, completed=d, total=n),
                )


def _print_summary(args, hand_name: str, s: dict, con) -> None:
    """The summary as a table, and where the results are."""
    from rich.table import Table

    t = Table(title=f"{args.grasps.name}: {args.protocol} ({hand_name})", title_justify="left")
    t.add_column("metric")
    t.add_column("value")
    for k in (
        "n",
        "errors",
        "success_rate",
        "suc6",
        "suc1",
        "penetration_mm_mean",
        "penetration_mm_max",
        "diversity",
        "diversity_with_root",
        "contacts_mean",
        "spec_hash",
    ):
        v = s[k]
        t.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    con.print(t)
    con.print(f"results: {args.out / 'results.jsonl'}  summary: {args.out / 'summary.json'}")
