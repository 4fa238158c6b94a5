"""[Reliability] findings of `intermash train` and `intermash sample`: each case once, as a careless user meets it.

Silent wrong results first (a corrupted checkpoint used, another run continued), then tracebacks turned into
errors that name the file or option and the fix.
"""

from __future__ import annotations

import json

import pytest
import torch

from intermash_core.cli import main


def _train(data, out, *extra) -> list[str]:
    """``intermash train tiny`` arguments (no held-out objects, no progress bar)."""
    return ["train", "tiny", f"data=[{data}]", f"out={out}", "holdout=0", "progress=false", *extra]


def _sample(ck, out, *extra):
    return main(
        [
            "sample",
            "--ckpt",
            str(ck),
            "--hand",
            "allegro",
            "--num",
            "1",
            "--max-objects",
            "1",
            "--out",
            str(out),
            *extra,
        ]
    )


def test_a_checkpoint_whose_weights_changed_after_saving_is_refused(tokens, tmp_path, capsys):
    """Silent before: a checkpoint with 4 bytes flipped sampled grasps 5 m off. Now its checksum fails."""
    ck = torch.load(tokens / "run_a" / "model.ckpt", weights_only=True)
    name = next(k for k, v in ck["weights"].items() if v.is_floating_point() and v.numel() > 8)
    ck["weights"][name].view(-1)[3] = -1.76e38  # what one flipped float looked like
    bad = tmp_path / "bad.ckpt"
    torch.save(ck, bad)
    out = tmp_path / "s.grasps.safetensors"
    assert _sample(bad, out) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "checksum" in err
    assert not out.exists()


def test_a_checkpoint_with_non_finite_weights_is_refused(tokens, tmp_path, capsys):
    ck = torch.load(tokens / "run_a" / "model.ckpt", weights_only=True)
    name = next(k for k, v in ck["weights"].items() if v.is_floating_point() and v.numel() > 8)
    ck["weights"][name].view(-1)[0] = float("nan")
    del ck["weights_sha256"]  # as a checkpoint written before checksums were stored
    bad = tmp_path / "nan.ckpt"
    torch.save(ck, bad)
    assert _sample(bad, tmp_path / "s.grasps.safetensors") == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "non-finite" in err and name in err


def test_raw_bytes_flipped_in_a_checkpoint_file_are_an_error_naming_it(tokens, tmp_path, capsys):
    data = bytearray((tokens / "run_a" / "model.ckpt").read_bytes())
    for k in range(4):
        data[len(data) // 2 + k] ^= 0xFF
    bad = tmp_path / "flipped.ckpt"
    bad.write_bytes(bytes(data))
    assert _sample(bad, tmp_path / "s.grasps.safetensors") == 2
    assert str(bad) in capsys.readouterr().err


def test_train_into_another_runs_folder_is_refused_before_anything_changes(tokens, capsys):
    """Silent before: train on barrett tokens with out= the allegro run resumed the allegro model on barrett."""
    run = tokens / "run_a"
    before = (run / "last.ckpt").read_bytes(), (run / "model.ckpt").read_bytes()
    assert main(_train(tokens / "tok_b", run, "max_steps=6")) == 2
    err = capsys.readouterr().err
    assert "holds another run" in err and "data_index_sha256" in err
    assert ((run / "last.ckpt").read_bytes(), (run / "model.ckpt").read_bytes()) == before
    # a setting that changes the model is refused too; one that may change on resume is not checked
    assert main(["train", "tiny", f"data=[{tokens / 'tok_a'}]", f"out={run}", "holdout=0", "lr=0.5"]) == 2
    assert "lr" in capsys.readouterr().err
    ident = json.loads((run / "run.json").read_text())["identity"]
    assert "max_steps" not in ident and ident["lr"] == 1e-3


@pytest.mark.parametrize("kind", ["text", "truncated", "random bytes"])
def test_an_unreadable_last_ckpt_is_an_error_naming_it(tokens, tmp_path, capsys, kind):
    """Before: `PytorchStreamReader failed reading zip archive` or an unpickling traceback on resume."""
    import os

    run = tmp_path / "run"
    run.mkdir()
    good = (tokens / "run_a" / "last.ckpt").read_bytes()
    data = {
        "text": b"not a checkpoint",
        "truncated": good[: len(good) // 2],
        "random bytes": os.urandom(len(good)),
    }[kind]
    (run / "last.ckpt").write_bytes(data)
    assert main(_train(tokens / "tok_a", run, "max_steps=2")) == 2
    err = capsys.readouterr().err
    assert str(run / "last.ckpt") in err and "delete it" in err and "Traceback" not in err


def test_resuming_a_run_folder_with_another_preset_is_refused_naming_the_model_settings(tokens, capsys):
    """Before: a page of `size mismatch for ema...` from load_state_dict (the issue's `cpu` over a `tiny` run); the
    message names the settings that differ (model, diffusion, preset)."""
    run = tokens / "run_a"
    before = (run / "last.ckpt").read_bytes()
    args = ["train", "cpu", f"data=[{tokens / 'tok_a'}]", f"out={run}", "holdout=0", "progress=false"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "holds another run" in err and "model: {} -> {" in err and "preset" in err, err
    assert "size mismatch" not in err and "Traceback" not in err
    assert (run / "last.ckpt").read_bytes() == before


def test_init_from_another_representation_is_refused_before_the_data_is_read(tokens, tmp_path, capsys):
    bps = tmp_path / "tok_bps"
    assert (
        main(
            [
                "encode",
                "--representation",
                "bps",
                "--data",
                str(tokens / "allegro.grasps.safetensors"),
                "--out",
                str(bps),
            ]
        )
        == 0
    )
    args = [
        "train",
        "tiny",
        f"data=[{bps}]",
        f"out={tmp_path / 'ft'}",
        f"init_from={tokens / 'run_a' / 'model.ckpt'}",
        "holdout=0",
    ]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "init_from" in err and "'bps'" in err and "'intermash'" in err


def test_unknown_model_key_and_bad_sampling_values_are_errors(tokens, tmp_path, capsys):
    args = ["train", "tiny", f"data=[{tokens / 'tok_a'}]", f"out={tmp_path / 'r'}", "model.hiden=64"]
    assert main(args) == 2
    assert "hiden" in capsys.readouterr().err
    ck = tokens / "run_a" / "model.ckpt"
    for extra, named in (
        (["--steps", "0"], "steps"),
        (["--steps", "-3"], "steps"),
        (["--sampling", "cfg_scale=2"], "null object"),
        (["--sampling", "cfgscale=2"], "cfgscale"),
    ):
        assert _sample(ck, tmp_path / "s.grasps.safetensors", *extra) == 2
        assert named in capsys.readouterr().err, extra


def test_model_values_of_the_wrong_type_or_size_and_bad_optimiser_values_are_errors_naming_the_key(
    tokens, tmp_path, capsys
):
    """Before: ``model.depth=two`` and ``model.heads=5`` were tracebacks from the network's constructor and
    ``lr=-1`` one from torch's optimiser, after the run folder was written; now each is refused up front."""
    run = tmp_path / "r"
    for extra, named in (
        (["model.depth=two"], "model.depth"),
        (["model.nea=maybe"], "model.nea"),
        (["model.heads=5"], "not divisible by heads = 5"),
        (["model.heads=2", "model.hidden=16"], "divisible by 6"),
        (["model.dropout=1.5"], "dropout must be in [0, 1)"),
        (["model.depth=0"], "depth must be >= 1"),
        (["lr=-1"], "lr must be > 0, got -1.0"),
        (["muon_lr=0"], "muon_lr must be > 0"),
        (["val_every=0"], "val_every must be >= 1"),
        (["ratios=[0]"], "ratios must be >= 0 with a positive sum"),
        (["devices=0"], "devices must be >= 1"),
    ):
        assert main(["train", "tiny", f"data=[{tokens / 'tok_a'}]", f"out={run}", *extra]) == 2, extra
        err = capsys.readouterr().err
        assert named in err and "Traceback" not in err, (extra, err)
        assert not run.exists(), extra  # refused before anything is written
    ok = main(["train", "tiny", f"data=[{tokens / 'tok_a'}]", f"out={run}", "model.depth=3", "--identity"])
    assert ok == 0 and json.loads(capsys.readouterr().out)["identity"]["model"] == {"depth": 3}


def test_sampling_and_ik_values_of_the_wrong_type_or_range_are_errors_naming_the_option(
    tokens, tmp_path, capsys
):
    """Before: ``--sampling steps=abc`` said "'>=' not supported between 'str' and 'int'", ``--sampling
    init_t=5000`` was a ValueError traceback from the diffusion loop, and ``--ik penetration=-1`` sampled and
    solved with a weight that pulls the hand into the object."""
    ck = tokens / "run_a" / "model.ckpt"
    out = tmp_path / "s.grasps.safetensors"
    for extra, named in (
        (["--sampling", "steps=abc"], "sample --sampling.steps: Value 'abc'"),
        (["--sampling", "guidance_weights=3"], "guidance_weights must be a mapping"),
        (["--sampling", "init=retrieval", "--sampling", "init_t=5000"], "init_t = 5000 must be below the"),
        (["--ik", "penetration=-1"], "ik: penetration must be >= 0"),
        (["--ik", "lr=0"], "ik: lr must be > 0"),
        (["--ik", "lr=abc"], "could not be converted to Float"),
    ):
        assert _sample(ck, out, *extra) == 2, extra
        err = capsys.readouterr().err
        assert named in err and "Traceback" not in err and "\n    " not in err, (extra, err)
        assert not out.exists(), extra
    # typed, not refused: "7" is read as the integer 7, and one guidance weight keeps the others
    from intermash_dit.generator import SamplingConfig

    s = SamplingConfig(guidance_weights={"contact": 0.5}).replace(
        {"steps": "7", "guidance_weights.penetration": 2}
    )
    assert (
        s.steps == 7 and isinstance(s.steps, int) and s.guidance_weights == {"contact": 0.5, "penetration": 2}
    )


def test_sample_checks_its_outputs_before_sampling(tokens, tmp_path, capsys):
    """Before: an --out or --tokens under a path that cannot be a folder failed after the sampling work."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    ck = tokens / "run_a" / "model.ckpt"
    assert _sample(ck, blocker / "s.grasps.safetensors") == 2
    assert "is a file" in capsys.readouterr().err
    out = tmp_path / "s.grasps.safetensors"
    assert _sample(ck, out, "--tokens", str(blocker / "t.tokens.safetensors")) == 2
    assert "--tokens" in capsys.readouterr().err
    assert not out.exists()


def test_sample_eval_takes_a_spec_file(tokens, tmp_path, capsys):
    """Before: `--eval path/to/spec.yaml` raised ValueError: Invalid name, after sampling."""
    from intermash_sapien.spec import SPEC_DIR

    spec = tmp_path / "mydro.yaml"
    spec.write_text((SPEC_DIR / "dro.yaml").read_text())
    out = tmp_path / "s.grasps.safetensors"
    assert _sample(tokens / "run_a" / "model.ckpt", out, "--eval", str(spec), "--workers", "0") == 0
    assert (tmp_path / "s.eval_mydro" / "summary.json").is_file()


def test_init_from_with_another_network_is_refused_naming_the_settings(tokens, tmp_path, capsys):
    """Before: a page of `size mismatch` from load_state_dict (e.g. fine-tuning with a preset that changed)."""
    ck = tokens / "run_a" / "model.ckpt"
    args = [
        "train",
        "tiny",
        f"data=[{tokens / 'tok_a'}]",
        f"out={tmp_path / 'ft'}",
        f"init_from={ck}",
        "holdout=0",
    ]
    assert main(args + ["model.anchor_condition=true", "diffusion.prediction=v"]) == 2
    err = capsys.readouterr().err
    assert "anchor_condition: False" in err and "diffusion.prediction: 'epsilon'" in err
    assert main(args + ["max_steps=2", "progress=false", "threads=1"]) == 0  # the same network fine-tunes
