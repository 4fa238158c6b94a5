"""Fixtures of the viewer tests: a small grasp file, a token folder and an evaluation folder made from it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def register_viewer() -> None:
    """The ``viewer`` plugin is loaded through its entry point like every project plugin (nothing to do)."""
    from intermash_core.plugins import get_plugin_manager

    assert get_plugin_manager().get_plugin("viewer") is not None, "the viewer entry point is not installed"


@pytest.fixture
def cli():
    """``intermash ...`` in-process: returns the exit code."""
    from intermash_core.cli import main

    def run(*argv) -> int:
        register_viewer()
        return main([str(a) for a in argv])

    return run


HAND = "allegro"
SHIPPED = REPO / "data" / "intermash-synth-v1" / HAND / "grasps.grasps.safetensors"


@pytest.fixture(scope="session")
def hand():
    from intermash_core import create

    return create("hands", HAND, {"dtype": "float64"})


def _synthetic_grasps(hand):
    """Template-pose hands facing built-in primitives, moved along the approach direction until the nearest hand
    point is 5 mm off the object (plausible, not necessarily good grasps)."""
    import torch
    from scipy.spatial import cKDTree

    from intermash_core import GraspBatch, create
    from intermash_core.geometry.rotations import align_vectors

    objects = create("object_sets", "primitives")
    ids = ["sphere_00", "box_01", "cylinder_02", "sphere_00"]
    dirs = np.array([[1.0, 0.2, 0.3], [-0.3, 1.0, 0.4], [0.2, -0.5, 1.0], [-1.0, -0.4, -0.2]])
    q = hand.template_q.numpy()
    with torch.no_grad():
        palm = hand.contact_candidates(hand.template_q[None])[0].mean(0).numpy()
    normal = getattr(hand, "palm_normal", None)
    poses = []
    for oid, d in zip(ids, dirs):
        d = d / np.linalg.norm(d)
        r = float(np.linalg.norm(objects[oid].vertices, axis=1).max())
        R = np.eye(3)
        if normal is not None:
            R = align_vectors(
                torch.as_tensor(normal, dtype=torch.float64),
                torch.as_tensor(-d[None], dtype=torch.float64),
                torch.zeros(1, dtype=torch.float64),
            )[0].numpy()
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = d * (r + 0.03) - R @ palm  # palm 3 cm off the surface
        with torch.no_grad():
            s = hand.surface_samples(2048, seed=0, links="all")
            pts = hand.surface_points(hand.template_q[None], s, torch.as_tensor(T)[None])[0].numpy()
        gap = float(cKDTree(objects[oid].sample_points(4096)[0]).query(pts)[0].min())
        T[:3, 3] -= d * (gap - 0.005)
        poses.append(T)
    return GraspBatch(
        hand.name,
        hand.joint_names,
        ids,
        np.ones(len(ids)),
        np.stack(poses),
        np.tile(q, (len(ids), 1)),
        meta={"objects": objects.reference(), "source": "tests/viewer synthetic"},
    )


@pytest.fixture(scope="session")
def grasps(hand):
    """A few grasps: the first ones of the shipped dataset when it is there, else synthetic ones."""
    from intermash_core import load_grasps

    if SHIPPED.is_file():
        g = load_grasps(SHIPPED)
        return g.select(np.arange(min(4, len(g))))
    return _synthetic_grasps(hand)


@pytest.fixture(scope="session")
def grasp_file(grasps, tmp_path_factory) -> Path:
    from intermash_core import save_grasps

    return save_grasps(tmp_path_factory.mktemp("viewer") / "small.grasps.safetensors", grasps)


#: results.jsonl rows of the evaluation folder fixture (grasp 3 left unevaluated)
RESULTS = [
    {"index": 0, "success": True, "displacement_m": [0.001, 0.002, 0.0005, 0.003, 0.001, 0.0],
     "per_direction_ok": [True] * 6, "penetration_mm": 1.25, "contacts": 5, "error": None},
    {"index": 1, "success": False, "displacement_m": [0.001, 0.05, 0.0005, 0.3, 0.001, 0.0],
     "per_direction_ok": [True, False, True, False, True, True], "penetration_mm": 0.0, "contacts": 2,
     "error": None},
    {"index": 2, "success": None, "displacement_m": [], "per_direction_ok": [], "penetration_mm": float("nan"),
     "contacts": 0, "error": "worker crashed"},
]  # fmt: skip


@pytest.fixture(scope="session")
def eval_folder(grasp_file, grasps, tmp_path_factory) -> Path:
    """What `intermash eval GRASPS --out DIR` writes, with hand-made results (no simulation)."""
    out = tmp_path_factory.mktemp("eval")
    (out / "eval_config.json").write_text(
        json.dumps(
            {
                "grasps": str(grasp_file),
                "protocol": "dro",
                "workers": 1,
                "hand": grasps.hand,
                "seed": 0,
                "objects": grasps.meta.get("objects", "primitives"),
            }
        )  # fmt: skip
    )
    (out / "run.json").write_text(
        json.dumps({"protocol": "dro", "hand": grasps.hand, "n": len(grasps), "seed": 0})
    )
    rows = RESULTS + [dict(RESULTS[1], success=True, per_direction_ok=[True] * 6)]  # a rerun appended index 1
    (out / "results.jsonl").write_text("".join(json.dumps(dict(r, index=r["index"])) + "\n" for r in rows))
    (out / "summary.json").write_text(json.dumps({"n": 3, "errors": 1, "success_rate": 1.0}))
    return out


TOKEN_OPTIONS = {"n_anchors": 32, "refine": False, "template_samples": 4096, "object_samples": 4096}


@pytest.fixture(scope="session")
def token_folder(grasps, hand, tmp_path_factory) -> Path:
    """Two grasps encoded with a small InterMASH, written as `intermash encode` writes them."""
    import dataclasses

    import torch

    from intermash_core import create
    from intermash_core.files import atomic_write_json
    from intermash_core.interfaces import object_set_reference, resolve_object_set
    from intermash_core.token_file import TokenShard, save_tokens

    out = tmp_path_factory.mktemp("tokens")
    part = grasps.select([0, 1])
    rep = create("representations", "intermash", TOKEN_OPTIONS)
    objects = resolve_object_set(None, part.meta)
    enc = rep.encode(hand.to(dtype=torch.float32), part, objects)
    shard = TokenShard(
        enc.tokens, enc.loss, part.root_pose, part.joints, part.object_scales, np.arange(len(part)),
        "intermash", dataclasses.asdict(rep.cfg), rep.layout.to_json(), part.hand, list(part.joint_names),
        list(part.object_ids), "small.grasps.safetensors", [], object_set_reference(None, part.meta),
    )  # fmt: skip
    rel = "small/shard_0000000.tokens.safetensors"
    save_tokens(out / rel, shard)
    from intermash_core.token_data import INDEX_SCHEMA, INDEX_VERSION

    index = {
        "schema": INDEX_SCHEMA, "schema_version": INDEX_VERSION, "shards": [rel], "hands": [part.hand],
        "per_hand": {part.hand: len(part)}, "tokens": len(part), "layout": rep.layout.to_json(),
        "representation": "intermash", "representation_config": dataclasses.asdict(rep.cfg),
        "templates": "templates.safetensors", "failed": 0,
    }  # fmt: skip
    atomic_write_json(out / "index.json", index)  # as `intermash encode` writes it (templates left out)
    return out
