"""Every experiment's ``tiny`` preset runs end to end (train, sample, IK, dro) and writes its table."""

from __future__ import annotations

import json

import pytest

from intermash_core.dataset import default_dataset

pytestmark = pytest.mark.skipif(
    not (default_dataset() / "manifest.json").is_file(),
    reason=f"{default_dataset()} is not built (make data)",
)


@pytest.mark.sapien
@pytest.mark.parametrize(
    "name", ["single-hand", "cross-embodiment", "human-prior", "representation", "components", "zero-shot"]
)
def test_tiny_preset_runs_and_writes_its_table(name, tmp_path, request):
    if name != "components" and not request.config.getoption("-m") == "slow or not slow":
        pytest.skip("the default suite runs one design (components); `make test-all` runs all six")
    from intermash_pipeline.experiments import EXPERIMENTS, PRESETS, _slug, run_experiment

    rows = run_experiment(name, "tiny", tmp_path, progress=lambda m: None)
    _, arms, _ = EXPERIMENTS[name]
    assert len(rows) == sum(len(a.eval_hands) for a in arms)
    doc = json.loads((tmp_path / "table.json").read_text())
    assert doc["experiment"] == name and doc["rows"] == rows
    md = (tmp_path / "table.md").read_text()
    for a in arms:
        assert a.name in md
        if a.steps_factor > 0:
            assert (tmp_path / "arms" / _slug(a.name) / "train" / "config.yaml").is_file()
    p = PRESETS["tiny"]
    for r in rows:  # every row is a real evaluation of the samples on the test objects
        assert r["grasps"] == p.samples * p.test_objects
        ev = json.loads((tmp_path / "arms" / _slug(r["arm"]) / "eval" / f"{r['hand']}.json").read_text())
        assert ev["eval"]["success_rate"] == r["success"] and ev["grasps"] == r["grasps"]
    # a rerun resumes: nothing is trained or sampled again, the same table comes back
    again = run_experiment(name, "tiny", tmp_path, progress=lambda m: None)
    assert again == rows
