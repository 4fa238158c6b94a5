"""hookimpls of the ``objects`` plugin: the ``primitives`` and ``mesh_folder`` object sets."""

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
