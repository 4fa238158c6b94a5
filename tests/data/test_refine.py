"""``intermash data refine``: given grasps optimised further with the synthesis energy, per object, in file order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from intermash_core import create, load_grasps, save_grasps

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"


@pytest.fixture(scope="module")
def pushed_in():
    """Shipped barrett grasps (3 objects x 3 grasps, the objects interleaved in the file) with the hand pushed
    15 mm along its palm normal into the object: they penetrate."""
    from intermash_core import create

    src = DATASET / "barrett" / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {src}")
    g = load_grasps(src)
    objs = sorted(set(g.object_ids))[:3]
    per = [np.flatnonzero(np.asarray(g.object_ids) == o)[:3] for o in objs]
    idx = np.stack(per, axis=1).reshape(-1)  # interleaved: o0, o1, o2, o0, ...
    g = g.select(idx)
    hand = create("hands", "barrett", {"dtype": "float64"})
    n = hand.palm_normal.numpy()  # base frame
    root = g.root_pose.copy()
    root[:, :3, 3] += 0.015 * np.einsum("bij,j->bi", root[:, :3, :3], n)
    return g.__class__(g.hand, g.joint_names, g.object_ids, g.object_scales, root, g.joints, {}, g.meta)


def _refine(g, **kw):
    from intermash_core.interfaces import resolve_object_set
    from intermash_synth.refine import RefineConfig, refine_grasps
    from intermash_synth.synthesis import SynthesisConfig

    syn = SynthesisConfig(hand_points=512)  # a quarter of the default penetration samples: a faster test
    return refine_grasps(g, resolve_object_set(None, g.meta), RefineConfig(synthesis=syn, **kw))


def test_refinement_lowers_the_energy_and_the_penetration(pushed_in):
    start = _refine(pushed_in, iterations=0)  # no steps: the energy of the given poses
    np.testing.assert_allclose(start.root_pose, pushed_in.root_pose, atol=1e-5)  # float32 round trip
    # the given joints, projected into the hand's limits (synthesis keeps every step inside them since 9519a0b;
    # the shipped v1 barrett grasps have their spread pair below 0), computed here from the limits by name
    hand = create("hands", "barrett", {"dtype": "float64"})
    col = [list(hand.joint_names).index(n) for n in pushed_in.joint_names]
    lo, hi = hand.lower.numpy()[col], hand.upper.numpy()[col]
    np.testing.assert_allclose(
        start.joints, np.clip(pushed_in.joints, lo, hi), atol=1e-6
    )  # float32 round trip
    assert np.median(start.extras["E_pen"]) > 0.003, "the pushed-in grasps penetrate"
    ref = _refine(pushed_in, iterations=60)
    assert ref.object_ids == pushed_in.object_ids and ref.hand == pushed_in.hand
    assert np.median(ref.extras["E"]) < 0.5 * np.median(start.extras["E"])
    assert np.median(ref.extras["E_pen"]) < 0.25 * np.median(start.extras["E_pen"])
    assert ref.meta["refine"]["iterations"] == 60 and ref.meta["objects"] == pushed_in.meta["objects"]


def test_refinement_is_deterministic_and_per_object(pushed_in):
    a = _refine(pushed_in, iterations=20)
    b = _refine(pushed_in, iterations=20, batch_objects=1)  # each object alone
    np.testing.assert_array_equal(a.root_pose, _refine(pushed_in, iterations=20).root_pose)
    np.testing.assert_allclose(a.root_pose, b.root_pose, atol=1e-5)
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-5)
    c = _refine(pushed_in, iterations=20, seed=1)
    assert not np.allclose(a.root_pose, c.root_pose, atol=1e-4)


def test_refine_cli_writes_the_file_and_checks_its_options(pushed_in, tmp_path, capsys):
    from intermash_core.cli import main

    f = save_grasps(tmp_path / "in.grasps.safetensors", pushed_in)
    out = tmp_path / "out.grasps.safetensors"
    assert main(["data", "refine", str(f), "iterations=5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert json.loads(printed[printed.index("{") :])["grasps"] == len(pushed_in)
    g = load_grasps(out)
    assert len(g) == len(pushed_in) and g.meta["refine"]["iterations"] == 5
    code = main(["data", "refine", str(f), "iterations=-1", "--out", str(tmp_path / "x.grasps.safetensors")])
    assert code in (1, 2) and "iterations must be >= 0, got -1" in capsys.readouterr().err
    assert not (tmp_path / "x.grasps.safetensors").exists()


def test_refine_reuses_the_batches_of_its_work_folder_and_refuses_another_request(pushed_in, tmp_path):
    """A work folder's finished batches are taken as they are (a batch changed on disk shows up in the result,
    so it was not refined again), and a folder of other options is refused naming the option."""
    from intermash_core.errors import UsageError
    from intermash_core.interfaces import resolve_object_set
    from intermash_synth.refine import RefineConfig, refine_grasps
    from intermash_synth.synthesis import SynthesisConfig

    objects = resolve_object_set(None, pushed_in.meta)

    def cfg(**kw):
        return RefineConfig(synthesis=SynthesisConfig(hand_points=512), batch_objects=1, **kw)

    work = tmp_path / "work"
    a = refine_grasps(pushed_in, objects, cfg(iterations=10), work_dir=work)
    batches = sorted(work.glob("batch_*.npz"))
    assert len(batches) == 3  # one per object
    with np.load(batches[1]) as z:
        kept = {k: z[k] for k in z.files}
    kept["root"] = kept["root"].copy()
    kept["root"][:, 0, 3] += 0.5  # a planted change: visible only if the batch is reused
    np.savez(batches[1], **kept)
    b = refine_grasps(pushed_in, objects, cfg(iterations=10), work_dir=work)
    moved = kept["idx"]
    np.testing.assert_allclose(b.root_pose[moved, 0, 3], a.root_pose[moved, 0, 3] + 0.5, atol=1e-12)
    others = np.setdiff1d(np.arange(len(a)), moved)
    np.testing.assert_array_equal(b.root_pose[others], a.root_pose[others])
    with pytest.raises(UsageError, match=r"\['iterations'\]"):
        refine_grasps(pushed_in, objects, cfg(iterations=11), work_dir=work)
