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
    finished = {
        f: (out / f).stat().st_mtime_ns for f in ("index.json", "stats.json", "templates.safetensors")
    }
    capsys.readouterr()
    assert main(["encode", "--data", str(grasp_dir), "--out", str(out), "--shard-size", "3"]) == 0
    assert shard.stat().st_mtime_ns == t0  # finished shards are not redone
    # nor is a finished folder's index, stats and templates (experiments share folders; one may be reading it)
    assert {f: (out / f).stat().st_mtime_ns for f in finished} == finished
    # a missing shard is encoded again and the folder finalised again
    (out / index["shards"][-1]).unlink()
    assert main(["encode", "--data", str(grasp_dir), "--out", str(out), "--shard-size", "3"]) == 0
    assert (out / "index.json").stat().st_mtime_ns != finished["index.json"]
    assert json.loads((out / "index.json").read_text()) == index
    from intermash_core.token_file import load_tokens

    sh = load_tokens(shard)
    assert sh.tokens.shape[1:] == (128, 48) and sh.representation == "intermash" and len(sh.joint_names) > 0
    shards = [load_tokens(out / rel) for rel in index["shards"]]
    _assert_tokens_decode_to_their_hands(shards, grasp_dir)
    # stats.json: the per-channel mean and std of every token vector of the folder
    from intermash_core.tokens import TokenStats

    every = torch.cat([s.tokens for s in shards]).double().reshape(-1, 48)
    stats = TokenStats.load(out / "stats.json")
    assert stats.count == every.shape[0] == 8 * 128
    np.testing.assert_allclose(stats.mean, every.mean(0).numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(stats.std, every.std(0).clamp_min(1e-6).numpy(), rtol=1e-9, atol=1e-12)


#: mean L1 Chamfer (m, both directions) between a shard's decoded hand points and its ground-truth hand surface
#: (the representation contract's InterMASH tolerance; measured 4.7-5.1 mm here, 60-80 mm to another grasp's hand)
DECODE_TOL_M = 0.006


def _assert_tokens_decode_to_their_hands(shards, grasp_dir):
    """Each shard row decodes near the hand surface of the source grasp it names (ground truth and source)."""
    from intermash_core import create, load_grasps

    rep = create("representations", "intermash")
    for sh in shards:
        src = load_grasps(grasp_dir / f"{sh.hand}.grasps.safetensors")
        np.testing.assert_allclose(sh.joints, src.joints[sh.grasp_index], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sh.root_pose, src.root_pose[sh.grasp_index], rtol=0, atol=1e-12)
        assert list(sh.object_ids) == [src.object_ids[i] for i in sh.grasp_index]
        hand = create("hands", sh.hand, {"dtype": "float64"})
        truth = hand.surface_points(
            torch.as_tensor(sh.joints), hand.surface_samples(4096, seed=123), torch.as_tensor(sh.root_pose)
        )
        dec = rep.decode(sh.tokens.double(), resolution=64, hand=hand)
        for i in range(len(sh)):
            d = torch.cdist(dec.hand_points[i][dec.hand_valid[i]], truth[i])
            cd = float(d.min(1).values.mean() + d.min(0).values.mean())
            assert cd < DECODE_TOL_M, (
                f"{sh.hand} grasp {int(sh.grasp_index[i])}: L1 Chamfer {cd * 1000:.1f} mm"
            )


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
    """The training sampler draws folder k with probability ratios[k] / sum(ratios), whatever the folder sizes."""
    from intermash_core import load_grasps
    from intermash_core.token_data import TokenDataset
    from intermash_dit.lit import GraspDataModule, TrainConfig

    a, b = tmp_path / "a", tmp_path / "b"
    save_grasps(
        tmp_path / "b2.grasps.safetensors",
        load_grasps(grasp_dir / "barrett.grasps.safetensors").select([0, 1]),
    )
    assert main(["encode", "--data", str(grasp_dir / "allegro.grasps.safetensors"), "--out", str(a)]) == 0
    assert main(["encode", "--data", str(tmp_path / "b2.grasps.safetensors"), "--out", str(b)]) == 0
    n = 4000
    dm = GraspDataModule(TrainConfig(data=[str(a), str(b)], ratios=[3, 1], batch_size=n, seed=0))
    dm.setup()
    assert isinstance(dm.train_set, TokenDataset) and dm.hands == ["allegro", "barrett"]
    # the folders' training sets differ in size (the object holdout leaves 3 and 1 grasps), so equal
    # per-grasp weights would give allegro 3 * 3 / (3 * 3 + 1) = 0.9 of the draws, not 0.75
    sizes = torch.bincount(dm.train_set.source_index, minlength=2).tolist()
    assert sizes == [3, 1], sizes
    w = dm.sample_weights()
    src = dm.train_set.source_index
    torch.testing.assert_close(
        w[src == 0].sum() / w.sum(), torch.tensor(0.75, dtype=w.dtype), rtol=0, atol=1e-12
    )
    [batch] = list(dm.train_dataloader())  # one epoch: max(len(train_set), batch_size) = n draws
    assert len(batch["hand"]) == n
    frac = (batch["source"] == 0).float().mean().item()
    tol = 4 * (0.75 * 0.25 / n) ** 0.5  # four binomial standard deviations (0.027)
    assert abs(frac - 0.75) < tol, (frac, tol)
    assert torch.equal(batch["hand"] == dm.hands.index("allegro"), batch["source"] == 0)
    # the items are the training tokens, normalised with the statistics of both folders
    from intermash_core.token_data import open_token_folder
    from intermash_core.tokens import TokenStats

    first = batch["tokens"]
    assert first.shape == (n, 128, 48)
    every = torch.cat([sh.tokens for d in (a, b) for sh in open_token_folder(d).shards()])  # (4 + 2, 128, 48)
    expected = TokenStats.fit(every)  # pooled over both folders, train and test grasps
    np.testing.assert_allclose(dm.stats.mean, expected.mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(dm.stats.std, expected.std, rtol=1e-9, atol=0)
    torch.testing.assert_close(dm.train_set.tokens, expected.normalize(dm.train_set.raw))
    # every drawn item is one of the training grasps' normalised tokens, with that grasp's source and hand
    d = torch.cdist(first.double().flatten(1), dm.train_set.tokens.double().flatten(1))  # (n, 4)
    row = d.argmin(1)
    assert float(d.min(1).values.max()) < 1e-4, "a drawn item is not a normalised training grasp"
    assert torch.equal(dm.train_set.source_index[row], batch["source"])
    assert torch.equal(dm.train_set.hand_index[row], batch["hand"])
    np.testing.assert_array_equal(next(iter(dm.train_dataloader()))["tokens"].numpy(), first.numpy())
