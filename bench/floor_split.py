"""Where an experiment's arms lose against their bank floor: IK residual, deep grasps, and holding.

    python bench/floor_split.py runs/exp/single-hand-cpu [--json PATH]

Reads a finished (or partly finished) ``intermash experiment ... --floor`` folder: for every arm, evaluated hand
and seed with a bank floor, the arm's samples (``arms/ARM[/seedK]/eval/HAND.grasps.safetensors`` and its
``dro`` results) and the floor's (``floors/REP/HAND-*/seedK/``). Per row it gives, for the arm and for the
floor:

* ``ik_residual_mm``: the mean IK residual of the samples (``extras.ik_residual_m``: how far the hand solved by
  the IK stays from the decoded representation; the floor's is what representation and IK lose on real grasps);
* ``valid``: the fraction the penetration rule lets through (``metrics.penetration_valid`` of each ``dro``
  result; a grasp deeper than ``success.max_penetration_mm`` fails unsimulated);
* ``held``: the success rate among the valid ones; ``success`` = ``valid`` x ``held``.

and splits ``success(arm) - success(floor)`` into ``from_valid`` = (valid_arm - valid_floor) x held_floor and
``from_held`` = valid_arm x (held_arm - held_floor), which add up to it exactly. Nothing is simulated: the
numbers come from the files the experiment wrote.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from common import print_table, write_json  # the script's folder is on sys.path

from intermash_core import load_grasps
from intermash_core.errors import UsageError
from intermash_core.files import read_jsonl
from intermash_pipeline.experiments import EXPERIMENTS, IDENTITY_FILE, _arm_dir


def _stats(res_dir: Path, hand: str) -> dict | None:
    """IK residual, valid fraction, held-among-valid and success of one evaluation folder (``None``: missing)."""
    grasps, results = res_dir / f"{hand}.grasps.safetensors", res_dir / f"{hand}.eval_dro" / "results.jsonl"
    if not (grasps.is_file() and results.is_file() and (res_dir / f"{hand}.json").is_file()):
        return None
    extras = load_grasps(grasps).extras
    if "ik_residual_m" not in extras:
        raise UsageError(
            f"{grasps}: no 'extras.ik_residual_m' (written by `intermash sample` since 2026-12-18)"
        )
    rows = list(read_jsonl(results))
    valid = np.array([r["metrics"].get("penetration_valid", 1.0) > 0.5 for r in rows])
    ok = np.array([bool(r["success"]) for r in rows])
    return {
        "grasps": len(rows),
        "ik_residual_mm": float(np.mean(extras["ik_residual_m"]) * 1000.0),
        "valid": float(valid.mean()),
        "held": float(ok[valid].mean()) if valid.any() else float("nan"),
        "success": float(ok.mean()),
    }


def split(out: Path) -> list[dict]:
    """One row per arm, evaluated hand and seed that has both its evaluation and its bank floor in ``out``."""
    ident = out / IDENTITY_FILE
    if not ident.is_file():
        raise UsageError(f"{out}: no {IDENTITY_FILE}; name an `intermash experiment` output folder")
    name = json.loads(ident.read_text())["experiment"]
    _, arms, _ = EXPERIMENTS[name]
    rows = []
    for arm in arms:
        for seed in range(100):
            d = _arm_dir(out, arm, seed) / "eval"
            if seed and not d.parent.is_dir():
                break
            for h in arm.eval_hands:
                if h not in arm.hands:
                    continue  # no training grasps of it in the bank: no floor
                floors = sorted(out.glob(f"floors/{arm.representation}/{h}-*/seed{seed}"))
                a = _stats(d, h)
                f = _stats(floors[0], h) if floors else None
                if a is None or f is None:
                    continue
                row = {"arm": arm.name, "hand": h, "seed": seed, "grasps": a["grasps"]}
                row.update({f"arm_{k}": v for k, v in a.items() if k != "grasps"})
                row.update({f"floor_{k}": v for k, v in f.items() if k != "grasps"})
                row["difference"] = a["success"] - f["success"]
                row["from_valid"] = (a["valid"] - f["valid"]) * f["held"]
                row["from_held"] = a["valid"] * (a["held"] - f["held"])
                rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path, help="an `intermash experiment ... --floor` output folder")
    ap.add_argument("--json", help="also write the rows here")
    args = ap.parse_args()
    rows = split(args.out)
    cols = ["arm", "hand", "seed", "arm_ik_residual_mm", "floor_ik_residual_mm", "arm_valid", "floor_valid"]
    cols += [
        "arm_held",
        "floor_held",
        "arm_success",
        "floor_success",
        "difference",
        "from_valid",
        "from_held",
    ]
    print_table(rows, cols, f"{args.out}: arm against its bank floor (fractions; residuals in mm)")
    write_json(args.json, rows, folder=str(args.out))


if __name__ == "__main__":
    main()
