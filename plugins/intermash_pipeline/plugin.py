"""hookimpls of the ``pipeline`` plugin: ``intermash quickstart`` and ``intermash experiment`` (in ``cli.py``)."""

from __future__ import annotations

from intermash_core import hookimpl


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
