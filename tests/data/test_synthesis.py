"""Grasp synthesis: energies, determinism, the resumable job with SAPIEN filtering."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from intermash_core import create


def _synth(hand="allegro", iters=150, B=6, seed=0):
    from intermash_core.geometry.sdf_grid import build_sdf_grid
    from intermash_data.synthesis import GraspSynthesizer, SynthesisConfig

    o = create("object_sets", "primitives")["cylinder_01"]
    hull = o.to_trimesh().convex_hull
    rng = np.random.default_rng(0)
    face = rng.choice(len(hull.faces), 500, p=hull.area_faces / hull.area_faces.sum())
    pts = hull.triangles[face].mean(1)
    syn = GraspSynthesizer(create("hands", hand, {"dtype": "float32"}), SynthesisConfig(iterations=iters))
    return syn.optimize(
        build_sdf_grid(o.vertices, o.faces),
        pts,
        hull.face_normals[face],
        B,
        torch.Generator().manual_seed(seed),
    )


def test_optimisation_lowers_the_energy_and_is_deterministic():
    short = _synth(iters=5)
    long = _synth(iters=150)
    again = _synth(iters=150)
    assert np.median(long.energy["E"]) < np.median(short.energy["E"])
    np.testing.assert_array_equal(long.joints, again.joints)
    for k in ("E_fc", "E_dis", "E_pen", "E_spen", "E_joints"):
        assert np.isfinite(long.energy[k]).all()
    assert long.energy["E_joints"].max() < 0.05


@pytest.mark.sapien
def test_synth_job_filters_and_resumes(tmp_path):
    from intermash_data.synth_job import SynthJobConfig, run_synthesis
    from intermash_data.synthesis import SynthesisConfig

    cfg = SynthJobConfig(
        hand="barrett", per_object=6, max_objects=2, workers=0, synthesis=SynthesisConfig(iterations=200)
    )
    s = run_synthesis(cfg, tmp_path)
    assert s["candidates"] == 12 and 0 <= s["accepted"] <= 12
    assert s["success_after"] == 1.0 or s["accepted"] == 0
    assert (tmp_path / "summary.json").is_file() and (tmp_path / "config.yaml").is_file()
    raw = sorted((tmp_path / "raw").glob("*.grasps.safetensors"))
    assert len(raw) == 2
    mtimes = [p.stat().st_mtime_ns for p in raw]
    again = run_synthesis(cfg, tmp_path)  # resume: nothing is optimised again
    assert [p.stat().st_mtime_ns for p in raw] == mtimes and again["accepted"] == s["accepted"]
    assert json.loads((tmp_path / "summary.json").read_text())["candidates"] == 12
