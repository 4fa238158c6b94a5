"""The ``pipeline`` plugin's commands: ``intermash quickstart``, ``intermash experiment NAME`` and
``intermash adapt HAND``."""

from __future__ import annotations

__all__ = ["add_commands"]


def _cmd_quickstart(args) -> int:
    import json

    from intermash_core.config import load_config

    from .quickstart import QuickstartConfig, run_quickstart

    overrides = list(args.overrides) + ([f"out={args.out}"] if args.out else [])
    cfg, _ = load_config(QuickstartConfig, args.config or [], overrides)
    report = run_quickstart(cfg, progress=lambda m: print(m, flush=True))
    print(json.dumps(report, indent=2))
    print(f"report: {cfg.out}/report.json")
    return 0


def _cmd_experiment(args) -> int:
    from pathlib import Path

    from .experiments import run_experiment

    out = Path(args.out or f"runs/experiments/{args.name}-{args.preset}")
    from intermash_core.cli import key_values

    tokens = Path(args.tokens) if args.tokens else None
    ik = key_values(args.ik, "--ik")
    rows = run_experiment(
        args.name,
        args.preset,
        out,
        progress=lambda m: print(m, flush=True),
        tokens=tokens,
        ik=ik,
        seeds=args.seeds,
        floor=args.floor,
        first_seed=args.first_seed,
        reuse=[Path(d) for d in args.reuse],
    )
    print((out / "table.md").read_text())
    print(f"table: {out / 'table.md'} ({len(rows)} rows), {out / 'table.json'}")
    return 0


def _cmd_adapt(args) -> int:
    import json

    from intermash_core.config import load_config

    from .adapt import AdaptConfig, run_adapt
    from .quickstart import default_checkpoint

    over = [f"hand={args.hand}", f"ckpt={args.ckpt or default_checkpoint()}"]
    for key in ("objects", "minutes", "rounds", "out", "workers"):
        v = getattr(args, key)
        if v is not None:
            over.append(f"{key}={v}")
    cfg, _ = load_config(AdaptConfig, args.config or [], [*args.overrides, *over])
    report = run_adapt(cfg, progress=lambda m: print(m, flush=True))
    out = cfg.out or f"runs/adapt/{cfg.hand}"
    print(json.dumps({k: report[k] for k in ("hand", "zero_shot", "rounds", "minutes", "stopped")}, indent=2))
    print(f"report: {out}/report.md, checkpoint: {out}/model.ckpt, dataset: {out}/dataset")
    return 0


def add_commands(subparsers) -> None:
    from intermash_core.cli import add_ik_option

    from .experiments import EXPERIMENTS, PRESETS

    p = subparsers.add_parser(
        "experiment", help="run one of the paper's experiments (train, sample, IK, dro)"
    )
    p.add_argument("name", choices=sorted(EXPERIMENTS), help="the experiment design")
    p.add_argument(
        "--preset", default="tiny", choices=sorted(PRESETS), help="tiny (CI), cpu (~1 h), paper (GPUs)"
    )
    p.add_argument(
        "--out", default=None, help="output folder (default runs/experiments/NAME-PRESET); resumes"
    )
    p.add_argument(
        "--tokens",
        default=None,
        help="a token folder shared by experiments (each hand encoded once; default OUT/tokens)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="train and sample every arm with seeds 0..N-1 (a rerun with more seeds keeps the finished ones)",
    )
    p.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="run only seeds K..N-1 (seeds of one design in several processes at once; a full run with "
        "--reuse DIR of those folders then copies them and writes the whole table)",
    )
    p.add_argument(
        "--floor",
        action="store_true",
        help="also simulate each hand's bank floor per seed (the training grasps the sampler starts from, "
        "not denoised: `intermash sample --sampling init=bank`) and report every arm against it",
    )
    p.add_argument(
        "--reuse",
        action="append",
        default=[],
        metavar="DIR",
        help="another experiment folder (repeatable): its finished arms, evaluations and floors are copied where "
        "they are this run's own (same training result identity, same checkpoint bytes and sampling request)",
    )
    add_ik_option(
        p,
        "passed to `intermash sample --ik`; penetration=0 is the plain fit the designs run before 2026-12-18 used",
    )
    p.set_defaults(func=_cmd_experiment)

    p = subparsers.add_parser(
        "adapt",
        help="a new hand to good grasps with no dataset: sample, refine, simulate, fine-tune, repeat",
        description=(
            "Each round samples HAND on the train objects (zero-shot first), refines the samples with the "
            "synthesis energy, keeps those that pass the simulator in OUT/dataset, fine-tunes the checkpoint on "
            "them (replaying its own hands) and measures the raw generator on the test objects. Stops after "
            "--rounds or --minutes; a rerun resumes; OUT/model.ckpt is the last finished round's model."
        ),
    )
    p.add_argument("hand", help="a registered hand (e.g. added with `intermash hand add`)")
    p.add_argument("--ckpt", default=None, help="the DiT checkpoint to adapt (default: the shipped one)")
    p.add_argument(
        "--objects", default=None, help="object set with train and test objects (default primitives)"
    )
    p.add_argument("--minutes", type=float, default=None, help="time budget (default 60)")
    p.add_argument("--rounds", type=int, default=None, help="at most this many rounds (default 10)")
    p.add_argument("--out", default=None, help="output folder (default runs/adapt/HAND); a rerun resumes")
    p.add_argument("--workers", type=int, default=None, help="simulation workers (default 2)")
    p.add_argument("--config", action="append", help="YAML config file(s) (AdaptConfig)")
    p.add_argument(
        "overrides", nargs="*", help="key=value settings (AdaptConfig: plugins/intermash_pipeline/adapt.py)"
    )
    p.set_defaults(func=_cmd_adapt)

    p = subparsers.add_parser("quickstart", help="run the main job on the built-in defaults (small, CPU)")
    p.add_argument("--out", default=None, help="output folder (default runs/quickstart)")
    p.add_argument("--config", action="append", help="YAML config file(s)")
    p.add_argument("overrides", nargs="*", help="key=value overrides")
    p.set_defaults(func=_cmd_quickstart)
