"""hookimpls of the example plugin: the object set ``example_cubes`` and the representation ``example_centroids``."""

from __future__ import annotations

import dataclasses

from intermash_core import ObjectMesh, hookimpl
from intermash_core.errors import UnknownComponentError
from intermash_core.interfaces import ObjectSet


@dataclasses.dataclass
class CubesConfig:
    """Options of ``example_cubes``."""

    sizes_cm: list[float] = dataclasses.field(default_factory=lambda: [4.0, 5.0, 6.0, 8.0])
    test_fraction: float = 0.25  # the last quarter of the sizes is the test split


class Cubes(ObjectSet):
    name = "example_cubes"

    def __init__(self, cfg: CubesConfig):
        self.cfg = cfg
        self._ids = [f"cube_{s:g}cm" for s in cfg.sizes_cm]
        n_test = max(1, round(len(self._ids) * cfg.test_fraction))
        self._test = set(self._ids[-n_test:])

    def ids(self, split=None):
        if split is None:
            return list(self._ids)
        return [i for i in self._ids if (i in self._test) == (split == "test")]

    def get_object(self, object_id):
        import trimesh

        if object_id not in self._ids:
            raise UnknownComponentError("object", object_id, self._ids)
        size = self.cfg.sizes_cm[self._ids.index(object_id)] / 100.0
        box = trimesh.creation.box(extents=[size] * 3)
        return ObjectMesh(object_id, box.vertices, box.faces, source=f"example_cubes: {size} m cube")


@hookimpl
def register_object_sets(register):
    register("example_cubes", Cubes, config=CubesConfig, description="cubes of 4-8 cm (example plugin)")


def _make_centroids(cfg):
    from .centroids import Centroids

    return Centroids(cfg)


@hookimpl
def register_representations(register):
    from .centroids import CentroidsConfig  # imported here: loading the plugin does not import torch

    register(
        "example_centroids",
        _make_centroids,
        config=CentroidsConfig,
        description="per anchor: centroids of the nearest hand and object points (example plugin)",
    )
