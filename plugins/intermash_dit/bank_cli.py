"""``intermash retrieval-bank``: add the training grasps to a checkpoint for retrieval-seeded sampling."""

from __future__ import annotations

import json
from pathlib import Path


def add_command(subparsers) -> None:
    p = subparsers.add_parser(
        "retrieval-bank",
        help="write a copy of a DiT checkpoint holding its training grasps (for --sampling init=retrieval)",
        description=(
            "Quantise the generated channels of every grasp in the token folders to 8 bits and store them, with "
            "the condition tokens of their objects, in a copy of the checkpoint. `intermash sample` with "
            "sampling init=retrieval then starts each sample from a training grasp of the nearest training "
            "objects, noised to init_t, instead of pure noise."
        ),
    )
    p.add_argument("--ckpt", type=Path, required=True, help="a model.ckpt of `intermash train`")
    p.add_argument(
        "--data",
        type=Path,
        nargs="+",
        required=True,
        help="encode folders (one per hand) the checkpoint was trained on",
    )
    p.add_argument("--out", type=Path, required=True, help="the checkpoint to write (may be --ckpt itself)")
    p.add_argument(
        "--sampling", action="append", default=[], metavar="KEY=VALUE",
        help="also store this sampling default in the checkpoint (repeatable), e.g. init=retrieval init_t=300",
    )  # fmt: skip
    p.set_defaults(func=_cmd)


def _cmd(args) -> int:
    from intermash_core.cli import key_values
    from intermash_core.files import check_output_file

    from .retrieval import attach_bank

    check_output_file(args.out, "--out", "checkpoint")
    sampling = key_values(args.sampling, "--sampling")
    print(json.dumps(attach_bank(args.ckpt, args.data, args.out, sampling)))
    return 0
