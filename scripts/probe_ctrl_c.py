"""Send Ctrl-C (SIGINT to the process group) to ``intermash eval`` at evenly spaced moments of its start-up.

Prints one row per try: the delay, the exit code, the grasps evaluated before it stopped, and whether anything
printed a traceback. Every row should read exit code 130 and no traceback (docs/reliability.md, "Interruption").

    python scripts/probe_ctrl_c.py --start 0.5 --stop 9 --tries 30 [--load]

``--load`` keeps one extra core busy (a second job on a 2-core machine), which stretches start-up the way a
loaded test run does. Uses 12 grasps of the shipped dataset (barrett, 3 train objects) in a temporary folder.
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from intermash_core import load_grasps, save_grasps
from intermash_core.dataset import default_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--start", type=float, default=0.5, help="first delay (s)")
    ap.add_argument("--stop", type=float, default=9.0, help="last delay (s)")
    ap.add_argument("--tries", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--load", action="store_true", help="keep one more core busy meanwhile")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="probe-ctrl-c-"))
    g = load_grasps(default_dataset() / "barrett" / "grasps.grasps.safetensors")
    objs = sorted(set(g.object_ids))[:3]
    idx = [i for o in objs for i in np.flatnonzero(np.asarray(g.object_ids) == o)[:4]]
    gf = save_grasps(tmp / "g.grasps.safetensors", g.select(np.asarray(idx)))
    exe = str(Path(sys.executable).with_name("intermash"))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.load else None
    counts = collections.Counter()
    try:
        print("delay_s  exit  evaluated  traceback")
        for k in range(args.tries):
            delay = args.start + (args.stop - args.start) * k / max(1, args.tries - 1)
            out = tmp / "out"
            shutil.rmtree(out, ignore_errors=True)
            cmd = [
                exe,
                "eval",
                str(gf),
                "--protocol",
                "dro",
                "--workers",
                str(args.workers),
                "--out",
                str(out),
            ]
            p = subprocess.Popen(
                cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
            )
            time.sleep(delay)
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            _, err = p.communicate()
            try:  # nothing of the try may outlive it
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            rows = out / "results.jsonl"
            n = len(rows.read_text().splitlines()) if rows.is_file() else 0
            tb = b"Traceback" in err
            counts[(p.returncode, tb)] += 1
            print(f"{delay:7.2f}  {p.returncode:4d}  {n:9d}  {'yes' if tb else 'no'}")
    finally:
        if burner is not None:
            burner.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    print("summary (exit code, traceback): count:", dict(counts))


if __name__ == "__main__":
    main()
