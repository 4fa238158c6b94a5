"""A hand's surface geometry: visual by default, the collision elements with ``surface: collision``; and the
geometry the simulator collides with: the collision elements by default, the visual ones with
``collides: visual``.

The URDF below has fingers whose visual element is a sphere of radius ``R`` and whose collision element is a
concentric sphere of radius ``r``, so every expected value is a radius read off the URDF text.
"""

from __future__ import annotations

import numpy as np
import pytest

from intermash_core.errors import HandAssetError

from .test_descriptions import GOOD

R, r = 0.012, 0.005  # visual and collision radius of the finger links (m)
CENTRE = np.array([0.0, 0.0, 0.02])  # the spheres' centre in their link frame


def _finger(name: str) -> str:
    sph = lambda rad: f'<origin xyz="0 0 0.02"/><geometry><sphere radius="{rad}"/></geometry>'  # noqa: E731
    return f'<link name="{name}"><visual>{sph(R)}</visual><collision>{sph(r)}</collision></link>'


BOX = '<geometry><box size="0.05 0.05 0.02"/></geometry>'
# the three-joint hand of test_descriptions, its links replaced by the spheres above
URDF = (
    GOOD.split("\n", 1)[0].replace('"two"', '"two_spheres"')
    + f"""
  <link name="base"><visual>{BOX}</visual><collision>{BOX}</collision></link>
  {_finger("f1")}
  {_finger("f2")}
  {_finger("t1")}
"""
    + GOOD[GOOD.index("  <joint") :]
)
# an icosphere of 3 subdivisions lies within 0.5 % of its radius
TOL = 0.005 * R


@pytest.fixture
def urdf(tmp_path):
    p = tmp_path / "two_spheres.urdf"
    p.write_text(URDF)
    return p


def test_surface_gap_is_the_difference_of_the_radii(urdf):
    from intermash_hands.description import load_description
    from intermash_hands.geometry import surface_gap

    gap = surface_gap(load_description(urdf))
    assert set(gap) == {"base", "f1", "f2", "t1"}
    assert gap["base"] == pytest.approx(0.0, abs=1e-9)
    for ln in ("f1", "f2", "t1"):
        assert gap[ln] == pytest.approx(R - r, abs=TOL), ln


@pytest.mark.parametrize("surface, radius", [(None, R), ("visual", R), ("collision", r)])
def test_contact_candidates_lie_on_the_chosen_surface(urdf, tmp_path, fresh_registry, surface, radius):
    from intermash_hands.cli import add_hand

    mp, emb = add_hand(urdf, f"spheres_{surface}", out=tmp_path / "hands", surface=surface)
    m = emb.manifest
    assert m.surface == (surface or "visual")
    assert emb.info()["surface"] == (surface or "visual")
    for ln in ("f1", "f2", "t1"):
        d = np.linalg.norm(np.asarray(m.contact_candidates[ln], dtype=float) - CENTRE, axis=1)
        assert np.all(np.abs(d - radius) < TOL + 1e-6), (ln, d)  # candidates are written to 1e-6 m
        assert emb.surface_meshes[ln].extents.max() == pytest.approx(2 * radius, abs=2 * TOL)
    # the simulator's geometry is the collision element whatever the surface
    col = emb.collision_meshes["f1"][0]
    assert col.extents.max() == pytest.approx(2 * r, abs=2 * TOL)
    # the choice is written and read back
    from intermash_hands.manifest import load_manifest

    assert load_manifest(mp).surface == (surface or "visual")


def test_the_gap_is_noted_only_where_it_is_large(urdf, tmp_path, fresh_registry):
    from intermash_hands.cli import add_hand

    _, emb = add_hand(urdf, "spheres_note", out=tmp_path / "hands")
    notes = [n for n in emb.manifest.notes if "collision geometry differs" in n]
    assert len(notes) == 1 and f"median gap {(R - r) * 1000:.1f} mm" in notes[0], emb.manifest.notes
    assert "--surface collision" in notes[0] and "--collides visual" in notes[0]
    same = tmp_path / "same.urdf"
    same.write_text(URDF.replace(f'radius="{r}"', f'radius="{R}"'))
    _, emb2 = add_hand(same, "spheres_same", out=tmp_path / "hands")
    assert not [n for n in emb2.manifest.notes if "collision geometry differs" in n]


def test_a_bad_surface_value_names_the_file_and_the_field(urdf, tmp_path, fresh_registry):
    from intermash_hands.cli import add_hand
    from intermash_hands.manifest import load_manifest

    mp, _ = add_hand(urdf, "spheres_bad", out=tmp_path / "hands")
    mp.write_text(mp.read_text().replace("surface: visual", "surface: mesh"))
    with pytest.raises(HandAssetError) as e:
        load_manifest(mp)
    assert str(mp) in str(e.value) and "surface 'mesh'" in str(e.value) and "collision" in str(e.value)


@pytest.mark.parametrize("collides, radius", [(None, r), ("collision", r), ("visual", R)])
def test_the_simulator_collides_with_the_chosen_geometry(urdf, tmp_path, fresh_registry, collides, radius):
    from intermash_hands.cli import add_hand
    from intermash_hands.manifest import load_manifest
    from intermash_sapien.scene import HandPhysics

    mp, emb = add_hand(urdf, f"spheres_c_{collides}", out=tmp_path / "hands", collides=collides)
    assert emb.info()["collides"] == (collides or "collision")
    assert load_manifest(mp).collides == collides
    hp = HandPhysics.from_embodiment(emb)  # the convex hulls SAPIEN simulates
    for ln in ("f1", "f2", "t1"):
        (hull,) = hp.hulls[ln]
        d = np.linalg.norm(hull - CENTRE, axis=1)  # hull vertices lie on the chosen sphere
        assert np.all(np.abs(d - radius) < TOL + 1e-6), (ln, d.min(), d.max())
        assert emb.kinematic_tree.collision_meshes[ln][0].extents.max() == pytest.approx(
            2 * radius, abs=2 * TOL
        )
    # the surface stays visual either way; the gap note only where the simulator uses the other geometry
    assert emb.manifest.surface == "visual"
    noted = [n for n in emb.manifest.notes if "collision geometry differs" in n]
    assert bool(noted) == (collides != "visual")


def test_a_bad_collides_value_names_the_file_and_the_field(urdf, tmp_path, fresh_registry):
    from intermash_hands.cli import add_hand
    from intermash_hands.manifest import load_manifest

    mp, _ = add_hand(urdf, "spheres_bad_c", out=tmp_path / "hands", collides="visual")
    mp.write_text(mp.read_text().replace("collides: visual", "collides: boxes"))
    with pytest.raises(HandAssetError) as e:
        load_manifest(mp)
    assert str(mp) in str(e.value) and "collides 'boxes'" in str(e.value) and "visual" in str(e.value)
