"""The on-disk grasp file: round trip, schema checks, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from intermash_core import GraspBatch, load_grasps, save_grasps
from intermash_core.errors import DataFormatError, SchemaVersionError


def _batch(n=3, J=4):
    rng = np.random.default_rng(0)
    pose = np.tile(np.eye(4), (n, 1, 1))
    pose[:, :3, 3] = rng.normal(size=(n, 3))
    return GraspBatch(
        "allegro",
        tuple(f"j{i}" for i in range(J)),
        [f"obj{i}" for i in range(n)],
        np.ones(n),
        pose,
        rng.normal(size=(n, J)),
        extras={"energy": rng.random(n), "ok": rng.random(n) > 0.5},
        meta={"source": "test"},
    )


def test_round_trip(tmp_path):
    b = _batch()
    p = save_grasps(tmp_path / "a.grasps.safetensors", b)
    c = load_grasps(p)
    assert c.hand == b.hand and c.joint_names == b.joint_names and c.object_ids == b.object_ids
    np.testing.assert_array_equal(c.joints, b.joints)
    np.testing.assert_array_equal(c.root_pose, b.root_pose)
    np.testing.assert_array_equal(c.extras["energy"], b.extras["energy"])
    assert c.meta == {"source": "test"}
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file is left behind"


def test_batch_validates_shapes():
    with pytest.raises(DataFormatError, match="joints"):
        GraspBatch("h", ("a", "b"), ["o"], [1.0], np.eye(4)[None], np.zeros((1, 3)))
    with pytest.raises(DataFormatError, match="non-finite"):
        GraspBatch("h", ("a",), ["o"], [1.0], np.eye(4)[None], np.array([[np.nan]]))


def test_schema_version_is_checked(tmp_path):
    from safetensors.numpy import save

    b = _batch()
    data = save(
        {"root_pose": b.root_pose, "joints": b.joints, "object_scales": b.object_scales},
        metadata={
            "schema": "intermash.grasps",
            "schema_version": "99",
            "hand": "h",
            "joint_names": json.dumps(list(b.joint_names)),
            "object_ids": json.dumps(b.object_ids),
        },
    )
    p = tmp_path / "v99.grasps.safetensors"
    p.write_bytes(data)
    with pytest.raises(SchemaVersionError, match="99"):
        load_grasps(p)


def test_missing_field_and_garbage(tmp_path):
    from safetensors.numpy import save

    p = tmp_path / "x.grasps.safetensors"
    p.write_bytes(
        save(
            {"joints": np.zeros((1, 1))},
            metadata={
                "schema": "intermash.grasps",
                "schema_version": "1",
                "hand": "h",
                "joint_names": '["a"]',
                "object_ids": '["o"]',
            },
        )
    )
    with pytest.raises(DataFormatError, match="root_pose"):
        load_grasps(p)
    g = tmp_path / "garbage.grasps.safetensors"
    g.write_bytes(b"not a file at all")
    with pytest.raises(DataFormatError, match="not a readable"):
        load_grasps(g)


def test_concatenate_and_select():
    b = _batch(4)
    c = GraspBatch.concatenate([b.select([0, 1]), b.select([2, 3])])
    np.testing.assert_array_equal(c.joints, b.joints)
    assert c.object_ids == b.object_ids


def test_the_same_batch_gives_the_same_bytes_in_every_process(tmp_path):
    # safetensors keeps its header in a hash map whose order changes per process: without the canonical header,
    # the same grasps had a different sha256 on every run (and `data pack` checksums with them)
    import subprocess
    import sys

    tests = str(Path(__file__).resolve().parents[1])
    code = (
        f"import sys; sys.path.insert(0, {tests!r}); from core.test_grasp_file import _batch; "
        "from intermash_core import save_grasps; save_grasps(sys.argv[1], _batch())"
    )
    paths = [tmp_path / f"{k}.grasps.safetensors" for k in range(4)]
    for p in paths:
        subprocess.run([sys.executable, "-c", code, str(p)], check=True, timeout=120)
    data = [p.read_bytes() for p in paths]
    assert all(d == data[0] for d in data[1:]), "the bytes differ between processes"
    assert load_grasps(paths[0]).meta == {"source": "test"}
