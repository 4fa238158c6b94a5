"""`intermash eval --devices 2`: two local ranks (Lightning Fabric) split the grasps, write their own shards and
merge by index to the same results and summary as one process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from intermash_core import load_grasps, save_grasps

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"


def _rows(path: Path) -> dict[int, dict]:
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    return {r["index"]: {k: v for k, v in r.items() if k != "timing_s"} for r in rows}


@pytest.mark.sapien
def test_two_processes_give_the_same_merged_output_as_one(tmp_path):
    src = DATASET / "barrett" / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {src}")
    g = load_grasps(src)
    objs = sorted(set(g.object_ids))[:2]
    idx = [i for o in objs for i in np.flatnonzero(np.asarray(g.object_ids) == o)[:3]]  # 6 grasps, 2 objects
    gf = save_grasps(tmp_path / "g.grasps.safetensors", g.select(np.asarray(idx)))
    common = ["eval", str(gf), "--protocol", "dro", "--workers", "0", "--json"]

    from intermash_core.cli import main

    assert main([*common, "--out", str(tmp_path / "one")]) == 0  # one process: this one
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    two = subprocess.run(
        [
            sys.executable,
            "-m",
            "intermash_core.cli",
            *common,
            "--devices",
            "2",
            "--out",
            str(tmp_path / "two"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert two.returncode == 0, two.stderr[-3000:]
    one_rows, two_rows = _rows(tmp_path / "one" / "results.jsonl"), _rows(tmp_path / "two" / "results.jsonl")
    assert sorted(two_rows) == list(range(len(idx))), "every grasp exactly once in the merged file"
    assert two_rows == one_rows
    # each rank simulated its own share (grasp i on rank i % 2) into its own shard folder
    for r in (0, 1):
        shard = _rows(tmp_path / "two" / "ranks" / f"rank{r}-of-2" / "results.jsonl")
        assert sorted(shard) == [i for i in range(len(idx)) if i % 2 == r]
    sa, sb = (json.loads((tmp_path / f / "summary.json").read_text()) for f in ("one", "two"))
    sa.pop("timing", None), sb.pop("timing", None)  # wall-clock seconds: the only fields that may differ
    assert sa == sb and sa["n"] == len(idx)
    assert any(r["success"] for r in one_rows.values()), "accepted grasps of the dataset: some must pass"
