"""[Reliability] the newer commands (experiment, sample --eval, view, data export, hand patches) held to the bar
of eval and encode (issue 28): one test per case of the issue not covered by ``test_dit_findings.py``, silent
wrong results first, then tracebacks. Each drives the real command with the input the issue used and checks the
outcome: refused with a message naming the file, option or field and the fix, nothing already written changed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from intermash_core import create, load_grasps, save_grasps
from intermash_core.cli import main

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"


def _cli(args, capsys) -> tuple[int, str]:
    capsys.readouterr()
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out + out.err


def _digest(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".intermash.lock"
    }


def _shipped(hand: str, n: int, tmp_path: Path) -> Path:
    """The first ``n`` accepted grasps of ``hand`` in the shipped dataset, as a grasp file."""
    src = DATASET / hand / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {DATASET}")
    return save_grasps(tmp_path / f"{hand}.grasps.safetensors", load_grasps(src).select(np.arange(n)))


# --------------------------------------------------------------------------- silent wrong results: exports


def test_export_dro_of_right_hand_allegro_is_refused_not_labelled_as_droS_left_hand(tmp_path, capsys):
    """Before: right-hand Allegro grasps were written as robot 'allegro', which mappings/dro.yaml defines as
    D(R,O)'s left hand; re-importing them failed (or would have put them on the left hand)."""
    gf = _shipped("allegro", 3, tmp_path)
    out = tmp_path / "dro.pt"
    rc, msg = _cli(["data", "export", "dro", gf, "--out", out], capsys)
    assert rc == 2 and "allegro_dro_left" in msg and "multidex" in msg and "dro.yaml" in msg, msg
    assert not out.exists()
    # a hand D(R,O) has (barrett) exports under its D(R,O) name and imports back onto the same hand
    gb = _shipped("barrett", 3, tmp_path)
    assert _cli(["data", "export", "dro", gb, "--out", out], capsys)[0] == 0
    assert _cli(["data", "import", "dro", out, "--out", tmp_path / "back"], capsys)[0] == 0
    back = load_grasps(tmp_path / "back" / "dro_barrett.grasps.safetensors")
    assert back.hand == "barrett" and back.meta["source_robot"] == "barrett"
    # (the import clamps joints to the hand's limits: the shipped barrett spread lies below its 0 limit)
    hand = create("hands", "barrett", {"dtype": "float64"})
    want = np.clip(load_grasps(gb).joints, hand.lower.numpy(), hand.upper.numpy())
    np.testing.assert_allclose(back.joints, want, atol=1e-9)
    # the right-hand Allegro goes to GenDexGrasp's formats, whose 'allegro' is the right hand, and back
    assert _cli(["data", "export", "multidex", gf, "--out", tmp_path / "md.pt"], capsys)[0] == 0
    assert _cli(["data", "import", "multidex", tmp_path / "md.pt", "--out", tmp_path / "md"], capsys)[0] == 0
    assert load_grasps(tmp_path / "md" / "multidex_allegro.grasps.safetensors").hand == "allegro"


def test_export_cmap_of_grasps_without_contact_maps_is_refused_not_zeros(tmp_path, capsys):
    """Before: grasps without contact maps were written with all-zero contact maps."""
    gf = _shipped("barrett", 3, tmp_path)
    out = tmp_path / "cmap.pt"
    rc, msg = _cli(["data", "export", "cmap", gf, "--out", out], capsys)
    assert rc == 2 and "no contact maps" in msg and "multidex" in msg, msg
    assert not out.exists()


# ----------------------------------------------------------------------- tracebacks: unwritable outputs


@pytest.fixture
def blocked(tmp_path):
    """A file where a folder should be, a folder where a file should be, and a read-only folder."""
    f = tmp_path / "a_file"
    f.write_text("x")
    d = tmp_path / "a_folder"
    d.mkdir()
    ro = tmp_path / "read_only"
    ro.mkdir()
    ro.chmod(0o555)
    yield f, d, ro
    ro.chmod(0o755)


def test_hand_patches_png_to_a_bad_path_is_an_error_before_rendering(blocked, capsys):
    """Before: FileExistsError / IsADirectoryError tracebacks from the atomic write, after rendering."""
    f, d, ro = blocked
    for png, said in ((f / "x.png", "is a file"), (d, "is a folder"), (ro / "x.png", "not writable")):
        if said == "not writable" and os.geteuid() == 0:
            continue  # root writes anywhere
        rc, msg = _cli(["hand", "patches", "allegro", "--png", png, "--anchors", "16"], capsys)
        assert rc == 2 and "--png" in msg and said in msg and "Traceback" not in msg, msg


def test_view_export_and_screenshot_to_a_bad_path_are_errors_before_building(blocked, capsys):
    f, d, _ = blocked
    for opt in ("--export", "--screenshot"):
        for path, said in ((f / "x.html", "is a file"), (d, "is a folder")):
            rc, msg = _cli(["view", "--hand", "allegro", opt, path], capsys)
            assert rc == 2 and opt in msg and said in msg, (opt, msg)


# ---------------------------------------------------------------- silent wrong results: experiment folders


def _tiny_experiment_folder(folder: Path, name: str) -> Path:
    """A folder as `intermash experiment NAME --preset tiny` leaves it: its identity, results and tables (the
    results are a row of made-up numbers: the test is about the folder, not the run)."""
    from intermash_core.dataset import default_dataset, open_dataset
    from intermash_core.files import atomic_write_json
    from intermash_pipeline.experiments import (
        IDENTITY_FILE,
        PAPER,
        PRESETS,
        experiment_identity,
        table_markdown,
    )

    folder.mkdir(parents=True)
    atomic_write_json(
        folder / IDENTITY_FILE, experiment_identity(name, "tiny", open_dataset(default_dataset()), {})
    )
    (folder / "arms" / "robots" / "eval").mkdir(parents=True)
    atomic_write_json(folder / "arms" / "robots" / "eval" / "allegro_left.json", {"grasps": 4})
    row = dict(arm="robots", hand="allegro_left", success=0.5, suc6=0.25, suc1=0.5, penetration_mm=3.0)
    row.update(diversity=0.1, grasps=4, train_steps=4)
    doc = {"experiment": name, "preset": "tiny", "what": "w", "paper": PAPER[name], "rows": [row]}
    doc["preset_sizes"] = dataclasses.asdict(PRESETS["tiny"])
    atomic_write_json(folder / "table.json", doc)
    (folder / "table.md").write_text(table_markdown(doc))
    return folder


def test_experiment_folder_of_another_preset_or_design_is_refused_before_anything_changes(tmp_path, capsys):
    """Before: `experiment zero-shot --preset cpu --out` a tiny folder rewrote its tables in 2 s as "cpu preset"
    around the tiny run's numbers, and `experiment single-hand --out` the zero-shot folder overwrote them."""
    out = _tiny_experiment_folder(tmp_path / "zs", "zero-shot")
    before = _digest(out)
    rc, msg = _cli(["experiment", "zero-shot", "--preset", "cpu", "--out", out], capsys)
    assert rc == 2 and "holds another run" in msg and "preset (folder: 'tiny', this run: 'cpu')" in msg, msg
    assert "preset_sizes" in msg and "another --out" in msg
    rc, msg = _cli(["experiment", "single-hand", "--out", out], capsys)
    assert rc == 2 and "experiment (folder: 'zero-shot', this run: 'single-hand')" in msg and "arms" in msg, (
        msg
    )
    rc, msg = _cli(["experiment", "zero-shot", "--out", out, "--ik", "penetration=0"], capsys)
    assert rc == 2 and "ik" in msg, msg
    assert _digest(out) == before, "a refused run changes nothing"
    # the folder's own settings pass the check (and resume)
    from intermash_core.dataset import default_dataset, open_dataset
    from intermash_pipeline.experiments import check_experiment_folder, experiment_identity

    check_experiment_folder(
        out, experiment_identity("zero-shot", "tiny", open_dataset(default_dataset()), {})
    )


def test_experiment_ik_options_and_tokens_folder_are_checked_before_anything_is_written(tmp_path, capsys):
    """Before: `experiment --ik penetration=-1` (or `lr=abc`) trained its first arm and failed at sampling, and an
    unknown `--ik` key or an unwritable `--tokens` left `experiment.json` and `data/` behind."""
    out = tmp_path / "exp"
    for extra, named in (
        (["--ik", "penetration=-1"], "ik: penetration must be >= 0"),
        (["--ik", "lr=abc"], "--ik: bad value for key 'lr'"),
        (["--ik", "iters=3"], "--ik: unknown key 'iters'"),
        (["--tokens", "/proc/x"], "--tokens /proc/x"),
    ):
        rc, msg = _cli(["experiment", "single-hand", "--preset", "tiny", "--out", out, *extra], capsys)
        assert rc == 2 and named in msg and "Traceback" not in msg, (extra, msg)
        assert not out.exists(), extra


def test_experiment_folder_without_identity_is_judged_by_its_table_or_refused(tmp_path, capsys):
    """A folder written before experiment.json existed: its table.json says design and preset; results without
    either cannot be attributed."""
    out = _tiny_experiment_folder(tmp_path / "old", "zero-shot")
    (out / "experiment.json").unlink()
    before = _digest(out)
    rc, msg = _cli(["experiment", "zero-shot", "--preset", "cpu", "--out", out], capsys)
    assert rc == 2 and "table.json" in msg and "'tiny'" in msg, msg
    (out / "table.json").unlink()
    (out / "table.md").unlink()
    rc, msg = _cli(["experiment", "zero-shot", "--out", out], capsys)
    assert rc == 2 and "cannot be attributed" in msg, msg
    assert {k: v for k, v in _digest(out).items() if k.startswith("arms")} == {
        k: v for k, v in before.items() if k.startswith("arms")
    }


def test_a_design_that_gained_arms_resumes_its_folder_and_any_other_arm_change_is_refused(tmp_path):
    """cross-embodiment gained its equal-compute controls after folders of its first three arms existed: such a
    folder (arms a prefix of the design's) is accepted and its identity is to be rewritten; a folder whose arms
    differ otherwise (one arm's steps changed, or more arms than the design) is refused, naming the arms."""
    import json

    from intermash_core.dataset import default_dataset, open_dataset
    from intermash_core.errors import UsageError
    from intermash_pipeline.experiments import IDENTITY_FILE, check_experiment_folder, experiment_identity

    ident = experiment_identity("cross-embodiment", "tiny", open_dataset(default_dataset()), {})
    assert len(ident["arms"]) == 5 and ident["arms"][3]["name"] == "shadow, 2x steps"

    def folder(name, arms):
        d = tmp_path / name
        d.mkdir()
        (d / IDENTITY_FILE).write_text(json.dumps({**ident, "arms": arms}))
        return d

    assert check_experiment_folder(folder("prefix", ident["arms"][:3]), ident) is True
    assert check_experiment_folder(folder("same", ident["arms"]), ident) is False
    changed = [dict(a) for a in ident["arms"][:3]]
    changed[1]["steps_factor"] = 1.0
    for name, arms in (("changed", changed), ("longer", [*ident["arms"], ident["arms"][0]])):
        with pytest.raises(UsageError, match=r"holds another run .*arms differ"):
            check_experiment_folder(folder(name, arms), ident)
    other = {**ident, "arms": ident["arms"][:3], "preset": "cpu"}  # a prefix, but another preset too
    d = tmp_path / "preset"
    d.mkdir()
    (d / IDENTITY_FILE).write_text(json.dumps(other))
    with pytest.raises(UsageError, match="arms, preset"):
        check_experiment_folder(d, ident)


# ------------------------------------------------- silent wrong results: results beside the wrong grasps


@pytest.fixture(scope="module")
def sampled(tokens, tmp_path_factory):
    """The tiny checkpoint's grasps (seed 0) evaluated under dro beside them, and seed 1's grasps alone."""
    d = tmp_path_factory.mktemp("sampled")
    ck = tokens / "run_a" / "model.ckpt"
    a, b = d / "s.grasps.safetensors", d / "other.grasps.safetensors"
    assert _sample(ck, a, "--eval", "dro", "--workers", "0") == 0
    assert _sample(ck, b, "--seed", "1") == 0
    return ck, a, b, d / "s.eval_dro"


def _sample(ck, out, *extra):
    args = ["sample", "--ckpt", ck, "--hand", "allegro", "--num", "1", "--max-objects", "1", "--out", out]
    return main([str(a) for a in [*args, *extra]])


def test_sample_eval_rerun_with_another_seed_is_refused_before_the_grasp_file_is_replaced(sampled, capsys):
    """Before: the rerun replaced the grasp file first and then refused the evaluation folder, saying "use
    another --out folder" although --out is a file; the old results sat beside the new grasps."""
    ck, out, _, ev = sampled
    grasps_before, eval_before = out.read_bytes(), _digest(ev)
    capsys.readouterr()
    assert _sample(ck, out, "--seed", "1", "--eval", "dro", "--workers", "0") == 2
    msg = capsys.readouterr().err
    assert (
        "seed (file: 0, this run: 1)" in msg and "another --out file" in msg and "Nothing was sampled" in msg
    )
    assert str(ev) in msg and "folder" not in msg.split("another --out")[1][:6], msg
    assert out.read_bytes() == grasps_before and _digest(ev) == eval_before
    # the same command as the first resumes (the results are its own)
    assert _sample(ck, out, "--eval", "dro", "--workers", "0") == 0
    assert load_grasps(out).meta["sample_request"]["seed"] == 0


def test_view_eval_with_grasps_of_another_seed_is_refused(sampled, tmp_path, capsys):
    """Before: `view EVAL --grasps FILE` showed one seed's grasps with another seed's results."""
    _, out, other, ev = sampled
    html = tmp_path / "v.html"
    rc, msg = _cli(["view", ev, "--grasps", other, "--export", html], capsys)
    assert rc == 2 and "other grasps than the ones evaluated" in msg and "grasps_hash" in msg, msg
    assert "--grasps" in msg and not html.exists()
    assert _cli(["view", ev, "--grasps", out, "--export", html], capsys)[0] == 0 and html.is_file()


def test_sample_objects_from_a_users_mesh_folder_takes_every_mesh(tokens, tmp_path, capsys):
    """Before: `sample --objects MY_MESH_FOLDER` failed with "object set ... has no 'test' objects" (the default
    --split test belongs to the built-in set)."""
    from intermash_core import create

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    prims = create("object_sets", "primitives")
    for o in ("box_00", "sphere_00"):
        prims[o].to_trimesh().export(meshes / f"{o}.stl")
    out = tmp_path / "mine.grasps.safetensors"
    ck = tokens / "run_a" / "model.ckpt"
    args = ["sample", "--ckpt", ck, "--hand", "allegro", "--num", "1", "--objects", meshes, "--out", out]
    rc, msg = _cli(args, capsys)
    assert rc == 0, msg
    assert sorted(set(load_grasps(out).object_ids)) == ["box_00", "sphere_00"]
    rc, msg = _cli([*args, "--split", "test"], capsys)
    assert rc == 2 and "no 'test' objects" in msg and "--split all" in msg, msg


def test_view_on_a_host_this_machine_cannot_listen_on_is_an_error_not_a_hang(tmp_path):
    """Before: `view --host 999.1.1.1` hung with no output (the server retried port after port). In a process of
    its own with a timeout, so the old hang fails the test instead of stalling the suite."""
    import subprocess
    import sys

    for host in ("999.1.1.1", "10.255.255.1"):
        r = subprocess.run(
            [sys.executable, "-m", "intermash_core.cli", "view", "--hand", "allegro", "--host", host],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=tmp_path,
        )
        assert r.returncode == 2 and f"--host {host}: cannot listen there" in r.stderr, r.stderr
        assert "127.0.0.1" in r.stderr and "Traceback" not in r.stderr


def test_experiment_quickstart_vae_and_train_check_their_output_before_the_work(blocked, tokens, capsys):
    """Before: FileExistsError / NotADirectoryError tracebacks from mkdir (found beyond the issue's list)."""
    f, d, _ = blocked
    shipped = DATASET / "allegro" / "grasps.grasps.safetensors"
    for args, said in (
        (["experiment", "zero-shot", "--out", f], "--out"),
        (["experiment", "zero-shot", "--out", f / "sub"], "--out"),
        (["quickstart", "--out", f], "out"),
        (["vae", "train", shipped, "--out", f / "w.safetensors", "--steps", "1"], "--out"),
        (["vae", "train", shipped, "--out", d, "--steps", "1"], "--out"),
        (["train", "tiny", f"data=[{tokens / 'tok_a'}]", f"out={f}", "holdout=0"], "out"),
    ):
        rc, msg = _cli(args, capsys)
        assert rc == 2 and msg.startswith(f"intermash: error: {said} ") and "Traceback" not in msg, (
            args,
            msg,
        )
        assert any(w in msg for w in ("is a file", "not a folder", "is a folder")), msg


def test_vae_train_steps_below_one_and_negative_max_grasps_are_refused_before_the_work(tmp_path, capsys):
    """Before: `vae train --steps -1` trained without end (Lightning's max_steps=-1), `--steps 0` wrote untrained
    weights as if trained, and `--max-grasps -2` was a ValueError traceback from the data loader."""
    shipped = DATASET / "allegro" / "grasps.grasps.safetensors"
    out = tmp_path / "w.safetensors"
    for extra, named in (
        (["--steps", "-1"], "--steps must be >= 1, got -1"),
        (["--steps", "0"], "--steps must be >= 1, got 0"),
        (["--max-grasps", "-2"], "--max-grasps must be >= 0"),
    ):
        rc, msg = _cli(["vae", "train", shipped, "--out", out, *extra], capsys)
        assert rc == 2 and named in msg and "Traceback" not in msg, (extra, msg)
        assert not out.exists() and not out.with_suffix(".json").exists(), extra
    import torch

    from intermash_core.errors import ConfigError
    from intermash_vae.representation import VAEConfig, train_vae

    with pytest.raises(ConfigError, match="max_steps must be >= 1"):  # the library call, not only the CLI
        train_vae(torch.zeros(4, 8, 3), out, VAEConfig(), max_steps=0)
    with pytest.raises(ConfigError, match="no patches"):
        train_vae(torch.zeros(0, 8, 3), out, VAEConfig(), max_steps=5)
