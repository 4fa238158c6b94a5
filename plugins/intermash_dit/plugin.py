"""hookimpls of the ``dit`` plugin: the ``dit`` generator, ``intermash train``, ``intermash sample`` and
``intermash retrieval-bank``."""

from __future__ import annotations

import dataclasses

from intermash_core import hookimpl


@dataclasses.dataclass
class DiTGeneratorConfig:
    """Options of the ``dit`` generator component: the checkpoint to open."""

    checkpoint: str = ""  # a model.ckpt / last.ckpt written by `intermash train`


def _make(cfg: DiTGeneratorConfig):
    from intermash_core.errors import ConfigError

    from .generator import DiTGenerator

    if not cfg.checkpoint:
        raise ConfigError("generator 'dit' needs checkpoint=PATH (train one with `intermash train`)")
    return DiTGenerator.from_checkpoint(cfg.checkpoint)


@hookimpl
def register_generators(register):
    register(
        "dit",
        _make,
        config=DiTGeneratorConfig,
        description="conditional DiT over token layouts (adaLN-Zero, RoPE, cross-attention, NEA; DDPM/DDIM)",
    )


@hookimpl
def register_commands(subparsers):
    from .bank_cli import add_command
    from .cli import add_commands

    add_commands(subparsers)
    add_command(subparsers)
