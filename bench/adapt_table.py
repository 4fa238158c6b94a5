"""The rounds of finished ``intermash adapt`` runs as one table (docs/adapt.md) and a JSON of the rows.

    python bench/adapt_table.py runs/adapt/allegro_left runs/adapt/allegro_3f runs/adapt/asset_shadow_sr \
        runs/adapt/allegro_left_robust runs/adapt/allegro_3f_robust runs/adapt/dgn_shadow_robust \
        --json docs/bench/adapt_rounds.json

Per run: the zero-shot start and every round (raw success on the test objects with its 95 % Wilson interval,
penetration, accepted / candidates (with the robust filter: passed / accepted / candidates), accepted grasps
per minute of the round, the round's minutes and the minutes since the start, setup included).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from intermash_core.stats import wilson


def rows(folder: Path) -> list[dict]:
    rep = json.loads((folder / "report.json").read_text())
    cfg = json.loads((folder / "adapt.json").read_text())["config"]
    z = rep["zero_shot"]
    n = z["grasps"]
    out = [{"hand": rep["hand"], "round": "zero-shot", "success_rate": z["success_rate"],
            "ci95": wilson(z["success_rate"] * n, n), "grasps": n, "penetration_mm_mean": z["penetration_mm_mean"],
            "accepted": None, "candidates": None, "minutes": z["seconds"] / 60,
            "elapsed_minutes": z["seconds"] / 60}]  # fmt: skip
    elapsed = rep["setup_seconds"] / 60
    for r in rep["rounds"]:
        m = r["seconds"] / 60
        elapsed += m
        out.append(
            {
                "hand": rep["hand"], "round": r["round"], "success_rate": r["success_rate"],
                "ci95": wilson(r["success_rate"] * n, n), "grasps": n,
                "penetration_mm_mean": r["penetration_mm_mean"], "accepted": r["accepted"],
                "candidates": r["candidates"], "passed": r.get("passed"),
                "accepted_per_minute": r["accepted"] / m if m else None,
                "minutes": m, "elapsed_minutes": elapsed, "stage_seconds": r.get("stage_seconds"),
            }
        )  # fmt: skip
    for x in out:
        x["run"] = folder.name
        x["settings"] = {k: cfg[k] for k in ("candidates", "refine_iterations", "finetune_steps", "replay",
                                             "test_samples", "seed")}  # fmt: skip
        x["settings"]["robust_copies"] = cfg.get("robust_copies") or 0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="adapt --out folders")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    allrows = [x for f in args.runs for x in rows(f)]
    print(
        "| run | hand | round | raw success [95 % CI] | pen. (mm) | accepted / candidates | accepted / min | minutes "
        "| since start |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for x in allrows:
        lo, hi = x["ci95"]
        acc = "-" if x["accepted"] is None else f"{x['accepted']} / {x['candidates']}"
        if x["accepted"] is not None and x["settings"]["robust_copies"]:
            acc = f"{x['passed']} / {acc}"
        apm = "-" if x.get("accepted_per_minute") is None else f"{x['accepted_per_minute']:.1f}"
        print(
            f"| {x['run']} | {x['hand']} | {x['round']} | {x['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] | "
            f"{x['penetration_mm_mean']:.1f} | {acc} | {apm} | {x['minutes']:.1f} | {x['elapsed_minutes']:.1f} |"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(allrows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
