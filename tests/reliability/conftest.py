"""Fixtures of the reliability tests shared by their modules."""

from __future__ import annotations

import pytest

from intermash_core import save_grasps
from intermash_core.cli import main


@pytest.fixture(scope="package")
def tokens(tmp_path_factory):
    """Two encode folders (allegro and barrett grasp-like poses) and a tiny trained checkpoint (``run_a``), made
    once for the package: the tests read them and must leave them as they are."""
    from ..generator.test_dit import _grasps
    from ..representation.conftest import grasp_like

    d = tmp_path_factory.mktemp("dit_rel")
    save_grasps(d / "allegro.grasps.safetensors", _grasps(2))
    assert main(["encode", "--data", str(d / "allegro.grasps.safetensors"), "--out", str(d / "tok_a")]) == 0
    _, g, _ = grasp_like("barrett", 4)
    save_grasps(d / "barrett.grasps.safetensors", g)
    assert main(["encode", "--data", str(d / "barrett.grasps.safetensors"), "--out", str(d / "tok_b")]) == 0
    run = d / "run_a"
    args = [
        "train",
        "tiny",
        f"data=[{d / 'tok_a'}]",
        f"out={run}",
        "max_steps=4",
        "holdout=0",
        "progress=false",
    ]
    assert main(args + ["threads=1", "val_every=100", "checkpoint_every=2"]) == 0
    return d
