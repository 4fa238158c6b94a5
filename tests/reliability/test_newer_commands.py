"""[Reliability] the newer commands (experiment, sample --eval, view, data export, hand patches) held to the bar
of eval and encode (issue 28): one test per case of the issue not covered by ``test_dit_findings.py``, silent
wrong results first, then tracebacks. Each drives the real command with the input the issue used and checks the
outcome: refused with a message naming the file, option or field and the fix, nothing already written changed.
"""

from __future__ import annotations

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
