"""hookimpls of the ``vae`` plugin: the ``vae`` representation and ``intermash vae train`` (in ``cli.py``)."""

from __future__ import annotations

from intermash_core import hookimpl


def _make(cfg):
    from .representation import VAERepresentation

    return VAERepresentation(cfg)


@hookimpl
def register_representations(register):
    from .representation import VAEConfig

    register(
        "vae",
        _make,
        config=VAEConfig,
        description="VAE patch embeddings (PointNet VAE per anchor patch; ablation)",
    )


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
