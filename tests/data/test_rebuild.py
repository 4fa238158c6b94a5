"""``intermash data rebuild``: a new dataset version from a dataset's accepted grasps, refined inside the joint
limits and simulated again."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from intermash_core import create, load_grasps

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"


@pytest.fixture(scope="module")
def toy_v1(tmp_path_factory):
    """A one-hand dataset ``toy-v1``: 4 shipped barrett grasps (2 objects) whose spread pair lies below its
    lower limit, as the shipped v1 barrett grasps do."""
    from intermash_core.dataset import HandGrasps, write_evaluated_dataset

    src = DATASET / "barrett" / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {src}")
    g = load_grasps(src)
    hand = create("hands", "barrett", {"dtype": "float64"})
    lo = hand.lower.numpy()
    below = np.flatnonzero(
        (g.joints < lo - 1e-3).any(1)
    )  # outside the limits (computed from the limits here)
    objs = sorted({g.object_ids[i] for i in below})[:2]
    idx = np.concatenate([[i for i in below if g.object_ids[i] == o][:2] for o in objs])
    c = g.select(idx)
    c.extras = {"success": np.ones(len(c), dtype=np.uint8), "penetration_mm": np.zeros(len(c))}
    out = tmp_path_factory.mktemp("rebuild") / "toy-v1"
    write_evaluated_dataset(
        out, "toy-v1", 1, {"barrett": HandGrasps(c, "hand: barrett\n")}, "dro", "test fixture"
    )
    return out, c


@pytest.mark.sapien
def test_rebuild_makes_a_new_version_inside_the_limits_and_resumes(toy_v1, tmp_path, capsys):
    from intermash_core.cli import main
    from intermash_core.dataset import open_dataset

    src, grasps = toy_v1
    hand = create("hands", "barrett", {"dtype": "float64"})
    assert open_dataset(src).limit_violations()["barrett"]["outside"] == len(grasps)
    out, work = tmp_path / "toy-v2", tmp_path / "work"
    args = ["data", "rebuild", str(src), "iterations=0", "workers=0", "--out", str(out), "--work", str(work)]
    assert main(args) == 0
    ds = open_dataset(out)  # verifies every checksum
    m = ds.manifest
    assert m["name"] == "toy-v2" and m["version"] == 2 and m["source"]["name"] == "toy-v1"
    assert ds.limit_violations()["barrett"]["outside"] == 0
    cand = ds.load("barrett", "candidates")
    assert len(cand) == len(grasps) and list(cand.extras["source_index"]) == list(range(len(grasps)))
    # iterations=0: the grasps are the source's, projected into the limits (the clip computed here)
    np.testing.assert_allclose(
        cand.joints, np.clip(grasps.joints, hand.lower.numpy(), hand.upper.numpy()), atol=1e-6
    )
    rows = [json.loads(x) for x in (work / "barrett" / "eval" / "results.jsonl").read_text().splitlines()]
    assert [bool(r["success"]) for r in sorted(rows, key=lambda r: r["index"])] == [
        bool(s) for s in cand.extras["success"]
    ]
    assert m["hands"]["barrett"]["accepted"] == int(cand.extras["success"].sum()) == len(ds.load("barrett"))
    assert "pass again" in capsys.readouterr().out
    # a rerun finds everything finished and writes the same dataset; another request is refused by name
    assert main(args) == 0
    assert open_dataset(out).manifest["hands"] == m["hands"]
    code = main(args[:3] + ["iterations=5"] + args[4:])
    err = capsys.readouterr().err
    assert code in (1, 2) and "['iterations']" in err and str(work) in err
    assert open_dataset(out).manifest["hands"] == m["hands"], "a refused rerun changes nothing"


def test_rebuild_refuses_bad_requests_before_any_work(toy_v1, tmp_path, capsys):
    from intermash_core.cli import main

    src, _ = toy_v1
    out = tmp_path / "x"
    for extra, msg in [
        (["hands=[allegro]"], "hands ['allegro'] are not in"),
        (["iterations=-1"], "iterations must be >= 0"),
        (["workers=-2"], "workers must be >= 0"),
    ]:
        code = main(["data", "rebuild", str(src), *extra, "--out", str(out)])
        assert code in (1, 2) and msg in capsys.readouterr().err, extra
    assert main(["data", "rebuild", str(src), "--out", str(src)]) in (1, 2)
    assert "is the source dataset" in capsys.readouterr().err
    assert main(["data", "rebuild", str(tmp_path), "--out", str(out)]) in (1, 2)
    assert "no manifest.json" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / ".x.work").exists()
