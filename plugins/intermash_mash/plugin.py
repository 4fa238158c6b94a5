"""hookimpls of the ``mash`` plugin: the ``intermash`` representation and ``intermash hand patches``."""

from __future__ import annotations

from intermash_core import hookimpl


def _make(cfg):
    from .representation import InterMASH

    return InterMASH(cfg)


@hookimpl
def register_representations(register):
    from .representation import InterMASHConfig

    register(
        "intermash",
        _make,
        config=InterMASHConfig,
        description="InterMASH: fixed Fibonacci anchors, SH patches of hand and object, SH contact",
    )


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
