"""The quickstart pipeline end to end on a tiny config: every stage runs, the report is complete, reruns resume."""

from __future__ import annotations

import json

import pytest


@pytest.mark.sapien
def test_quickstart_tiny_runs_every_stage_and_resumes(tmp_path):
    from intermash_core.config import load_config
    from intermash_pipeline.quickstart import QuickstartConfig, run_quickstart

    cfg, _ = load_config(
        QuickstartConfig,
        [],
        [
            f"out={tmp_path}",
            "hands=[barrett]",
            "synth.hand=barrett",
            "synth.max_objects=1",
            "synth.per_object=6",
            "synth.workers=0",
            "synth.synthesis.iterations=400",
        ],
    )
    messages = []
    report = run_quickstart(cfg, progress=messages.append)
    st = report["stages"]
    assert list(st) == ["hands", "synth", "encode", "ik", "eval_ik"]
    assert st["synth"]["result"]["candidates"] == 6 and st["synth"]["result"]["accepted"] >= 1
    assert st["encode"]["result"]["tokens"] == st["synth"]["result"]["accepted"]
    assert 0 < st["encode"]["result"]["hand_cd_l1_mm"] < 10
    assert st["ik"]["result"]["success_rate"] == 1.0 and st["ik"]["result"]["residual_mm_mean"] < 15
    assert 0.0 <= st["eval_ik"]["result"]["success_rate"] <= 1.0
    assert json.loads((tmp_path / "report.json").read_text()) == report
    assert (tmp_path / "ik.grasps.safetensors").is_file() and (tmp_path / "tokens" / "index.json").is_file()
    messages.clear()
    again = run_quickstart(cfg, progress=messages.append)  # everything was done: nothing runs again
    assert again == report and all("done earlier" in m for m in messages)
