"""hookimpls of the ``formats`` plugin: grasp formats and ``intermash data import | export | info``."""

from __future__ import annotations

from intermash_core import hookimpl


@hookimpl
def register_grasp_formats(register):
    from .formats.cmap import CmapConfig, CmapFormat, DROFormat, MultiDexFormat
    from .formats.dexgraspnet import DexGraspNetConfig, DexGraspNetFormat
    from .formats.grab import GrabConfig, GrabFormat

    register(
        "dexgraspnet", DexGraspNetFormat, config=DexGraspNetConfig, description=DexGraspNetFormat.description
    )
    register("dro", DROFormat, config=CmapConfig, description=DROFormat.description)
    register("multidex", MultiDexFormat, config=CmapConfig, description=MultiDexFormat.description)
    register("cmap", CmapFormat, config=CmapConfig, description=CmapFormat.description)
    register("grab", GrabFormat, config=GrabConfig, description=GrabFormat.description)


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
