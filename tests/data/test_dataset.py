"""Versioned datasets: pack synthesis runs, verify checksums, describe them; and the shipped dataset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from intermash_core import load_grasps


@pytest.fixture(scope="module")
def packed(tmp_path_factory):
    from intermash_synth.job import SynthJobConfig, run_synthesis
    from intermash_synth.pack import pack_dataset
    from intermash_synth.synthesis import SynthesisConfig

    root = tmp_path_factory.mktemp("ds")
    runs = []
    for hand in ("barrett", "allegro"):
        cfg = SynthJobConfig(
            hand=hand, per_object=3, max_objects=2, workers=0, batch_objects=2, recheck=False,
            synthesis=SynthesisConfig(iterations=200),
        )  # fmt: skip
        run_synthesis(cfg, root / "runs" / hand)
        runs.append(root / "runs" / hand)
    pack_dataset(runs, root / "toy-v1", "toy-v1")
    return root / "toy-v1", runs


@pytest.mark.sapien
def test_pack_counts_checksums_and_candidates(packed):
    from intermash_core.dataset import open_dataset

    path, runs = packed
    ds = open_dataset(path)
    assert ds.name == "toy-v1" and ds.hands == ["allegro", "barrett"]
    for hand, run in zip(("barrett", "allegro"), runs):
        e = ds.manifest["hands"][hand]
        cands = ds.load(hand, "candidates")
        acc = ds.load(hand)
        summary = json.loads((run / "summary.json").read_text())
        assert e["candidates"] == len(cands) == summary["candidates"] == 6
        assert e["accepted"] == len(acc) == int(cands.extras["success"].sum()) == summary["accepted"]
        assert sum(e["per_object"].values()) == e["accepted"]
        # the accepted file holds exactly the candidates the simulator kept, in order
        np.testing.assert_array_equal(acc.joints, cands.joints[cands.extras["success"].astype(bool)])
        assert (path / e["config"]).read_text() == (run / "config.yaml").read_text()
    for rel, f in ds.manifest["files"].items():
        assert (path / rel).stat().st_size == f["bytes"]


@pytest.mark.sapien
def test_a_changed_file_is_an_error_naming_it(packed, tmp_path):
    import shutil

    from intermash_core.dataset import open_dataset
    from intermash_core.errors import DataFormatError

    path, _ = packed
    copy = tmp_path / "copy"
    shutil.copytree(path, copy)
    target = copy / "barrett" / "grasps.grasps.safetensors"
    data = bytearray(target.read_bytes())
    data[-1] ^= 0xFF  # one flipped byte, same size
    target.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match="barrett/grasps.grasps.safetensors: checksum mismatch"):
        open_dataset(copy)
    target.unlink()
    with pytest.raises(DataFormatError, match="missing"):
        open_dataset(copy)


@pytest.mark.sapien
def test_data_info_describes_a_dataset(packed, capsys):
    from intermash_core.cli import main

    path, _ = packed
    assert main(["data", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "toy-v1" in out and "checksums verified" in out and "barrett: " in out and "allegro: " in out
    assert main(["data", "info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["hands"]["barrett"]["candidates"] == 6


def test_the_shipped_dataset_is_complete_and_verified():
    """data/intermash-synth-v1: at least 1000 accepted grasps for allegro, barrett and shadow, 500 for human,
    spread over all 55 train objects, checksums verified, under 25 MB."""
    from intermash_core.dataset import default_dataset, open_dataset

    path = default_dataset()
    if not (path / "manifest.json").is_file():
        pytest.skip(f"{path} is not built yet (make data)")
    ds = open_dataset(path)
    need = {"allegro": 1000, "barrett": 1000, "shadow": 1000, "human": 500}
    assert sorted(ds.manifest["hands"]) == sorted(need)
    for hand, n in need.items():
        e = ds.manifest["hands"][hand]
        assert e["accepted"] >= n, (hand, e["accepted"])
        assert e["objects"] == 55 and e["objects_with_grasps"] >= 50, (hand, e["objects_with_grasps"])
        assert len(load_grasps(ds.grasp_file(hand))) == e["accepted"]
    assert ds.info()["bytes"] < 25e6


#: grasps of intermash-synth-v1 outside their hand's joint limits by more than 1e-6 rad (measured 2026-12-20,
#: issue 28): it was synthesized with soft limits only (E_joints), so joints drifted out (barrett: only the
#: spread pair bh_j11/bh_j21, below its lower limit 0 by up to 0.28 rad; the limits equal D(R,O)'s model.urdf,
#: so it is the data, not a mimic convention). The simulator clamps such joints: the accepted grasp is not the
#: stored one. Synthesis projects every step into the limits now; a dataset version after 1 must have none.
V1_OUTSIDE_LIMITS = {"allegro": 593, "barrett": 994, "shadow": 447, "human": 246}


def test_the_shipped_dataset_joints_are_within_the_hands_limits():
    from intermash_core.dataset import default_dataset, open_dataset

    path = default_dataset()
    if not (path / "manifest.json").is_file():
        pytest.skip(f"{path} is not built yet (make data)")
    ds = open_dataset(path)
    v = ds.limit_violations(tol=1e-6)
    outside = {h: r["outside"] for h, r in v.items()}
    if ds.manifest["name"] == "intermash-synth-v1" and ds.manifest["version"] == 1:
        assert outside == V1_OUTSIDE_LIMITS, v  # the known state of v1, exactly (no new kind of violation)
        assert set(v["barrett"]["joints"]) == {"bh_j11_joint", "bh_j21_joint"}
        assert max(r["max_rad"] for r in v.values()) < 0.4
    else:
        assert not any(outside.values()), f"grasps outside their hand's joint limits: {v}"


@pytest.mark.sapien
def test_data_pack_cli_packs_with_a_version(packed, tmp_path):
    """`intermash data pack --version N` packs (its option must not be taken for the top-level --version)."""
    from intermash_core.cli import main
    from intermash_core.dataset import open_dataset

    _, runs = packed
    out = tmp_path / "toy-v2"
    assert (
        main(["data", "pack", *map(str, runs), "--name", "toy-v2", "--version", "2", "--out", str(out)]) == 0
    )
    ds = open_dataset(out)
    assert ds.manifest["version"] == 2 and ds.hands == ["allegro", "barrett"]


def _committed_datasets() -> list[Path]:
    root = Path(__file__).resolve().parents[2] / "data"
    return sorted(p.parent for p in [*root.glob("*/manifest.json"), *root.glob("*/*/manifest.json")])


@pytest.mark.parametrize("folder", _committed_datasets(), ids=lambda p: p.name)
def test_every_committed_dataset_after_v1_is_within_its_hands_limits(folder):
    """Every dataset under data/ (intermash-synth-v2, the adapt datasets) verifies, and, v1 apart, every grasp of
    a registered hand lies within that hand's limits (the limits read from the hand, the check done here)."""
    from intermash_core import create
    from intermash_core.dataset import open_dataset
    from intermash_core.registry import get_registry

    ds = open_dataset(folder)  # checksums
    if ds.manifest["name"] == "intermash-synth-v1":
        pytest.skip(
            "v1's violations are pinned by test_the_shipped_dataset_joints_are_within_the_hands_limits"
        )
    known = set(get_registry().names("hands"))
    checked = 0
    for hand in ds.hands:
        if hand not in known:  # a user's hand of this machine (data/adapt): not registered here
            continue
        h = create("hands", hand, {"dtype": "float64"})
        g = ds.load(hand)
        col = [list(h.joint_names).index(n) for n in g.joint_names]
        lo, hi = h.lower.numpy()[col], h.upper.numpy()[col]
        over = np.maximum(lo - g.joints, g.joints - hi).max() if len(g) else 0.0
        assert over <= 1e-6, f"{folder}/{hand}: a joint lies {over:.4f} rad outside its limit"
        checked += 1
    if not checked:
        pytest.skip(f"{folder}: none of its hands {ds.hands} is registered here")
