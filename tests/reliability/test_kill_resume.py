"""Kill-and-resume: `intermash eval`, `intermash encode` and `intermash data synth` are interrupted at random
points several times (SIGKILL of the main process, and SIGINT of the whole process group as Ctrl-C sends it),
then run to the end; the final outputs must equal an uninterrupted run, with no duplicate and no lost rows.

The kill times are drawn from a seeded generator over the span of the uninterrupted run, so some kills land in
start-up, some while a row or shard is being written and some between two of them. The default suite kills eval twice
(once per signal); the ``slow`` variants kill six times, and synth and encode too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from intermash_core import load_grasps, save_grasps

REPO = Path(__file__).resolve().parents[2]
DATASET = REPO / "data" / "intermash-synth-v1"
INTERMASH = str(Path(sys.executable).with_name("intermash"))


def _env():
    # one thread per process (the machine has 2 cores; the test's processes must not fight over them)
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _run(cmd, timeout=600):
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(cmd)}\n{r.stderr[-3000:]}"
    return time.perf_counter() - t0, r


def interrupt_repeatedly(
    cmd,
    span_s: float,
    kills: int,
    seed: int,
    progress,
    first=signal.SIGKILL,
    window=(0.1, 0.95),
    kill_when=None,
) -> list[dict]:
    """Start ``cmd`` ``kills`` times, each time killing it at a random moment in ``window * span_s``.

    With ``kill_when`` (a predicate on the progress made by this attempt), the kill instead comes the moment it
    holds, polled every 20 ms: a kill that must land mid-run then does not depend on how fast this attempt runs
    against the reference (a reference run that paid for cold caches or shared its cores runs slower).

    The signals alternate, starting with ``first``: SIGINT sent to the process group (what Ctrl-C does) and
    SIGKILL of the main process (a crash, an OOM kill, a pulled plug). Returns what each attempt saw: the signal, the exit code, the
    progress (``progress()``) before and after it and its stderr tail.
    """
    rng = np.random.default_rng(seed)
    log = []
    for k in range(kills):
        other = signal.SIGINT if first == signal.SIGKILL else signal.SIGKILL
        sig = first if k % 2 == 0 else other
        delay = float(rng.uniform(*window)) * span_s
        before = progress()
        proc = subprocess.Popen(
            cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )
        if kill_when is None:
            try:
                proc.wait(timeout=delay)
                due = False
            except subprocess.TimeoutExpired:
                due = True
        else:
            t0 = time.perf_counter()
            while proc.poll() is None and not kill_when(before, progress()):
                time.sleep(0.02)
            due = proc.poll() is None
            delay = time.perf_counter() - t0
        if due:
            if sig == signal.SIGINT:
                os.killpg(proc.pid, signal.SIGINT)
            else:
                proc.kill()
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            try:  # nothing of the attempt may outlive it (orphaned workers would skew the next attempt)
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        log.append(
            {
                "signal": sig.name,
                "delay_s": round(delay, 2),
                "rc": proc.returncode,
                "before": before,
                "after": progress(),
                "stderr": err.decode(errors="replace")[-600:],
            }
        )
        if proc.returncode == 0:  # it finished before the kill: later attempts would only resume a done run
            break
    return log


def _check_interrupts(log):
    for a in log:
        if a["signal"] == "SIGINT" and a["rc"] != 0:
            # Ctrl-C: one line and exit 130, never a traceback (from the main process or from a worker)
            assert a["rc"] == 130, f"Ctrl-C gave exit code {a['rc']}, not 130: {a}\n{a['stderr']}"
            assert "Traceback" not in a["stderr"], a["stderr"]
    assert any(a["rc"] != 0 for a in log), f"no attempt was interrupted: {log}"


def _rows(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()] if path.is_file() else []


def _strip_timing(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "timing_s"}


# ----------------------------------------------------------------------------------------------------- eval


@pytest.fixture(scope="module")
def eval_case(tmp_path_factory):
    """12 shipped barrett grasps on 3 train objects, and an uninterrupted ``eval`` run of them."""
    if not (DATASET / "barrett" / "grasps.grasps.safetensors").is_file():
        pytest.skip(f"the shipped dataset is missing at {DATASET}")
    d = tmp_path_factory.mktemp("eval")
    g = load_grasps(DATASET / "barrett" / "grasps.grasps.safetensors")
    objs = sorted(set(g.object_ids))[:3]
    idx = [i for o in objs for i in np.flatnonzero(np.asarray(g.object_ids) == o)[:4]]
    gf = save_grasps(d / "g.grasps.safetensors", g.select(np.asarray(idx)))
    # two worker processes: Ctrl-C must stop both without their tracebacks
    cmd = [INTERMASH, "eval", str(gf), "--protocol", "dro", "--workers", "2", "--json"]
    span, _ = _run(cmd + ["--out", str(d / "reference")])
    return cmd, d, span, _rows(d / "reference" / "results.jsonl")


@pytest.mark.sapien
@pytest.mark.parametrize("kills", [2, pytest.param(6, marks=pytest.mark.slow)])
def test_eval_killed_repeatedly_equals_an_uninterrupted_run(eval_case, tmp_path, kills):
    cmd, _, span, reference = eval_case
    out = tmp_path / "run"
    results = out / "results.jsonl"
    log = interrupt_repeatedly(
        cmd + ["--out", str(out)],
        span,
        kills,
        seed=kills,
        progress=lambda: len(_rows(results)),
        # the reference may have paid for cold caches: keep the first kill well inside a faster attempt
        window=(0.1, 0.6) if kills == 2 else (0.1, 0.95),
    )
    _check_interrupts(log)
    before = _rows(results)
    _run(cmd + ["--out", str(out)])
    rows = _rows(results)
    assert sorted(r["index"] for r in rows) == list(range(len(reference))), "every grasp exactly once"
    assert rows[: len(before)] == before, "finished grasps are kept, not simulated again"
    want = {r["index"]: _strip_timing(r) for r in reference}
    assert {r["index"]: _strip_timing(r) for r in rows} == want
    summary, ref_summary = (
        json.loads((f / "summary.json").read_text()) for f in (out, eval_case[1] / "reference")
    )
    summary.pop("timing"), ref_summary.pop("timing")  # wall-clock seconds: the only fields that may differ
    assert summary["n"] == len(reference) and summary == ref_summary


# --------------------------------------------------------------------------------------------------- encode


@pytest.fixture(scope="module")
def encode_case(tmp_path_factory):
    """8 shipped grasps of two hands, and an uninterrupted ``encode`` of them (shards of 2)."""
    if not (DATASET / "allegro" / "grasps.grasps.safetensors").is_file():
        pytest.skip(f"the shipped dataset is missing at {DATASET}")
    d = tmp_path_factory.mktemp("encode")
    src = d / "grasps"
    src.mkdir()
    for hand, n in (("allegro", 4), ("barrett", 4)):
        g = load_grasps(DATASET / hand / "grasps.grasps.safetensors")
        save_grasps(src / f"{hand}.grasps.safetensors", g.select(np.arange(0, 40, 40 // n)[:n]))
    cmd = [INTERMASH, "encode", "--data", str(src), "--shard-size", "2"]
    span, _ = _run(cmd + ["--out", str(d / "reference")])
    return cmd, d / "reference", span


def _shards(folder: Path) -> dict:
    from intermash_core.token_file import load_tokens

    return {
        p.relative_to(folder).as_posix(): load_tokens(p) for p in sorted(folder.rglob("*.tokens.safetensors"))
    }


# slow (both sizes): the default suite covers encode's resume in tests/data/test_tokens.py and kills eval and synth
@pytest.mark.parametrize(
    "kills", [pytest.param(2, marks=pytest.mark.slow), pytest.param(6, marks=pytest.mark.slow)]
)
def test_encode_killed_repeatedly_equals_an_uninterrupted_run(encode_case, tmp_path, kills):
    cmd, reference, span = encode_case
    out = tmp_path / "tok"
    log = interrupt_repeatedly(
        cmd + ["--out", str(out)],
        span,
        kills,
        seed=10 + kills,
        progress=lambda: len(list(out.rglob("*.tokens.safetensors"))),
    )
    _check_interrupts(log)
    _run(cmd + ["--out", str(out)])
    want, got = _shards(reference), _shards(out)
    assert sorted(got) == sorted(want), "the same shards, none lost, none extra"
    for name, ref in want.items():
        sh = got[name]
        assert sh.tokens.shape == ref.tokens.shape
        np.testing.assert_array_equal(sh.tokens.numpy(), ref.tokens.numpy(), err_msg=name)
        assert list(sh.grasp_index) == list(ref.grasp_index), name
    index, ref_index = (json.loads((f / "index.json").read_text()) for f in (out, reference))
    assert index["per_hand"] == ref_index["per_hand"] == {"allegro": 4, "barrett": 4}
    assert index["shards"] == ref_index["shards"]
    assert (out / "stats.json").read_text() == (reference / "stats.json").read_text()
    assert not list(out.rglob("*.tmp*")), "no temporary file is left behind"


# ---------------------------------------------------------------------------------------------- data synth


@pytest.fixture(scope="module")
def synth_case(tmp_path_factory):
    """Barrett on 4 train objects, one object per chunk, with the SAPIEN filter; an uninterrupted run."""
    d = tmp_path_factory.mktemp("synth")
    cmd = [
        INTERMASH,
        "data",
        "synth",
        "--hand",
        "barrett",
        "--per-object",
        "4",
        "max_objects=4",
        "batch_objects=1",
        "workers=0",
        "synthesis.iterations=120",
    ]
    span, _ = _run(cmd + ["--out", str(d / "reference")])
    return cmd, d / "reference", span


@pytest.mark.sapien
# slow (both sizes, ~25 s and more): the default suite covers synth's resume in tests/data/test_synthesis.py
# (test_synth_job_filters_and_resumes) and Ctrl-C / SIGKILL of a command in eval's default test above
@pytest.mark.parametrize(
    "kills", [pytest.param(1, marks=pytest.mark.slow), pytest.param(6, marks=pytest.mark.slow)]
)
def test_synth_killed_repeatedly_equals_an_uninterrupted_run(synth_case, tmp_path, kills):
    cmd, reference, span = synth_case
    out = tmp_path / "synth"
    log = interrupt_repeatedly(
        cmd + ["--out", str(out)],
        span,
        kills,
        seed=20 + kills,
        progress=lambda: len(list((out / "raw").glob("chunk_*.grasps.safetensors"))),
        first=signal.SIGINT,
        # a single kill must land mid-run however fast this attempt runs against the reference: Ctrl-C the
        # moment the first of the four chunks is on disk (the random-time kills are the slow variant's)
        kill_when=(lambda before, now: now >= 1) if kills == 1 else None,
    )
    _check_interrupts(log)
    _run(cmd + ["--out", str(out)])
    rels = ["grasps.grasps.safetensors"] + [
        p.relative_to(reference).as_posix() for p in sorted((reference / "raw").glob("*.grasps.safetensors"))
    ]
    assert len(rels) == 5
    for rel in rels:
        a, b = load_grasps(out / rel), load_grasps(reference / rel)
        assert len(a) == len(b), rel
        np.testing.assert_array_equal(a.joints, b.joints, err_msg=rel)
        np.testing.assert_array_equal(a.root_pose, b.root_pose, err_msg=rel)
        assert list(a.object_ids) == list(b.object_ids), rel
    s, ref = (json.loads((f / "summary.json").read_text()) for f in (out, reference))
    # the raw chunks above hold every candidate; how many pass the filter depends on the CPU's floating point
    assert ref["candidates"] == 16
    for k in ("candidates", "accepted", "success_before", "accepted_per_object", "diversity"):
        assert s[k] == ref[k] or (s[k] != s[k] and ref[k] != ref[k]), k  # NaN (one or no grasp) equals NaN
    for chunk in sorted((reference / "eval").glob("chunk_*")):
        rows = _rows(out / "eval" / chunk.name / "results.jsonl")
        ref_rows = _rows(chunk / "results.jsonl")
        assert sorted(r["index"] for r in rows) == sorted(r["index"] for r in ref_rows), chunk.name
        assert {r["index"]: _strip_timing(r) for r in rows} == {
            r["index"]: _strip_timing(r) for r in ref_rows
        }


# --------------------------------------------------------------------------------------------------- train


@pytest.fixture(scope="module")
def train_case(tmp_path_factory):
    """An encode folder of 32 allegro grasp-like poses (tiny preset training: a step every few tens of ms)."""
    from intermash_core.cli import main

    from ..generator.test_dit import _grasps

    d = tmp_path_factory.mktemp("train")
    save_grasps(d / "allegro.grasps.safetensors", _grasps())
    assert main(["encode", "--data", str(d / "allegro.grasps.safetensors"), "--out", str(d / "tok")]) == 0
    cmd = [INTERMASH, "train", "tiny", f"data=[{d / 'tok'}]", "max_steps=60", "checkpoint_every=5"]
    return cmd + ["holdout=0", "val_every=1000", "progress=false", "threads=1", "batch_size=8"]


def _train_step(run: Path) -> int:
    import torch

    if not (run / "last.ckpt").is_file():
        return 0
    try:
        return int(torch.load(run / "last.ckpt", map_location="cpu", weights_only=False)["global_step"])
    except Exception:  # being replaced at this moment
        return -1


def test_train_killed_mid_run_resumes_to_the_uninterrupted_runs_weights(train_case, tmp_path):
    """SIGKILL once a checkpoint exists (mid-run, mid-epoch), then Ctrl-C later: the rerun resumes from last.ckpt
    (not from step 0) and ends at max_steps with a readable, finite model.ckpt whose step is max_steps and whose
    weights are those of the same run never interrupted, to the bit (one machine, one thread)."""
    import torch

    from intermash_dit.generator import read_checkpoint

    run = tmp_path / "run"
    cmd = train_case + [f"out={run}"]
    log = interrupt_repeatedly(
        cmd, 60.0, 2, seed=5, progress=lambda: _train_step(run),
        kill_when=lambda before, now: now >= max(before, 0) + 10,
    )  # fmt: skip
    _check_interrupts(log)
    resumed_from = _train_step(run)
    assert 0 < resumed_from < 60, log
    _, r = _run(cmd)
    assert "Restoring states from the checkpoint path" in r.stderr + r.stdout  # resumed, not restarted
    assert json.loads(r.stdout[r.stdout.index("{") :])["steps"] == 60
    ck = read_checkpoint(run / "model.ckpt")  # validates the checksum and finiteness
    assert ck["train"]["step"] == 60
    assert all(bool(torch.isfinite(v).all()) for v in ck["weights"].values())
    metrics = (run / "logs" / "metrics.csv").read_text().splitlines()
    assert len(metrics) > 1
    _run(train_case + [f"out={tmp_path / 'whole'}"])
    assert ck["weights_sha256"] == read_checkpoint(tmp_path / "whole" / "model.ckpt")["weights_sha256"]


# --------------------------------------------------------------------------------------------------- refine


@pytest.fixture(scope="module")
def refine_case(tmp_path_factory):
    """Shipped barrett grasps (6 objects x 2), refined one object per batch; an uninterrupted run."""
    src = DATASET / "barrett" / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {src}")
    g = load_grasps(src)
    objs = sorted(set(g.object_ids))[:6]
    idx = np.concatenate([np.flatnonzero(np.asarray(g.object_ids) == o)[:2] for o in objs])
    d = tmp_path_factory.mktemp("refine")
    f = save_grasps(d / "in.grasps.safetensors", g.select(idx))
    cmd = [
        INTERMASH,
        "data",
        "refine",
        str(f),
        "iterations=60",
        "batch_objects=1",
        "synthesis.hand_points=512",
    ]
    ref = d / "reference.grasps.safetensors"
    span, _ = _run(cmd + ["--out", str(ref)])
    return cmd, span, load_grasps(ref)


@pytest.mark.slow  # 20-40 s (the default suite has the library-level reuse test, tests/data/test_refine.py)
def test_refine_killed_mid_run_resumes_its_finished_batches(refine_case, tmp_path):
    """SIGKILL once two of the six batches are kept, then Ctrl-C once more are: the batches stay beside the
    output (``.NAME.parts``) and the rerun refines only the rest, to the grasps of the uninterrupted run."""
    cmd, span, ref = refine_case
    out = tmp_path / "r.grasps.safetensors"
    parts = tmp_path / f".{out.name}.parts"

    def kept():
        return len(list(parts.glob("batch_*.npz")))

    log = interrupt_repeatedly(
        cmd + ["--out", str(out)],
        span,
        2,
        seed=7,
        progress=kept,
        kill_when=lambda before, now: now >= before + 2,
    )
    _check_interrupts(log)
    assert log[0]["rc"] == -signal.SIGKILL and log[0]["after"] >= 2, log
    assert not out.exists() and kept() >= 2, "the kept batches survive the kills; no partial output"
    _run(cmd + ["--out", str(out)])
    got = load_grasps(out)
    assert got.object_ids == ref.object_ids
    np.testing.assert_allclose(got.joints, ref.joints, atol=1e-9)
    np.testing.assert_allclose(got.root_pose, ref.root_pose, atol=1e-9)
    np.testing.assert_allclose(got.extras["E"], ref.extras["E"], atol=1e-9)
    assert not parts.exists(), "the finished run removes its batches"


# --------------------------------------------------------------------------------------------------- sample


@pytest.fixture(scope="module")
def sample_case(tokens, tmp_path_factory):
    """``intermash sample`` of the tiny checkpoint (2 grasps on each of 2 objects), and an uninterrupted run."""
    d = tmp_path_factory.mktemp("sample")
    cmd = [INTERMASH, "sample", "--ckpt", str(tokens / "run_a" / "model.ckpt"), "--hand", "allegro"]
    cmd += ["--num", "2", "--max-objects", "2", "--seed", "3"]
    ref = d / "reference.grasps.safetensors"
    span, _ = _run(cmd + ["--out", str(ref)])
    return cmd, span, load_grasps(ref)


@pytest.mark.slow  # 25-70 s: two interrupted starts and a full rerun
def test_sample_killed_then_rerun_equals_an_uninterrupted_run(sample_case, tmp_path):
    """SIGKILL and Ctrl-C during `sample`: no grasp file, or a complete one (written atomically); Ctrl-C exits 130
    without a traceback; the rerun writes the grasps of the uninterrupted run."""
    cmd, span, ref = sample_case
    out = tmp_path / "s.grasps.safetensors"
    # early in the span: the reference run paid for cold caches, so a later kill may come after a warm run's end
    log = interrupt_repeatedly(
        cmd + ["--out", str(out)], span, 2, seed=5, progress=out.is_file, window=(0.05, 0.4)
    )
    _check_interrupts(log)
    if out.is_file():  # a kill after the rename: the file is whole
        assert len(load_grasps(out)) == len(ref)
    _run(cmd + ["--out", str(out)])
    got = load_grasps(out)
    assert got.object_ids == ref.object_ids
    np.testing.assert_allclose(got.joints, ref.joints, atol=1e-9)
    np.testing.assert_allclose(got.root_pose, ref.root_pose, atol=1e-9)


# ---------------------------------------------------------------------------------------------------- adapt


@pytest.mark.slow  # 2-4 minutes: a tiny adapt round killed twice mid-stage, then finished
@pytest.mark.sapien
def test_adapt_killed_mid_stage_resumes_at_that_stage(tmp_path):
    """SIGKILL of `intermash adapt` once the refine stage has finished (so in the filter, or later), then Ctrl-C
    in a later stage: the stages that finished are not redone (their outputs keep their bytes and times), the
    rerun completes the round, and its model, dataset and report are whole."""
    from intermash_core.dataset import open_dataset
    from intermash_pipeline.quickstart import default_checkpoint

    ck = default_checkpoint()
    if not ck.is_file():
        pytest.skip(f"the shipped checkpoint {ck} is not built")
    out = tmp_path / "adapt"
    tiny = ["candidates=3", "train_objects=3", "refine_iterations=10", "finetune_steps=2", "batch_size=8"]
    tiny += ["test_samples=2", "test_objects=1", "workers=0", "replay=0", "rounds=1"]
    cmd = [INTERMASH, "adapt", "allegro_left", *tiny, "--ckpt", str(ck), "--out", str(out)]
    rd = out / "rounds" / "r00"

    def finished():
        f = rd / "times.json"
        try:
            return sorted(json.loads(f.read_text())) if f.is_file() else []
        except json.JSONDecodeError:  # mid-replace: the next poll reads it
            return []

    log = interrupt_repeatedly(
        cmd,
        600,
        2,
        seed=11,
        progress=finished,
        # first kill: refine done; second: one more stage done since that attempt began
        kill_when=lambda before, now: len(now) > len(before) and ("refine" in now),
    )
    _check_interrupts(log)
    assert log[0]["rc"] == -signal.SIGKILL and "refine" in log[0]["after"], log
    assert not (out / "model.ckpt").exists(), "no round finished, so no model is installed"
    refined = rd / "refined.grasps.safetensors"
    stamp, before = refined.stat().st_mtime_ns, json.loads((rd / "times.json").read_text())
    _run(cmd)
    after = json.loads((rd / "times.json").read_text())
    assert refined.stat().st_mtime_ns == stamp, "the finished refine stage was not redone"
    assert {k: after[k] for k in before} == before, "the finished stages keep their times"
    assert set(after) >= {"sample", "refine", "filter", "accept", "tokens", "measure"}
    rep = json.loads((out / "report.json").read_text())
    assert [r["round"] for r in rep["rounds"]] == [0]
    assert open_dataset(out / "dataset").manifest["hands"]["allegro_left"]["candidates"] == 9
    import torch

    assert "allegro_left" in torch.load(out / "model.ckpt", map_location="cpu", weights_only=True)["hands"]
