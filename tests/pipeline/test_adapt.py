"""``intermash adapt``: a hand added from a URDF inside the test goes through a round end to end; bad inputs are
refused before any work and lose nothing."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from intermash_core.dataset import default_dataset

TINY = [
    "candidates=3",
    "train_objects=3",
    "refine_iterations=10",
    "finetune_steps=2",
    "batch_size=8",
    "test_samples=2",
    "test_objects=1",
    "workers=0",
]


def _checkpoint() -> Path:
    from intermash_pipeline.quickstart import default_checkpoint

    ck = default_checkpoint()
    if not ck.is_file():
        pytest.skip(f"the shipped checkpoint {ck} is not built")
    return ck


def _hand_without_collisions(tmp: Path, name: str) -> str:
    """The built-in Allegro's URDF with every <collision> removed, added with ``hand add`` as ``name``."""
    from intermash_core import create
    from intermash_core.plugins import reset_plugin_manager
    from intermash_hands.cli import add_hand

    src = Path(create("hands", "allegro").require("manifest", "the adapt test").model_path)
    tree = ET.parse(src)
    for link in tree.getroot().iter("link"):
        for c in link.findall("collision"):
            link.remove(c)
    for mesh in tree.getroot().iter("mesh"):
        fn = mesh.get("filename")
        if fn and not fn.startswith(("/", "package://")):
            mesh.set("filename", str((src.parent / fn).resolve()))
    assert not list(tree.getroot().iter("collision"))
    urdf = tmp / f"{name}.urdf"
    tree.write(urdf)
    add_hand(urdf, name, force=True)
    reset_plugin_manager()
    return name


def _config(overrides):
    from intermash_core.config import load_config
    from intermash_pipeline.adapt import AdaptConfig

    return load_config(AdaptConfig, [], overrides)[0]


@pytest.mark.slow  # about 2 minutes on an idle 2-core machine (`pytest -m slow`)
@pytest.mark.sapien
def test_a_round_on_a_hand_added_from_a_collisionless_urdf_runs_end_to_end_and_resumes(
    tmp_path, fresh_registry
):
    from intermash_core import load_grasps
    from intermash_core.dataset import open_dataset
    from intermash_core.files import read_jsonl
    from intermash_pipeline.adapt import run_adapt

    ck = _checkpoint()
    hand = _hand_without_collisions(tmp_path, "t_allegro_nocoll")
    out = tmp_path / "adapt"
    base = [f"hand={hand}", f"ckpt={ck}", f"out={out}", "replay=0", *TINY]
    messages = []
    rep = run_adapt(_config([*base, "rounds=1"]), progress=messages.append)
    assert rep["hand"] == hand and rep["stopped"] == "rounds" and len(rep["rounds"]) == 1
    r0 = rep["rounds"][0]
    assert set(r0) >= {"round", "success_rate", "penetration_mm_mean", "accepted", "candidates", "seconds"}
    assert any("[round 0] refine" in m for m in messages) and any("[round 0] finetune" in m for m in messages)
    rd = out / "rounds" / "r00"
    # the filter's verdicts are the simulator's rows; accepted = the successes among the refined candidates
    rows = {r["index"]: r for r in read_jsonl(rd / "filter" / "results.jsonl")}  # noqa: C416
    assert r0["candidates"] == len(rows) == 9  # 3 train objects x 3
    ok = [i for i in sorted(rows) if rows[i]["success"]]
    assert r0["passed"] == len(ok)
    # the robust filter is on by default (2 copies, copy-major rows): accepted = the passed candidates whose
    # copies all pass too
    rob = {r["index"]: r for r in read_jsonl(rd / "robust" / "results.jsonl")}  # noqa: C416
    assert len(rob) == 2 * len(ok)
    kept = [i for j, i in enumerate(ok) if all(rob[c * len(ok) + j]["success"] for c in range(2))]
    assert r0["accepted"] == len(kept)
    assert r0["accepted"] >= 1, "the seed gives accepted grasps, so fine-tuning runs"
    # the raw figure is the measurement's own evaluation (the test objects, no refinement)
    measure = list(read_jsonl(rd / "measure" / "test.eval_dro" / "results.jsonl"))
    assert len(measure) == 2 and r0["success_rate"] == np.mean([bool(r["success"]) for r in measure])
    assert json.loads((out / "report.json").read_text())["rounds"][0] == r0
    assert "| 0 |" in (out / "report.md").read_text()
    # the dataset verifies (checksums) and holds exactly the accepted grasps
    ds = open_dataset(out / "dataset")
    assert ds.hands == [hand]
    acc = ds.load(hand)
    refined = load_grasps(rd / "refined.grasps.safetensors")
    np.testing.assert_array_equal(acc.joints, refined.joints[kept])
    assert ds.manifest["hands"][hand]["accepted"] == len(kept)
    assert len(ds.load(hand, "candidates")) == 9
    # the adapted checkpoint knows the hand and holds its accepted grasps for retrieval
    import torch

    obj = torch.load(out / "model.ckpt", map_location="cpu", weights_only=True)
    assert hand in obj["hands"]
    assert len(obj["retrieval"]["hands"][hand]["codes"]) == len(kept)
    base_bank = torch.load(ck, map_location="cpu", weights_only=True)["retrieval"]["hands"]
    for h, b in base_bank.items():  # the checkpoint's own hands keep their whole bank
        assert torch.equal(obj["retrieval"]["hands"][h]["codes"], b["codes"])
    # a rerun with more rounds continues: round 0 is not redone
    stamp = (rd / "round.json").stat().st_mtime_ns
    rep2 = run_adapt(_config([*base, "rounds=2"]), progress=messages.append)
    assert [r["round"] for r in rep2["rounds"]] == [0, 1]
    assert rep2["rounds"][0] == r0 and (rd / "round.json").stat().st_mtime_ns == stamp
    assert rep2["rounds"][1]["init"] == "retrieval"  # round 1 samples from the adapted model's bank
    assert open_dataset(out / "dataset").manifest["hands"][hand]["candidates"] == 18


def test_bad_inputs_are_refused_before_any_work(tmp_path):
    from intermash_core.errors import ConfigError, DataFormatError, UnknownComponentError, UsageError
    from intermash_pipeline.adapt import run_adapt

    ck = _checkpoint()
    out = tmp_path / "a"
    base = [f"ckpt={ck}", f"out={out}", *TINY]
    with pytest.raises(UnknownComponentError, match="allegro_left"):
        run_adapt(_config(["hand=no_such_hand", *base]))
    with pytest.raises(ConfigError, match="minutes must be > 0"):
        run_adapt(_config(["hand=allegro_left", *base, "minutes=0"]))
    foreign = tmp_path / "vae.ckpt"
    foreign.write_bytes(b"not a checkpoint")
    with pytest.raises(DataFormatError, match="vae.ckpt"):
        run_adapt(_config(["hand=allegro_left", *base, f"ckpt={foreign}"]))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    import trimesh

    trimesh.creation.box((0.05, 0.05, 0.05)).export(meshes / "box.obj")
    with pytest.raises(UsageError, match="0 test objects|train and .* test objects"):
        run_adapt(_config(["hand=allegro_left", *base, f"objects={meshes}"]))
    assert not out.exists()  # nothing was written by any of them


def test_a_folder_of_another_run_is_refused_naming_the_settings(tmp_path):
    from intermash_core.errors import UsageError
    from intermash_pipeline.adapt import _check_identity

    ck = _checkpoint()
    out = tmp_path / "a"
    out.mkdir()
    a = _config(["hand=allegro_left", f"ckpt={ck}", f"out={out}", *TINY])
    _check_identity(a, out)
    before = (out / "adapt.json").read_text()
    _check_identity(_config(["hand=allegro_left", f"ckpt={ck}", f"out={out}", *TINY, "minutes=5"]), out)
    with pytest.raises(UsageError, match="candidates"):
        _check_identity(
            _config(["hand=allegro_left", f"ckpt={ck}", f"out={out}", *TINY, "candidates=4"]), out
        )
    assert json.loads((out / "adapt.json").read_text())["identity"] == json.loads(before)["identity"]


def test_a_urdf_without_any_geometry_gets_an_error_naming_what_to_add(tmp_path, fresh_registry):
    """A URDF without collision geometry adapts (its visuals collide; the test above); one with no geometry at
    all is refused when it is added, and the message names what to add."""
    from intermash_core import create
    from intermash_core.errors import IntermashError
    from intermash_hands.cli import add_hand

    src = Path(create("hands", "allegro").require("manifest", "the adapt test").model_path)
    tree = ET.parse(src)
    for link in tree.getroot().iter("link"):
        for c in link.findall("collision") + link.findall("visual"):
            link.remove(c)
    urdf = tmp_path / "bare.urdf"
    tree.write(urdf)
    with pytest.raises(IntermashError, match="visual or collision geometry"):
        add_hand(urdf, "t_bare", force=True)


def test_replay_needs_the_checkpoints_hands_in_the_replay_dataset(tmp_path):
    from intermash_core.errors import UsageError
    from intermash_pipeline.adapt import _plan, _replay

    ck = _checkpoint()
    if not (default_dataset() / "manifest.json").is_file():
        pytest.skip("the shipped dataset is not built")
    plan = _plan(_config(["hand=allegro_left", f"ckpt={ck}", f"out={tmp_path / 'a'}", *TINY]))
    plan.own_hands = [*plan.own_hands, "no_such_hand"]
    with pytest.raises(UsageError, match="replay=0"):
        _replay(_config(["hand=allegro_left", f"ckpt={ck}", "replay=2"]), plan, lambda m: None)


@pytest.mark.slow  # 12-20 simulations and an `intermash eval` start-up: 30-80 s (`pytest -m slow`)
@pytest.mark.sapien
def test_the_robust_filter_keeps_a_candidate_only_when_every_perturbed_copy_passes(tmp_path):
    """``robust_copies``: the copies are simulated by ``intermash eval`` (copy-major rows); a candidate survives
    when all its copies pass, and the round's dataset accepts only the survivors. With zero perturbation the
    copies are the candidates themselves, so the survivors are exactly the candidates that pass the filter."""
    from intermash_core import load_grasps, save_grasps
    from intermash_core.cli import run_command
    from intermash_core.dataset import open_dataset
    from intermash_core.files import read_jsonl
    from intermash_pipeline.adapt import (
        _accepted_dataset,
        _identity,
        _Plan,
        _robust_filter,
        _robust_survivors,
    )

    g = open_dataset(default_dataset()).load("allegro")
    g = g.select(g.spread_over_objects(4))
    rd = tmp_path / "rounds" / "r00"
    rd.mkdir(parents=True)
    refined = rd / "refined.grasps.safetensors"
    save_grasps(refined, g)
    run_command(["eval", str(refined), "--protocol", "dro", "--out", str(rd / "filter"), "--workers", "0"])
    filt = {r["index"]: bool(r["success"]) for r in read_jsonl(rd / "filter" / "results.jsonl")}
    ok = [i for i in range(4) if filt[i]]
    assert len(ok) >= 3  # dataset grasps: they pass
    plan = _Plan(tmp_path, "allegro", [], [], "intermash", [], "", [], [], [])
    base = ["hand=allegro", "ckpt=x", "workers=0", "robust_copies=2"]
    still = _config([*base, "robust_root_mm=0", "robust_root_deg=0", "robust_joint_rad=0"])
    _robust_filter(still, plan, refined, ok, 0, tmp_path / "still")
    assert len(list(read_jsonl(tmp_path / "still" / "robust" / "results.jsonl"))) == 2 * len(ok)
    assert _robust_survivors(ok, 2, tmp_path / "still" / "robust") == ok
    # a real perturbation: the copies are the seeded perturbed grasps, and a candidate survives iff both passed
    moved = _config([*base, "robust_root_mm=3", "robust_root_deg=2", "robust_joint_rad=0.05"])
    _robust_filter(moved, plan, refined, ok, 0, rd)
    copies = load_grasps(rd / "robust.grasps.safetensors")
    assert list(copies.extras["perturbed_from"]) == list(range(len(ok))) * 2
    assert np.abs(copies.joints - np.concatenate([g.joints[ok]] * 2)).max() > 0.01
    cop = {r["index"]: bool(r["success"]) for r in read_jsonl(rd / "robust" / "results.jsonl")}
    n = len(ok)
    survivors = [i for j, i in enumerate(ok) if cop[j] and cop[n + j]]
    assert _robust_survivors(ok, 2, rd / "robust") == survivors
    assert (
        0 < len(survivors) < len(ok)
    )  # at this seed and scale some copies fail: both branches are exercised
    # the round's dataset counts as accepted the candidates that passed the filter and the robust copies
    assert _accepted_dataset(moved, plan, [0])["accepted"] == len(survivors)
    flags = open_dataset(tmp_path / "dataset").load("allegro", "candidates").extras
    assert list(np.flatnonzero(flags["success"])) == survivors
    assert [i for i in range(4) if flags["passed_filter"][i]] == ok
    # off, the identity has no robust_* keys (runs made before the filter existed resume unchanged)
    off = _config(["hand=allegro", f"ckpt={refined}", "robust_copies=0"])
    assert not any(k.startswith("robust_") for k in _identity(off))
    assert _identity(_config(["hand=allegro", f"ckpt={refined}", "robust_copies=2"]))["robust_copies"] == 2


def test_the_robust_filter_is_the_default_and_a_folder_made_without_it_resumes_only_with_it_off(tmp_path):
    """Folders made before the filter became the default hold no ``robust_*`` identity keys: a default rerun is
    refused, naming ``robust_copies``, and ``robust_copies=0`` resumes them."""
    from intermash_core.errors import UsageError
    from intermash_pipeline.adapt import AdaptConfig, _check_identity

    assert AdaptConfig().robust_copies == 2
    ck = _checkpoint()
    out = tmp_path / "old"
    out.mkdir()
    off = _config(["hand=allegro_left", f"ckpt={ck}", f"out={out}", *TINY, "robust_copies=0"])
    _check_identity(off, out)
    ident = json.loads((out / "adapt.json").read_text())["identity"]
    assert not [k for k in ident if k.startswith("robust_")]
    with pytest.raises(UsageError, match="robust_copies"):
        _check_identity(_config(["hand=allegro_left", f"ckpt={ck}", f"out={out}", *TINY]), out)
    _check_identity(off, out)  # resumes
