"""The quickstart end to end on a tiny config: tokens, fine-tuning, sampling + IK + dro, pictures, report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from intermash_core.dataset import default_dataset


@pytest.mark.sapien
def test_quickstart_tiny_runs_every_stage_and_resumes(tmp_path):
    from intermash_core import load_grasps
    from intermash_core.config import load_config
    from intermash_pipeline.quickstart import QuickstartConfig, default_checkpoint, run_quickstart

    if not (default_dataset() / "manifest.json").is_file() or not default_checkpoint().is_file():
        pytest.skip(
            f"the shipped dataset ({default_dataset()}) or checkpoint ({default_checkpoint()}) is not built"
        )
    cfg, _ = load_config(
        QuickstartConfig,
        [],
        [
            f"out={tmp_path}",
            "grasps_per_hand=8",
            "finetune_steps=2",
            "samples=2",
            "test_objects=2",
            "sample_steps=4",
            "workers=0",
        ],
    )
    messages = []
    report = run_quickstart(cfg, progress=messages.append)
    st = report["stages"]
    assert list(st) == ["tokens", "finetune", "sample", "pictures"]
    assert st["tokens"]["result"]["tokens"] == {"allegro": 8, "barrett": 8}
    success = {}
    for h in ("allegro", "barrett"):
        r = st["sample"]["result"][h]
        g = load_grasps(tmp_path / "samples" / f"{h}.grasps.safetensors")
        rows = [
            json.loads(x)
            for x in (tmp_path / "samples" / f"{h}.eval_dro" / "results.jsonl").read_text().splitlines()
        ]
        assert r["grasps"] == len(g) == len(rows) == 4 and g.hand == h
        assert sorted(x["index"] for x in rows) == [0, 1, 2, 3]
        success[h] = [bool(x["success"]) for x in sorted(rows, key=lambda x: x["index"])]
        # the reported rate is the simulator's per-grasp verdicts, not a number of its own
        assert r["eval"]["success_rate"] == np.mean(success[h]), (r["eval"], success[h])
    # pictures: PNGs that show the hand (blue) and the object (green)
    from PIL import Image

    pics = st["pictures"]["result"]
    # "best" pictures exactly for the hands with a success, "failed" ones exactly for those with a failure
    assert set(pics) == {
        f"{h}_{kind}"
        for h, s in success.items()
        for kind, some in (("best", any(s)), ("failed", not all(s)))
        if some
    }, (sorted(pics), success)
    for rel in pics.values():
        im = np.asarray(Image.open(tmp_path / rel).convert("RGB")).astype(int)
        blue = ((im[..., 2] > 120) & (im[..., 2] > im[..., 0] + 40)).sum()
        green = ((im[..., 1] > 110) & (im[..., 1] > im[..., 0] + 30) & (im[..., 1] > im[..., 2] + 10)).sum()
        assert blue > 500 and green > 200, (rel, blue, green)
    md = (tmp_path / "report.md").read_text()
    assert "| allegro |" in md and "| barrett |" in md and ".png" in md
    html = (tmp_path / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(pics)
    messages.clear()
    again = run_quickstart(cfg, progress=messages.append)  # everything was done: nothing runs again
    assert again == report and all("done earlier" in m for m in messages)
