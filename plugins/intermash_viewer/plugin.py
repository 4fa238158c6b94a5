"""hookimpls of the ``viewer`` plugin: ``intermash view``."""

from __future__ import annotations

from intermash_core import hookimpl


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
