from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def dgn_subset(shared_assets, asset_hands):
    """Every 29th of DexGraspNet's 1141 released grasps (40 grasps, all 5 objects) on the MJCF hand they were made for."""
    from intermash_core import create

    fmt = create(
        "grasp_formats",
        "dexgraspnet",
        {"meshes": str(shared_assets / "objects/dexgraspnet_samples"), "hand": "ref_shadow_mjcf"},
    )
    [b] = fmt.read(shared_assets / "grasps/dexgraspnet_samples")
    sub = b.select(np.arange(0, len(b), 29))
    objects = create("object_sets", "mesh_folder", b.meta["objects"]["options"])
    from intermash_hands.embodiment import load_embodiment

    hand = load_embodiment(asset_hands["ref_shadow_mjcf"], dtype="float64")
    return hand, sub, objects
