"""Object library: built-in procedural objects and mesh folders."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from intermash_core import create
from intermash_core.errors import ObjectAssetError
from intermash_core.testing import ObjectSetContract


class TestPrimitives(ObjectSetContract):
    def make_object_set(self):
        return create("object_sets", "primitives")


def test_primitives_cover_the_kinds_sizes_and_a_fixed_split():
    from intermash_objects.objects import KINDS

    s = create("object_sets", "primitives")
    assert len(s.ids()) == 6 * len(KINDS) and len(s.ids("test")) == len(KINDS)
    assert s.ids("test") == create("object_sets", "primitives").ids("test")
    for oid in s.ids():
        m = s[oid].to_trimesh()
        assert m.is_watertight and 0.03 <= m.extents.max() <= 0.20, (oid, m.extents)
        assert np.linalg.norm((m.bounds[0] + m.bounds[1]) / 2) < 1e-9  # centred
    a = create("object_sets", "primitives", {"seed": 0})["mug_02"].vertices
    b = create("object_sets", "primitives", {"seed": 0})["mug_02"].vertices
    c = create("object_sets", "primitives", {"seed": 1})["mug_02"].vertices
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.allclose(a, c)


def test_point_clouds_are_deterministic():
    o = create("object_sets", "primitives")["torus_00"]
    p1, n1 = o.sample_points(500, seed=3)
    p2, _ = o.sample_points(500, seed=3)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_allclose(np.linalg.norm(n1, axis=1), 1, atol=1e-9)


class TestMeshFolder(ObjectSetContract):
    @pytest.fixture(autouse=True)
    def _assets(self, shared_assets):
        self.path = shared_assets / "objects" / "contactdb"

    def make_object_set(self):
        return create("object_sets", "mesh_folder", {"path": str(self.path), "test_fraction": 0.2})


def test_mesh_folder_formats_and_errors(tmp_path):
    box = trimesh.creation.box(extents=[0.05, 0.04, 0.03])
    box.apply_translation([0.1, 0.2, 0.3])
    for ext in ("obj", "stl", "ply", "glb"):
        box.export(tmp_path / f"box_{ext}.{ext}")
    s = create("object_sets", "mesh_folder", {"path": str(tmp_path)})
    assert sorted(s.ids()) == ["box_glb", "box_obj", "box_ply", "box_stl"]
    for oid in s.ids():
        m = s[oid].to_trimesh()
        assert m.is_watertight and np.allclose((m.bounds[0] + m.bounds[1]) / 2, 0, atol=1e-9)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "empty.obj").write_text("")
    with pytest.raises(ObjectAssetError, match="empty.obj"):
        create("object_sets", "mesh_folder", {"path": str(bad)})["empty"]
    mm = tmp_path / "mm"
    mm.mkdir()
    trimesh.creation.box(extents=[50, 40, 30]).export(mm / "bigbox.stl")
    with pytest.raises(ObjectAssetError, match="millimetres"):
        create("object_sets", "mesh_folder", {"path": str(mm)})["bigbox"]
    assert (
        create("object_sets", "mesh_folder", {"path": str(mm), "scale": 0.001})["bigbox"]
        .to_trimesh()
        .is_watertight
    )
    op = tmp_path / "open"
    op.mkdir()
    m = trimesh.creation.icosphere(2, 0.03)
    m.update_faces(np.arange(len(m.faces)) % 7 != 0)  # punch holes: repairable
    m.export(op / "holey.obj")
    trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]], [[0, 1, 2], [0, 2, 3]]).export(
        op / "sheet.obj"
    )
    s = create("object_sets", "mesh_folder", {"path": str(op)})
    assert s["holey"].to_trimesh().is_watertight and any("holes filled" in n for n in s.notes["holey"])
    with pytest.raises(ObjectAssetError, match="not watertight"):
        s["sheet"]
