"""Data locations are environment values with one default rule (``intermash_core.locations``); no library
module derives a data path outside its own package from ``__file__``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from intermash_core.errors import UsageError
from intermash_core.locations import location, project_dir

REPO = Path(__file__).resolve().parents[2]


def test_defaults_are_below_the_project_and_environment_values_win(monkeypatch, tmp_path):
    monkeypatch.delenv("INTERMASH_DATASET", raising=False)
    monkeypatch.delenv("INTERMASH_CHECKPOINT", raising=False)
    monkeypatch.delenv("INTERMASH_PROJECT_DIR", raising=False)
    assert project_dir() == REPO
    assert location("dataset") == REPO / "data" / "intermash-synth-v1"
    assert location("checkpoint") == REPO / "data" / "checkpoints" / "intermash-dit-cpu" / "model.ckpt"
    monkeypatch.setenv("INTERMASH_PROJECT_DIR", str(tmp_path))
    assert location("dataset") == tmp_path / "data" / "intermash-synth-v1"
    monkeypatch.setenv("INTERMASH_DATASET", str(tmp_path / "ds"))
    assert location("dataset") == tmp_path / "ds"


def test_the_shipped_dataset_and_checkpoint_are_these_locations(monkeypatch, tmp_path):
    from intermash_core.dataset import default_dataset
    from intermash_pipeline.quickstart import default_checkpoint

    monkeypatch.setenv("INTERMASH_PROJECT_DIR", str(tmp_path))
    monkeypatch.delenv("INTERMASH_DATASET", raising=False)
    monkeypatch.delenv("INTERMASH_CHECKPOINT", raising=False)
    assert default_dataset() == location("dataset") and default_checkpoint() == location("checkpoint")
    assert str(default_dataset()).startswith(str(tmp_path))


def test_assets_have_no_default_and_the_error_names_the_variable(monkeypatch):
    monkeypatch.delenv("INTERMASH_SHARED_ASSETS", raising=False)
    with pytest.raises(
        UsageError, match="the zero-shot experiment needs the reference assets.*INTERMASH_SHARED_ASSETS"
    ):
        location("assets", "the zero-shot experiment")
    with pytest.raises(UsageError, match="unknown location 'nope'"):
        location("nope")


def test_no_library_path_leaves_its_package():
    pat = re.compile(r"Path\(__file__\)(?:\.resolve\(\))?\.parents\[(\d+)\]")
    bad = []
    for f in sorted([*REPO.glob("intermash_core/**/*.py"), *REPO.glob("plugins/intermash_*/**/*.py")]):
        if f.name == "locations.py" and f.parent.name == "intermash_core":
            continue
        package = (
            f.relative_to(REPO).parts[0]
            if f.parts[len(REPO.parts)] == "intermash_core"
            else "/".join(f.relative_to(REPO).parts[:2])
        )
        for m in pat.finditer(f.read_text()):
            target = f.resolve().parents[int(m.group(1))]
            if not str(target).startswith(str(REPO / package)):
                bad.append(f"{f.relative_to(REPO)}: {m.group(0)} is {target}, outside {package}")
    assert not bad, "\n".join(bad)
