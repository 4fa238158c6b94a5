"""Grasp synthesis: energies, determinism, batching over objects, the resumable job with simulation filtering,
and its scale-out over processes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from intermash_core import create, load_grasps


def _synth(ids=("cylinder_01",), iters=150, M=6, seed=0, hand="allegro", **cfg):
    from intermash_core.geometry.sdf_grid import SdfStack, build_sdf_grid
    from intermash_synth.job import _hull_samples, _object_generator
    from intermash_synth.synthesis import GraspSynthesizer, SynthesisConfig

    objs = create("object_sets", "primitives")
    order = objs.ids("train")
    grids = [build_sdf_grid(objs[o].vertices, objs[o].faces) for o in ids]
    hulls = [_hull_samples(objs[o], seed, order.index(o)) for o in ids]
    syn = GraspSynthesizer(
        create("hands", hand, {"dtype": "float32"}), SynthesisConfig(iterations=iters, **cfg)
    )
    return syn.optimize(
        SdfStack.stack(grids),
        [h[0] for h in hulls],
        [h[1] for h in hulls],
        M,
        [_object_generator(seed, order.index(o)) for o in ids],
    )


def test_optimisation_lowers_the_energy_and_is_deterministic():
    short = _synth(iters=5)
    long = _synth(iters=300)
    # the annealed optimiser halves the median energy in 300 steps (measured: 26.2 -> 11.6 for allegro)
    assert np.median(long.energy["E"]) < 0.5 * np.median(short.energy["E"])
    a, b = _synth(iters=30), _synth(iters=30)
    np.testing.assert_array_equal(a.joints, b.joints)
    np.testing.assert_array_equal(a.root_pose, b.root_pose)
    assert long.energy["E_joints"].max() < 0.05
    # the returned energy terms are the energy of the returned poses (not of an earlier iterate)
    total = (
        long.energy["E_fc"]
        + 100 * long.energy["E_dis"]
        + 100 * long.energy["E_pen"]
        + 10 * long.energy["E_spen"]
        + long.energy["E_joints"]
    )
    np.testing.assert_allclose(total, long.energy["E"], rtol=1e-5)


def test_an_objects_grasps_do_not_depend_on_its_batch_mates():
    """Each object has its own generator and RMSProp statistics: optimising it alone or beside another object
    gives the same grasps."""
    alone = _synth(ids=("box_00",), iters=40, M=4)
    together = _synth(ids=("cylinder_01", "box_00"), iters=40, M=4)
    np.testing.assert_allclose(together.joints[4:], alone.joints, atol=1e-5)
    np.testing.assert_allclose(together.root_pose[4:], alone.root_pose, atol=1e-5)
    assert not np.allclose(together.joints[:4], alone.joints, atol=1e-3)


def test_init_joints_and_contact_links_are_checked():
    from intermash_core.errors import ConfigError

    with pytest.raises(ConfigError, match="init_joints names joints \\['nope'\\]"):
        _synth(iters=1, init_joints={"nope": 0.1})
    with pytest.raises(ConfigError, match="contact_links names \\['palm_of_nothing'\\]"):
        _synth(iters=1, contact_links=["palm_of_nothing"])


def test_init_joints_set_the_initial_pose():
    """With no iterations and no joint noise, the returned joints are the initial pose (clamped to limits)."""
    h = create("hands", "allegro", {"dtype": "float32"})
    res = _synth(iters=0, M=3, joint_noise=0.0, init_joints={"joint_13.0": 0.9})
    j = h.joint_names.index("joint_13.0")
    np.testing.assert_allclose(res.joints[:, j], 0.9, atol=1e-6)
    k = h.joint_names.index("joint_1.0")
    np.testing.assert_allclose(res.joints[:, k], float(h.template_q[k]), atol=1e-6)


def test_job_config_is_validated():
    from intermash_core.errors import ConfigError
    from intermash_synth.job import SynthJobConfig

    for field, value, match in [
        ("per_object", 0, "per_object must be >= 1"),
        ("max_objects", 0, "max_objects must be >= 1 \\(leave it out for every object\\), got 0"),
        ("workers", -3, "workers must be >= 0"),
        ("split", "validation", "SynthJobConfig.split = 'validation' is not one of 'train', 'test', 'all'"),
    ]:
        with pytest.raises(ConfigError, match=match):
            SynthJobConfig(**{field: value}).validate()


@pytest.mark.sapien
def test_synth_job_filters_and_resumes(tmp_path):
    from intermash_synth.job import SynthJobConfig, run_synthesis
    from intermash_synth.synthesis import SynthesisConfig

    cfg = SynthJobConfig(
        hand="barrett",
        per_object=6,
        max_objects=2,
        workers=0,
        batch_objects=2,
        synthesis=SynthesisConfig(iterations=200),
    )
    s = run_synthesis(cfg, tmp_path)
    raw = load_grasps(tmp_path / "raw" / "chunk_00000.grasps.safetensors")
    rows = [
        json.loads(line)
        for line in (tmp_path / "eval" / "chunk_00000" / "results.jsonl").read_text().splitlines()
    ]
    assert s["candidates"] == len(raw) == 12 and len(rows) == 12
    # accepted = exactly the candidates the simulator kept, and the merged file holds them in order
    ok = sorted(r["index"] for r in rows if r["success"])
    # 200 iterations on these two objects: the simulator keeps some candidates (measured: 3 of 12), so
    # the merged-file checks below always run
    assert ok, "no candidate passed the simulation: nothing to check the merged file against"
    assert s["accepted"] == len(ok) and 0 < s["success_before"] == len(ok) / 12
    merged = load_grasps(tmp_path / "grasps.grasps.safetensors")
    assert merged.object_ids == [raw.object_ids[i] for i in ok]
    np.testing.assert_array_equal(merged.joints, raw.joints[ok])
    np.testing.assert_array_equal(merged.root_pose, raw.root_pose[ok])
    assert s["success_after"] == 1.0  # the deterministic simulator keeps every accepted grasp
    train = create("object_sets", "primitives").ids("train")
    assert set(raw.object_ids) == {train[0], train[-1]}  # 2 objects spread over the 55-object train split
    mtime = (tmp_path / "raw" / "chunk_00000.grasps.safetensors").stat().st_mtime_ns
    again = run_synthesis(cfg, tmp_path)  # resume: nothing is optimised again
    assert (tmp_path / "raw" / "chunk_00000.grasps.safetensors").stat().st_mtime_ns == mtime
    assert again["accepted"] == s["accepted"]
    # a rerun with settings that change the results is refused, naming the field
    from intermash_core.errors import UsageError

    with pytest.raises(UsageError, match="per_object"):
        run_synthesis(SynthJobConfig(**{**cfg.__dict__, "per_object": 7}), tmp_path)


@pytest.mark.sapien
def test_bad_meshes_are_all_reported_before_any_work(tmp_path):
    import trimesh

    from intermash_core.errors import ObjectAssetError
    from intermash_synth.job import SynthJobConfig, run_synthesis

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=[0.05, 0.05, 0.05]).export(meshes / "good.stl")
    for name in ("flat", "open"):
        m = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
        m.faces = m.faces[:-4]  # not watertight, not repairable by hole filling of 4 faces? -> checked below
        (meshes / f"{name}.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")
    cfg = SynthJobConfig(hand="barrett", objects=str(meshes), split="all", per_object=2, workers=0)
    with pytest.raises(ObjectAssetError) as e:
        run_synthesis(cfg, tmp_path / "out")
    assert "2 of 3 objects" in str(e.value) and "flat" in str(e.value) and "open" in str(e.value)
    assert not (tmp_path / "out" / "raw").exists() or not any((tmp_path / "out" / "raw").iterdir())


@pytest.mark.sapien
def test_two_processes_give_the_same_merged_output_as_one(tmp_path):
    """`intermash data synth --devices 2` (Lightning Fabric, two local ranks) merges to the same files as one."""
    common = [
        "data", "synth", "--hand", "barrett", "--per-object", "4",
        "max_objects=2", "batch_objects=1", "workers=0", "threads=1", "recheck=false",
        "synthesis.iterations=120",
    ]  # fmt: skip
    from intermash_core.cli import main

    assert main([*common, "--out", str(tmp_path / "one")]) == 0  # one process: this one
    exe = [sys.executable, "-m", "intermash_core.cli"]
    two = subprocess.run(
        [*exe, *common, "--devices", "2", "--out", str(tmp_path / "two")], capture_output=True, text=True
    )
    assert two.returncode == 0, two.stderr[-2000:]
    # every candidate (raw/, before the filter) and the accepted ones: how many pass the filter at 120 iterations
    # depends on the CPU's floating point (0 to 3 of 8 seen), so the comparison does not rest on the accepted alone
    rels = ["grasps.grasps.safetensors"] + sorted(
        p.relative_to(tmp_path / "one").as_posix()
        for p in (tmp_path / "one" / "raw").glob("*.grasps.safetensors")
    )
    assert sum(len(load_grasps(tmp_path / "one" / r)) for r in rels[1:]) == 8  # 2 objects x 4 candidates
    for rel in rels:
        a, b = load_grasps(tmp_path / "one" / rel), load_grasps(tmp_path / "two" / rel)
        assert a.object_ids == b.object_ids, rel
        np.testing.assert_array_equal(a.joints, b.joints, err_msg=rel)
        np.testing.assert_array_equal(a.root_pose, b.root_pose, err_msg=rel)
    sa = json.loads((tmp_path / "one" / "summary.json").read_text())
    sb = json.loads((tmp_path / "two" / "summary.json").read_text())
    for k in ("candidates", "accepted", "success_before", "diversity", "penetration_mm_mean"):
        assert sa[k] == sb[k] or (sa[k] != sa[k] and sb[k] != sb[k]), k  # NaN (nothing accepted) equals NaN
    # each rank wrote its own chunks: rank 1 took the odd ones
    assert json.loads((tmp_path / "two" / "eval" / "timing_rank1_of_2.json").read_text())["optimize_s"] > 0


def test_synthesized_joints_stay_within_the_hands_limits():
    """Barrett's spread pair drifted below its 0 limit under the soft E_joints term alone (0.28 rad in the shipped
    dataset; 12 of 16 grasps in 300 steps here): the simulator clamps such joints, so the accepted grasp was not
    the stored one. Every step is projected into the limits now."""
    h = create("hands", "barrett", {"dtype": "float64"})
    r = _synth(ids=("cylinder_01",), iters=80, M=8, hand="barrett")
    lo, hi = h.lower.numpy(), h.upper.numpy()
    over = np.maximum(lo - r.joints, r.joints - hi)
    assert over.max() <= 1e-6, (
        f"{int((over > 1e-6).any(1).sum())} grasps out of limits, by up to {over.max():.3f}"
    )
