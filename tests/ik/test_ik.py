"""Patch-wise IK recovers grasps from their tokens."""

from __future__ import annotations

import numpy as np
import torch

from intermash_core import create, load_grasps, save_grasps
from intermash_core.cli import main


def test_ik_recovers_encoded_grasps():
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 4)
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    ik = PatchIK(create("hands", "allegro", {"dtype": "float32"}), rep, IKConfig())
    res = ik.solve(enc.tokens)
    assert res.success.all() and res.residual_m.mean() < 0.012, res.residual_m
    assert np.abs(res.joints - g.joints).mean() < 0.25
    # the root is found from the closed-form start (the hands were placed anywhere around the objects)
    assert np.linalg.norm(res.root_pose[:, :3, 3] - g.root_pose[:, :3, 3], axis=1).max() < 0.03
    glob = PatchIK(create("hands", "allegro", {"dtype": "float32"}), rep, IKConfig(method="global")).solve(
        enc.tokens
    )
    assert np.isfinite(glob.residual_m).all()


def test_ik_respects_limits_and_mimic_joints():
    from intermash_ik.ik import IKConfig, PatchIK
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("barrett", 2)
    rep = create("representations", "intermash")
    enc = rep.encode(hand, g, objects)
    h = create("hands", "barrett", {"dtype": "float32"})
    res = PatchIK(h, rep, IKConfig(iterations=30)).solve(enc.tokens)
    q = torch.as_tensor(res.joints)
    assert (q >= h.lower.double() - 1e-6).all() and (q <= h.upper.double() + 1e-6).all()
    assert h.to(dtype="float64").mimic_residual(q).abs().max() < 1e-6


def test_ik_cli(tmp_path):
    from tests.representation.conftest import grasp_like

    _, g, _ = grasp_like("allegro", 3)
    save_grasps(tmp_path / "g.grasps.safetensors", g)
    assert (
        main(["encode", "--data", str(tmp_path / "g.grasps.safetensors"), "--out", str(tmp_path / "tok")])
        == 0
    )
    assert main(["ik", str(tmp_path / "tok"), "--out", str(tmp_path / "ik.grasps.safetensors")]) == 0
    out = load_grasps(tmp_path / "ik.grasps.safetensors")
    assert len(out) == 3 and out.extras["ik_success"].all() and out.hand == "allegro"
