"""One test per finding of the bad-input review (issue "Output folders that cannot mix runs, validated specs and
inputs, and no tracebacks for user mistakes"), named after it. Each drives the real command or loader with the
input the review used and checks the outcome: refused with a message naming the file, field or option, exit code
1 or 2, and nothing already written changed.

Findings covered elsewhere: Ctrl-C during a multi-worker eval (one line, exit 130, no worker traceback) and
kill-and-resume in ``test_kill_resume.py``; remeshing the ContactDB meshes and YCB decompositions in
``tests/data/test_objects.py``; bad meshes reported at once / ``skip_bad`` in ``tests/data/test_synthesis.py``;
MJCF line numbers in ``tests/hands/test_descriptions.py``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from intermash_core import create, load_grasps, save_grasps
from intermash_core.cli import main

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"


def _digest(folder: Path) -> dict[str, str]:
    """sha256 of every file below ``folder`` (the lock file aside)."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".intermash.lock"
    }


def _cli(args, capsys) -> tuple[int, str]:
    capsys.readouterr()
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out + out.err


@pytest.fixture(scope="module")
def grasps_file(tmp_path_factory):
    """6 shipped barrett grasps on 2 primitives, and a mesh folder holding those 2 primitives."""
    if not (DATASET / "barrett" / "grasps.grasps.safetensors").is_file():
        pytest.skip(f"the shipped dataset is missing at {DATASET}")
    d = tmp_path_factory.mktemp("findings")
    g = load_grasps(DATASET / "barrett" / "grasps.grasps.safetensors")
    objs = sorted(set(g.object_ids))[:2]
    idx = np.asarray([i for o in objs for i in np.flatnonzero(np.asarray(g.object_ids) == o)[:3]])
    gf = save_grasps(d / "g.grasps.safetensors", g.select(idx))
    prims = create("object_sets", "primitives")
    meshes = d / "meshes"
    meshes.mkdir()
    for o in objs:
        prims[o].to_trimesh().export(meshes / f"{o}.stl")
    return gf, meshes, objs


# ------------------------------------------------------------------------------- silent wrong results: eval


def test_eval_run_identity_covers_the_object_meshes(grasps_file, tmp_path, capsys):
    """`--objects` with other meshes under the same ids must not reuse results computed on the first ones."""
    gf, meshes, objs = grasps_file
    out = tmp_path / "run"
    assert _cli(["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out], capsys)[0] == 0
    other = tmp_path / "other"
    shutil.copytree(meshes, other)
    m = trimesh.load(other / f"{objs[0]}.stl")
    m.apply_scale(1.2)
    m.export(other / f"{objs[0]}.stl")
    before = _digest(out)
    rc, msg = _cli(["eval", gf, "--protocol", "geometric", "--objects", other, "--out", out], capsys)
    assert rc != 0 and "object_meshes" in msg and objs[0] in msg and str(out) in msg, msg
    assert _digest(out) == before, "a refused run changes nothing"


def test_eval_geometric_run_into_a_dro_folder_is_refused(grasps_file, tmp_path, capsys):
    gf, meshes, _ = grasps_file
    out = tmp_path / "run"
    assert _cli(["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out], capsys)[0] == 0
    before = _digest(out)
    rc, msg = _cli(
        ["eval", gf, "--protocol", "dro", "--workers", "0", "--objects", meshes, "--out", out], capsys
    )
    assert rc != 0 and ("evaluator" in msg or "protocol" in msg), msg
    # the refused run wrote nothing: results.jsonl, summary.json, run.json and eval_config.json are as they were
    assert _digest(out) == before


def test_eval_refused_run_leaves_eval_config_untouched(grasps_file, tmp_path, capsys):
    gf, meshes, _ = grasps_file
    out = tmp_path / "run"
    assert _cli(["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out], capsys)[0] == 0
    before = _digest(out)
    rc, msg = _cli(
        ["eval", gf, "--protocol", "geometric", "--seed", "7", "--objects", meshes, "--out", out], capsys
    )
    assert rc != 0 and "seed" in msg, msg
    assert _digest(out) == before


def test_results_jsonl_a_second_run_is_refused_while_the_first_holds_the_lock(grasps_file, tmp_path, capsys):

    import subprocess
    import sys

    gf, meshes, _ = grasps_file
    out = tmp_path / "run"
    # another process holds the folder, as a running eval would (the lock is re-entrant within one process)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom intermash_core.files import folder_lock\n"
            f"with folder_lock({str(out)!r}, 'a test'):\n    print('held', flush=True)\n    time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        rc, msg = _cli(["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out], capsys)
    finally:
        holder.kill()
        holder.wait()
    assert rc != 0 and str(holder.pid) in msg, msg
    assert not (out / "results.jsonl").exists()
    # the lock is released with its holder: the same run now goes through
    assert _cli(["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out], capsys)[0] == 0


def test_results_jsonl_a_torn_last_line_is_dropped_on_resume(grasps_file, tmp_path, capsys):
    gf, meshes, _ = grasps_file
    out = tmp_path / "run"
    args = ["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", out]
    assert _cli(args, capsys)[0] == 0
    results = out / "results.jsonl"
    full = results.read_text().splitlines()
    # a crash in the middle of writing row 4: rows 0-3 whole, half of row 4 without its newline
    results.write_text("\n".join(full[:4]) + "\n" + full[4][: len(full[4]) // 2])
    assert _cli(args, capsys)[0] == 0
    rows = [json.loads(x) for x in results.read_text().splitlines()]  # every line parses
    assert sorted(r["index"] for r in rows) == list(range(len(full))), "each grasp once, none lost"
    assert rows[:4] == [json.loads(x) for x in full[:4]]


# ----------------------------------------------------------------------------- silent wrong results: encode


@pytest.fixture(scope="module")
def encoded(grasps_file, tmp_path_factory):
    gf, _, _ = grasps_file
    d = tmp_path_factory.mktemp("enc")
    src = d / "src"
    src.mkdir()
    save_grasps(src / "barrett.grasps.safetensors", load_grasps(gf).select(np.arange(3)))
    out = d / "tok"
    assert main(["encode", "--data", str(src), "--out", str(out), "--shard-size", "2"]) == 0
    return src, out


def test_encode_with_another_shard_size_is_refused(encoded, capsys):
    src, out = encoded
    before = _digest(out)
    rc, msg = _cli(["encode", "--data", src, "--out", out, "--shard-size", "3"], capsys)
    assert rc != 0 and "shard" in msg, msg
    assert _digest(out) == before, "no overlapping shards, encode_config.yaml unchanged"


def test_encode_with_another_representation_is_refused(encoded, capsys):
    src, out = encoded
    before = _digest(out)
    rc, msg = _cli(
        ["encode", "--data", src, "--out", out, "--shard-size", "2", "--representation", "bps"], capsys
    )
    assert rc != 0 and "representation" in msg and "already_done" not in msg, msg
    assert _digest(out) == before


# -------------------------------------------------------------------------------- invalid inputs refused


def test_a_root_pose_that_is_not_a_rotation_is_refused(grasps_file, tmp_path):
    from intermash_core.errors import DataFormatError

    g = load_grasps(grasps_file[0])
    bad = g.root_pose.copy()
    bad[2, :3, :3] = 0.0  # what a zero 6-D rotation becomes
    with pytest.raises(DataFormatError, match=r"root_pose\[2\].*all zeros"):
        save_grasps(tmp_path / "bad.grasps.safetensors", dataclass_replace(g, root_pose=bad))
    shear = g.root_pose.copy()
    shear[1, :3, :3] = shear[1, :3, :3] @ np.array([[1, 0.2, 0], [0, 1, 0], [0, 0, 1.0]])  # not orthonormal
    with pytest.raises(DataFormatError, match=r"root_pose\[1\]"):
        save_grasps(tmp_path / "bad2.grasps.safetensors", dataclass_replace(g, root_pose=shear))


def dataclass_replace(g, **kw):
    import dataclasses

    return dataclasses.replace(g, **kw)


def test_a_multidex_row_with_a_zero_6d_rotation_is_refused(tmp_path):
    from intermash_core.errors import DataFormatError
    from tests.data.test_formats import write_multidex_file

    p = tmp_path / "m.pt"
    write_multidex_file(p, n=3)
    d = torch.load(p, weights_only=False)
    q = d["metadata"][1][0].clone()
    q[3:9] = 0.0
    d["metadata"][1] = (q, *d["metadata"][1][1:])
    torch.save(d, p)
    with pytest.raises(DataFormatError, match="row 1|metadata\\[1\\]"):
        create("grasp_formats", "multidex").read(p)


def test_a_cmap_contact_map_of_the_wrong_length_is_refused(tmp_path):
    from intermash_core.errors import DataFormatError
    from tests.data.test_formats import write_multidex_file

    p = tmp_path / "c.pt"
    write_multidex_file(p, n=3, cmap=True)
    d = torch.load(p, weights_only=False)
    d["metadata"][2] = (torch.rand(100, 1), *d["metadata"][2][1:])
    torch.save(d, p)
    with pytest.raises(DataFormatError, match="2048") as e:
        create("grasp_formats", "cmap").read(p)
    assert "2" in str(e.value) and str(p) in str(e.value)


def _copy_hand(name: str, dst: Path) -> Path:
    src = REPO / "hands" / name
    shutil.copytree(src, dst / name)
    return dst / name / "hand.yaml"


def test_hand_mesh_with_zero_scale_is_refused(tmp_path, capsys):
    urdf = tmp_path / "h" / "barrett.urdf"
    shutil.copytree(REPO / "hands" / "barrett", tmp_path / "h")
    text = urdf.read_text()
    assert 'scale="' in text or "<mesh filename=" in text
    import re

    text, n = re.subn(
        r'<mesh filename="([^"]+)"( scale="[^"]*")?', r'<mesh filename="\1" scale="0 0 0"', text, count=1
    )
    assert n == 1
    urdf.write_text(text)
    rc, msg = _cli(["hand", "add", urdf, "--name", "zero_scale", "--out", tmp_path / "out"], capsys)
    assert rc != 0 and "scale" in msg and "barrett.urdf" in msg, msg
    assert not (tmp_path / "out" / "zero_scale").exists()


@pytest.mark.parametrize("value", ["NaN", "up"])
def test_hand_check_refuses_a_bad_palm_normal(tmp_path, capsys, value):
    import yaml

    manifest = _copy_hand("barrett", tmp_path)
    m = yaml.safe_load(manifest.read_text())
    m["palm_normal"] = value if value == "up" else [float("nan"), 0.0, 1.0]
    manifest.write_text(yaml.safe_dump(m))
    rc, msg = _cli(["hand", "check", manifest], capsys)
    assert rc in (1, 2) and "palm_normal" in msg and "Traceback" not in msg, msg


@pytest.mark.parametrize(
    "text,key",
    [
        ("{stifness: 100}", "stifness"),
        ("{timestep: fast}", "timestep"),
        ("{timestep: -0.005}", "timestep"),
    ],
)
def test_protocol_spec_is_validated_before_anything_runs(tmp_path, text, key):
    import yaml

    from intermash_core.errors import ConfigError
    from intermash_sapien.spec import SPEC_DIR, load_spec

    spec = yaml.safe_load((SPEC_DIR / "dro.yaml").read_text())
    bad = yaml.safe_load(text)
    k, v = next(iter(bad.items()))
    # put the key where the real one lives (top level or a section holding it)
    section = next((s for s, sub in spec.items() if isinstance(sub, dict) and key in sub), None)
    (spec[section] if section else spec)[k] = v
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(spec))
    with pytest.raises(ConfigError) as e:
        load_spec(str(p))
    assert key in str(e.value) and str(p) in str(e.value), str(e.value)


# ------------------------------------------------------------------- clear errors instead of tracebacks


def test_output_paths_are_checked_before_the_work(grasps_file, tmp_path, capsys):
    gf, meshes, _ = grasps_file
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        cases = [
            (["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", a_file], "file.txt"),
            (["ik", gf, "--out", tmp_path], str(tmp_path)),
        ]
        if os.geteuid() != 0:  # root writes anywhere: the unwritable cases only mean something for a user
            cases += [
                (["eval", gf, "--protocol", "geometric", "--objects", meshes, "--out", locked / "r"], "ro"),
                (
                    [
                        "hand",
                        "add",
                        REPO / "hands/barrett/barrett.urdf",
                        "--name",
                        "x",
                        "--out",
                        locked / "s",
                    ],
                    "ro",
                ),
            ]
        for args, named in cases:
            rc, msg = _cli(args, capsys)
            assert rc in (1, 2) and named in msg and "Traceback" not in msg, (args, msg)
    finally:
        locked.chmod(stat.S_IRWXU)
    assert a_file.read_text() == "x"


def test_data_export_out_folder_gets_a_file_named_after_the_format(grasps_file, tmp_path, capsys):
    gf, _, _ = grasps_file
    rc, msg = _cli(["data", "export", "dro", gf, "--out", f"{tmp_path / 'exported'}/"], capsys)
    assert rc == 0, msg
    assert (tmp_path / "exported").is_dir() and (tmp_path / "exported" / "dro.pt").is_file()
    existing = tmp_path / "existing"
    existing.mkdir()
    assert _cli(["data", "export", "dro", gf, "--out", existing], capsys)[0] == 0
    assert (existing / "dro.pt").is_file()


@pytest.mark.parametrize(
    "args,named",
    [
        (["encode", "--data", "{g}", "--out", "{t}/o", "n_anchors=-5"], "n_anchors"),
        (["encode", "--data", "{g}", "--out", "{t}/o", "--shard-size", "0"], "--shard-size"),
        (["encode", "--data", "{g}", "--out", "{t}/o", "--shard-size", "-2"], "--shard-size"),
        (["ik", "{g}", "--out", "{t}/x.grasps.safetensors", "--batch-size", "0"], "--batch-size"),
        (["ik", "{g}", "--out", "{t}/x.grasps.safetensors", "--iterations", "-1"], "--iterations"),
        (["ik", "{g}", "--out", "{t}/x.grasps.safetensors", "--device", "banana"], "banana"),
        (["data", "synth", "--hand", "barrett", "--per-object", "0", "--out", "{t}/s"], "per_object"),
        (["data", "synth", "--hand", "barrett", "--per-object", "-1", "--out", "{t}/s"], "per_object"),
        (["data", "synth", "--hand", "barrett", "--out", "{t}/s", "workers=-3"], "workers"),
        (["data", "synth", "--hand", "barrett", "--out", "{t}/s", "max_objects=0"], "max_objects"),
    ],
)
def test_unchecked_numbers_are_errors_naming_the_option(grasps_file, tmp_path, capsys, args, named):
    a = [x.format(g=grasps_file[0], t=tmp_path) for x in args]
    rc, msg = _cli(a, capsys)
    assert rc in (1, 2) and named in msg and "Traceback" not in msg, msg
    assert not (tmp_path / "o").exists() and not (tmp_path / "s").exists(), "nothing written"


@pytest.mark.skipif(torch.cuda.is_available(), reason="the check is for a CPU-only torch")
def test_ik_device_cuda_on_a_cpu_only_torch_is_an_error(grasps_file, tmp_path, capsys):
    rc, msg = _cli(
        ["ik", grasps_file[0], "--out", tmp_path / "x.grasps.safetensors", "--device", "cuda"], capsys
    )
    assert rc in (1, 2) and "cuda" in msg.lower() and "--device cpu" in msg, msg


@pytest.mark.parametrize("protocol", ["dro", "geometric"])
def test_eval_with_the_wrong_joint_count_names_the_counts_and_the_first_difference(
    grasps_file, tmp_path, capsys, protocol
):
    gf, meshes, _ = grasps_file
    rc, msg = _cli(
        [
            "eval",
            gf,
            "--hand",
            "shadow",
            "--protocol",
            protocol,
            "--objects",
            meshes,
            "--out",
            tmp_path / "r",
        ],
        capsys,
    )
    assert rc in (1, 2) and "Traceback" not in msg, msg
    assert "8 joints" in msg and "24" in msg and "first difference" in msg and "bh_j32_joint" in msg, msg
    assert not (tmp_path / "r" / "results.jsonl").exists()


def test_eval_objects_missing_path_says_the_path_does_not_exist(grasps_file, tmp_path, capsys):
    rc, msg = _cli(
        ["eval", grasps_file[0], "--objects", tmp_path / "missing", "--out", tmp_path / "r"], capsys
    )
    assert rc in (1, 2) and "does not exist" in msg and str(tmp_path / "missing") in msg, msg
    assert "not registered" not in msg


# ------------------------------------------------------------------------------------------------- also


def test_files_written_atomically_follow_the_umask(tmp_path):
    from intermash_core.files import append_jsonl, atomic_write_text

    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        append_jsonl(tmp_path / "r.jsonl", [{"index": 0}])
    finally:
        os.umask(old)
    for name in ("a.json", "r.jsonl"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640, name
