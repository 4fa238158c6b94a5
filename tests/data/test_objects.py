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


def test_meshes_hole_filling_cannot_close_are_remeshed_and_keep_the_original(tmp_path):
    """A sphere with a cap cut off (one large hole: trimesh fills only small ones) is remeshed watertight; the
    object records the repair and keeps the open original for pictures."""
    r, z_cut = 0.03, 0.02
    sphere = trimesh.creation.icosphere(2, r)
    keep = sphere.triangles_center[:, 2] < z_cut
    holey = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    holey.remove_unreferenced_vertices()
    assert not holey.is_watertight
    holey.export(tmp_path / "cut.stl")
    s = create("object_sets", "mesh_folder", {"path": str(tmp_path), "centre": False, "remesh_edge": 0.002})
    o = s["cut"]
    m = o.to_trimesh()
    assert m.is_watertight and m.volume > 0
    # the solid is the sphere below the cut: the spherical cap volume pi h^2 (3r - h) / 3 is missing
    h = r - z_cut
    want = 4 / 3 * np.pi * r**3 - np.pi * h**2 * (3 * r - h) / 3
    assert abs(m.volume - want) / want < 0.05, (m.volume, want)  # (the icosphere is 1 % below the sphere)
    # the repair is recorded: the new flat cap lies up to the hole's radius from the original surface
    hole_r = np.sqrt(r**2 - z_cut**2)
    assert o.repair is not None and o.repair["edge_length"] == 0.002
    assert 0.8 * hole_r < o.repair["max_distance_m"] < 1.05 * hole_r, o.repair
    assert o.repair["mean_distance_m"] < 0.25 * hole_r
    assert any("remeshed watertight" in n for n in s.notes["cut"])
    # pictures draw the original (open) surface; physics uses the closed one
    vv, vf = o.visual_mesh()
    assert len(vf) == len(holey.faces) and not trimesh.Trimesh(vv, vf).is_watertight
    assert o.scaled(2.0).visual_mesh()[0].max() == pytest.approx(2 * vv.max())
    # without remeshing the error names the file and the ways out
    with pytest.raises(ObjectAssetError, match="cut.stl.*remesh: true or allow_open: true"):
        create("object_sets", "mesh_folder", {"path": str(tmp_path), "remesh": False})["cut"]


def test_contactdb_meshes_trimesh_cannot_repair_are_remeshed_close_to_the_original(shared_assets):
    s = create("object_sets", "mesh_folder", {"path": str(shared_assets / "objects" / "contactdb")})
    for oid in ("flashlight", "stapler", "toothpaste"):
        o = s[oid]
        m = o.to_trimesh()
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0, oid
        # their holes are small: the new surface stays within 2 mm of the scan everywhere (measured 1.1-1.3 mm)
        assert o.repair is not None and o.repair["max_distance_m"] < 0.002, (oid, o.repair)
        assert o.repair["mean_distance_m"] < 0.0002, (oid, o.repair)
        ext = o.to_trimesh().extents
        np.testing.assert_allclose(ext, trimesh.Trimesh(*o.visual_mesh()).extents, atol=0.0015)


def test_a_decomposition_beside_its_mesh_is_the_same_object(tmp_path):
    """YCB's item folders hold ``textured.obj`` and ``textured_vhacd.stl``: one object, named after the item."""
    for item in ("005_tomato_soup_can", "014_lemon"):
        d = tmp_path / item / "google_16k"
        d.mkdir(parents=True)
        trimesh.creation.cylinder(radius=0.03, height=0.1).export(d / "textured.obj")
        trimesh.creation.cylinder(radius=0.03, height=0.1, sections=8).export(d / "textured_vhacd.stl")
    (tmp_path / "loose_vhacd.stl").write_bytes((d / "textured_vhacd.stl").read_bytes())  # no mesh beside it
    s = create("object_sets", "mesh_folder", {"path": str(tmp_path)})
    assert s.ids() == ["005_tomato_soup_can", "014_lemon", "loose_vhacd"]
    assert len(s["014_lemon"].faces) > 8 * 4  # the mesh, not its 8-sided decomposition
    assert s.decompositions[d / "textured.obj"] == d / "textured_vhacd.stl"
