"""Multi-process encode and synthesis: each Fabric rank computes on its own accelerator, and the ranks of one
job agree on the output folder's identity (``intermash_core.devices``).

Before: ``intermash encode --devices 4 --accelerator cuda`` started four processes that all computed on the
representation's ``device`` option (``cpu`` by default, or every one on ``cuda:0``), though docs/data.md said
each got a GPU. No GPU is needed here: ``torch.device("cuda", 2)`` is a value, not an allocation.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from intermash_core.devices import device_kind, rank_device
from intermash_core.errors import UsageError


def test_a_rank_with_an_accelerator_computes_on_it_and_a_cpu_rank_on_the_configured_device():
    assert rank_device("cpu", torch.device("cuda", 2)) == "cuda:2"
    assert rank_device("cuda", torch.device("cuda", 1)) == "cuda:1"
    assert rank_device("cpu", torch.device("cpu")) == "cpu"
    assert rank_device("cuda:3", "cpu") == "cuda:3"  # Fabric on CPU: the config decides
    assert [device_kind(d) for d in ("cuda:1", "cuda", "cpu", torch.device("cuda", 0))] == [
        "cuda",
        "cuda",
        "cpu",
        "cuda",
    ]


def test_encode_ranks_get_their_own_device_and_share_one_folder_identity(tmp_path):
    from intermash_tokens.encode_job import EncodeJob, _check_identity, rank_job

    job = EncodeJob("intermash", {"n_anchors": 8, "device": "cpu"})
    on1 = rank_job(job, torch.device("cuda", 1))
    assert on1.representation_options == {"n_anchors": 8, "device": "cuda:1"}
    assert job.representation_options["device"] == "cpu"  # the caller's job is not changed
    assert rank_job(job, torch.device("cpu")) == job
    no_device = EncodeJob("vae", {"weights": "w.pt"})
    assert rank_job(no_device, torch.device("cuda", 1)) == no_device

    _check_identity(job, [], {"n_anchors": 8, "device": "cuda:0"}, tmp_path, rank=0)  # rank 0 writes job.json
    _check_identity(job, [], {"n_anchors": 8, "device": "cuda:1"}, tmp_path, rank=1)  # rank 1 agrees
    with pytest.raises(UsageError, match="representation_config"):
        _check_identity(
            job, [], {"n_anchors": 8, "device": "cpu"}, tmp_path, rank=0
        )  # cpu may differ: refused


def test_synthesis_ranks_share_one_identity_across_gpus_but_not_with_the_cpu():
    from intermash_core import create
    from intermash_synth.job import SynthJobConfig, _identity

    hand = create("hands", "allegro", {"dtype": "float32"})
    ids = [_identity(dataclasses.replace(SynthJobConfig(hand="allegro"), device=d), hand, {}) for d in
           ("cuda:0", "cuda:1", "cpu")]  # fmt: skip
    assert ids[0] == ids[1] and ids[0]["device"] == "cuda"
    assert ids[2] != ids[0] and ids[2]["device"] == "cpu"


def test_a_token_folder_made_with_weights_elsewhere_is_reused_when_the_bytes_are_the_same(tmp_path):
    """Before: two experiment folders sharing ``--tokens`` each train the VAE (deterministically: the same bytes)
    into their own folder, and the second was refused: ``representation_config differ`` (the weights' path)."""
    from intermash_tokens.encode_job import EncodeJob, _check_identity

    a, b, c = (tmp_path / n / "vae.safetensors" for n in ("exp_a", "exp_b", "exp_c"))
    for f, data in ((a, b"weights"), (b, b"weights"), (c, b"other weights")):
        f.parent.mkdir()
        f.write_bytes(data)
    out = tmp_path / "tokens"
    out.mkdir()
    job = EncodeJob("vae", {})
    _check_identity(job, [], {"weights": str(a), "latent": 22}, out, rank=0)
    _check_identity(job, [], {"weights": str(b), "latent": 22}, out, rank=0)  # same bytes elsewhere: reused
    for cfg in ({"weights": str(c), "latent": 22}, {"weights": str(b), "latent": 16}):
        with pytest.raises(UsageError, match="representation_config"):  # other bytes, or another option too
            _check_identity(job, [], cfg, out, rank=0)
