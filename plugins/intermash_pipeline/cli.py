"""The ``pipeline`` plugin's commands: ``intermash quickstart`` and ``intermash experiment NAME``."""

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
        args.name, args.preset, out, progress=lambda m: print(m, flush=True), tokens=tokens, ik=ik
    )
    print((out / "table.md").read_text())
    print(f"table: {out / 'table.md'} ({len(rows)} rows), {out / 'table.json'}")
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
    add_ik_option(
        p,
        "passed to `intermash sample --ik`; penetration=0 is the plain fit the designs run before 2026-12-18 used",
    )
    p.set_defaults(func=_cmd_experiment)

    p = subparsers.add_parser("quickstart", help="run the main job on the built-in defaults (small, CPU)")
    p.add_argument("--out", default=None, help="output folder (default runs/quickstart)")
    p.add_argument("--config", action="append", help="YAML config file(s)")
    p.add_argument("overrides", nargs="*", help="key=value overrides")
    p.set_defaults(func=_cmd_quickstart)
