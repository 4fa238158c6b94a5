"""``scripts/author_builtin_hands.py`` still produces ``hands/``.

The URDFs come back byte for byte. Meshes and manifests come back up to the CPU's floating point: on another
CPU the capsules' sphere points differ in the last bit (most likely numpy's SIMD ``sin``/``cos``; not traced), qhull
then triangulates the coplanar facets of a capsule differently, and the surface samples behind the contact
candidates and collision spheres follow the triangles. So meshes are compared as solids (volume, area, bounds),
manifests field by field with a float tolerance, and the triangulation-dependent fields as what they must be:
candidates on the link's surface, spheres close to the shipped ones.
"""

from __future__ import annotations

import importlib.util
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh
import yaml

from intermash_hands.registry import builtin_hands_dir

from .tree_close import assert_tree_close

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "author_builtin_hands.py"

#: manifest fields that follow the surface samples (and so the triangulation), checked apart
SAMPLED_FIELDS = ("contact_candidates", "collision_proxies")


def _script():
    sys.path.insert(
        0, str(SCRIPT.parent)
    )  # as `python scripts/author_builtin_hands.py` has it (hand_authoring/)
    spec = importlib.util.spec_from_file_location("author_builtin_hands", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def _assert_same_solid(ours: Path, shipped: Path) -> None:
    a, b = (trimesh.load(p, process=False, force="mesh") for p in (ours, shipped))
    assert a.is_watertight and a.is_convex, ours
    np.testing.assert_allclose(a.bounds, b.bounds, atol=1e-7, err_msg=str(ours))
    np.testing.assert_allclose(a.area, b.area, rtol=1e-6, err_msg=str(ours))
    np.testing.assert_allclose(a.volume, b.volume, rtol=1e-6, err_msg=str(ours))


def _assert_sampled_fields(ours: dict, shipped: dict, folder: Path) -> None:
    cand, ref = ours["contact_candidates"], shipped["contact_candidates"]
    assert {k: len(v) for k, v in cand.items()} == {k: len(v) for k, v in ref.items()}
    urdf = ET.parse(folder / shipped["model"]).getroot()
    for link, pts in cand.items():  # on the link's surface (the shipped meshes) to the file's 6 decimals
        (el,) = [e for e in urdf.iter("link") if e.get("name") == link]
        files = [m.get("filename") for m in el.iter("mesh") if m.get("filename")]
        assert files and not any(c.find("origin") is not None for c in el.iter("collision")), link
        surf = trimesh.util.concatenate(
            [trimesh.load(folder / f, process=False, force="mesh") for f in set(files)]
        )
        _, dist, _ = trimesh.proximity.closest_point(surf, np.asarray(pts, float))
        assert dist.max() < 2e-6, f"contact candidates of {link} off its surface by {dist.max():.2e} m"
    pa, pb = ours["collision_proxies"], shipped["collision_proxies"]
    assert [p["link"] for p in pa] == [p["link"] for p in pb]
    for p, q in zip(pa, pb):  # the spheres move with the samples, by well under a millimetre
        assert (
            np.abs(np.subtract(p["xyz"], q["xyz"])).max() < 1e-3 and abs(p["radius"] - q["radius"]) < 1e-3
        ), p


def test_authoring_script_reproduces_the_builtin_hands(tmp_path, capsys):
    assert _script().main(["--out", str(tmp_path)]) == 0
    shipped_root = builtin_hands_dir()
    ours = _files(tmp_path)
    shipped = [k for k in _files(shipped_root) if "/" in k and not k.startswith("__")]  # hand folders only
    assert ours == shipped
    for rel in ours:
        a, b = tmp_path / rel, shipped_root / rel
        if rel.endswith(".obj"):
            _assert_same_solid(a, b)
        elif rel.endswith("hand.yaml"):
            ya, yb = yaml.safe_load(a.read_text()), yaml.safe_load(b.read_text())
            assert_tree_close({k: v for k, v in ya.items() if k not in SAMPLED_FIELDS},
                              {k: v for k, v in yb.items() if k not in SAMPLED_FIELDS}, rel)  # fmt: skip
            assert [k in ya for k in SAMPLED_FIELDS] == [k in yb for k in SAMPLED_FIELDS], rel
            if "contact_candidates" in yb:  # (a mirrored hand's manifest derives them when it loads)
                _assert_sampled_fields(ya, yb, b.parent)
        else:
            assert a.read_bytes() == b.read_bytes(), f"{rel} differs from hands/"
