"""hookimpls of the ``tokens`` plugin: ``intermash encode``."""

from __future__ import annotations

from intermash_core import hookimpl


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
