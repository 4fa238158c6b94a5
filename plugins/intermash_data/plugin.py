"""hookimpls of the ``data`` plugin: object sets, grasp formats and ``intermash data ...``."""

from __future__ import annotations

from intermash_core import hookimpl


@hookimpl
def register_object_sets(register):
    from .objects import MeshFolder, MeshFolderConfig, PrimitiveObjects, PrimitivesConfig

    register(
        "primitives",
        PrimitiveObjects,
        config=PrimitivesConfig,
        description="built-in procedural objects, 3-20 cm, watertight, fixed train/test split",
    )
    register(
        "mesh_folder",
        MeshFolder,
        config=MeshFolderConfig,
        description="any mesh file or folder (.obj .stl .ply .glb), centred and checked",
    )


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
