"""Token datasets: `intermash encode` (sharded, resumable), token files, the mixing DataModule."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from intermash_core import save_grasps
from intermash_core.cli import main


@pytest.fixture(scope="module")
def grasp_dir(tmp_path_factory):
    from tests.representation.conftest import grasp_like

    d = tmp_path_factory.mktemp("grasps")
    for name in ("allegro", "barrett"):
        _, g, _ = grasp_like(name, 4)
        save_grasps(d / f"{name}.grasps.safetensors", g)
    return d


def test_encode_shards_resume_and_stats(grasp_dir, tmp_path, capsys):
    out = tmp_path / "tok"
    assert main(["encode", "--data", str(grasp_dir), "--out", str(out), "--shard-size", "3"]) == 0
    index = json.loads((out / "index.json").read_text())
    assert index["per_hand"] == {"allegro": 4, "barrett": 4} and len(index["shards"]) == 4
    assert (out / "stats.json").is_file() and (out / "encode_config.yaml").is_file()
    shard = next(out.rglob("*.tokens.safetensors"))
    t0 = shard.stat().st_mtime_ns
    capsys.readouterr()
    assert main(["encode", "--data", str(grasp_dir), "--out", str(out), "--shard-size", "3"]) == 0
    assert shard.stat().st_mtime_ns == t0  # finished shards are not redone
    from intermash_core.token_file import load_tokens

    sh = load_tokens(shard)
    assert sh.tokens.shape[1:] == (128, 48) and sh.representation == "intermash" and len(sh.joint_names) > 0


def test_failed_grasps_are_left_out_and_reported(grasp_dir, tmp_path, capsys):
    out = tmp_path / "tok"
    assert (
        main(
            [
                "encode",
                "--data",
                str(grasp_dir / "barrett.grasps.safetensors"),
                "--out",
                str(out),
                "max_loss_m=0.0001",
            ]
        )
        == 0
    )
    assert "did not fit" in capsys.readouterr().out
    index = json.loads((out / "index.json").read_text())
    assert index["tokens"] == 0 and index["failed"] == 4


def test_token_file_schema_is_checked(tmp_path):
    from safetensors.torch import save

    from intermash_core.errors import DataFormatError, SchemaVersionError
    from intermash_core.token_file import load_tokens

    (tmp_path / "a.tokens.safetensors").write_bytes(
        save({"tokens": torch.zeros(1)}, metadata={"schema": "intermash.tokens", "schema_version": "7"})
    )
    with pytest.raises(SchemaVersionError):
        load_tokens(tmp_path / "a.tokens.safetensors")
    (tmp_path / "b.tokens.safetensors").write_bytes(b"garbage")
    with pytest.raises(DataFormatError):
        load_tokens(tmp_path / "b.tokens.safetensors")


def test_datamodule_mixes_hands_at_ratios(grasp_dir, tmp_path):
    from intermash_tokens.datamodule import TokenDataModule

    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["encode", "--data", str(grasp_dir / "allegro.grasps.safetensors"), "--out", str(a)]) == 0
    assert main(["encode", "--data", str(grasp_dir / "barrett.grasps.safetensors"), "--out", str(b)]) == 0
    dm = TokenDataModule([a, b], ratios=[3, 1], batch_size=50, epoch_size=4000, seed=0)
    dm.setup()
    hands = torch.cat([batch["hand"] for batch in dm.train_dataloader()])
    frac = (hands == dm.dataset.hands.index("allegro")).float().mean().item()
    assert abs(frac - 0.75) < 0.03 and len(hands) == 4000
    first = next(iter(dm.train_dataloader()))["tokens"]
    assert first.shape == (50, 128, 48) and torch.isfinite(first).all()
    np.testing.assert_array_equal(next(iter(dm.train_dataloader()))["tokens"].numpy(), first.numpy())
