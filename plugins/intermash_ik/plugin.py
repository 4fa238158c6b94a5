"""hookimpls of the ``ik`` plugin: the ``patch`` IK solver and ``intermash ik TOKENS --out GRASPS``."""

from __future__ import annotations

from intermash_core import hookimpl


def _make(cfg):
    from .ik import PatchIKSolver

    return PatchIKSolver(cfg)


@hookimpl
def register_ik_solvers(register):
    from .ik import IKConfig

    register(
        "patch",
        _make,
        config=IKConfig,
        description="patch-wise IK: Umeyama root + batched FK optimisation of per-patch Chamfer (method=global: one Chamfer)",
    )


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
