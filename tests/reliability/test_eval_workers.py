"""[Reliability] evaluation workers under SIGTERM and at start-up (issue 28).

Found: SIGTERM to the ``intermash eval`` parent left its workers printing ``BrokenPipeError`` tracebacks (they
answered a parent that was gone), and a spawned worker that died before start-up hung its parent for over 10
minutes (multiprocessing writes a spawn's arguments, here the hand with its meshes, while the parent still holds
the pipe's read end: a dead child never unblocks that write). Each test runs the real command in a process of
its own, with a timeout, so that the old hang fails the test instead of stalling the suite.
"""

from __future__ import annotations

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

_DIE_AT_START = """
import os
import sys

if os.environ.get("TEST_EVAL_DIE_AT_START") and "spawn_main" in " ".join(sys.orig_argv):
    os._exit(3)  # a spawned worker that dies before it has read anything from its parent
"""


def _grasps(tmp_path: Path, n: int) -> Path:
    src = DATASET / "allegro" / "grasps.grasps.safetensors"
    if not src.is_file():
        pytest.skip(f"the shipped dataset is missing at {DATASET}")
    return save_grasps(tmp_path / "g.grasps.safetensors", load_grasps(src).select(np.arange(n)))


def _intermash(*args) -> list[str]:
    return [sys.executable, "-m", "intermash_core.cli", *[str(a) for a in args]]


def test_a_worker_that_dies_before_start_up_is_an_error_within_seconds(tmp_path):
    """Before: the parent hung (over 10 minutes) in a pipe write, the worker a zombie."""
    gf = _grasps(tmp_path, 2)
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_DIE_AT_START)
    env = {**os.environ, "TEST_EVAL_DIE_AT_START": "1"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    t = time.monotonic()
    r = subprocess.run(
        _intermash("eval", gf, "--protocol", "dro", "--workers", "1", "--out", tmp_path / "ev"),
        capture_output=True,
        text=True,
        env=env,
        timeout=180,
        cwd=REPO,
    )
    took = time.monotonic() - t
    assert r.returncode != 0 and "died while it started" in r.stderr and "workers=0" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert took < 90, f"the dead worker was noticed only after {took:.0f} s"


def test_sigterm_to_eval_leaves_no_worker_traceback(tmp_path):
    """Before: the workers of a parent killed by SIGTERM printed BrokenPipeError tracebacks."""
    gf = _grasps(tmp_path, 12)
    out = tmp_path / "ev"
    p = subprocess.Popen(
        _intermash("eval", gf, "--protocol", "dro", "--workers", "2", "--out", out),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    rows = out / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and p.poll() is None:
        if rows.is_file() and rows.read_text().count("\n") >= 1:
            break  # the workers are at work: each holds a grasp
        time.sleep(0.2)
    assert p.poll() is None, "the evaluation ended before it could be interrupted"
    p.send_signal(signal.SIGTERM)
    # the orphaned workers hold the stderr pipe until they exit: communicate() waits for them too
    _, err = p.communicate(timeout=180)
    assert p.returncode == -signal.SIGTERM
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
