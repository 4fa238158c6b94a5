"""hookimpls of the ``sapien`` plugin: the ``sapien`` and ``geometric`` evaluators and ``intermash eval``."""

from __future__ import annotations

from intermash_core import hookimpl


def _make_sapien(cfg):
    from .evaluator import SapienEvaluator

    return SapienEvaluator(cfg)


def _make_geometric(cfg):
    from .geometric import GeometricEvaluator

    return GeometricEvaluator(cfg)


@hookimpl
def register_evaluators(register):
    from .evaluator import SapienConfig
    from .geometric import GeometricConfig

    register(
        "sapien",
        _make_sapien,
        config=SapienConfig,
        description="SAPIEN CPU physics: protocols dro (D(R,O)), dexgraspnet and dga (DGA push test); resumable, parallel",
    )
    register(
        "geometric",
        _make_geometric,
        config=GeometricConfig,
        description="penetration, contact distance and self-penetration without a simulator",
    )


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
