"""One design's table from seeds that ran in several experiment folders, read from their finished reports.

    python bench/experiment_merge.py runs/exp/representation-cpu runs/exp/representation-cpu-seed2 --seeds 3 \
        --json docs/experiments/representation-cpu-3seeds.json [--md docs/experiments/representation-cpu-3seeds.md]

``intermash experiment ... --reuse DIR`` is the checked way to merge seeds run apart (``--first-seed``): it copies
each arm only when its result identity matches and samples every copied evaluation again to compare it to the
bit, which costs the sampling and IK of each (about two minutes per arm and hand at the ``cpu`` preset). This
script is the quick way for folders the same code wrote: for every seed 0..N-1 and arm of the design it takes
the first folder (in the order given) whose arm finished training (``train/done.json``, ``steps_reached`` =
``steps``) and has an evaluation report for every hand, and the bank floor made from the same token folder and
seed (``floors/REP/FOLDER/seedK/HAND.json``, the folder named in the arm's ``train/config.yaml``). Rows are built
by the experiment's own ``arm_row`` and the table by ``experiment_table`` and ``table_markdown``. Nothing is
trained, sampled or simulated. The folders must hold the same design (their ``experiment.json`` equal); a seed
or arm found in none is an error naming it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from intermash_core.errors import UsageError
from intermash_core.files import atomic_write_json, atomic_write_text
from intermash_pipeline.experiments import (
    EXPERIMENTS,
    IDENTITY_FILE,
    _arm_dir,
    arm_row,
    experiment_table,
    table_markdown,
)


def _finished(d: Path, arm) -> dict | None:
    """``{hand: report}`` and the steps of arm ``arm`` in seed folder ``d`` when it finished, else ``None``."""
    done = d / "train" / "done.json"
    if not done.is_file():
        return None
    info = json.loads(done.read_text())
    if int(info.get("steps_reached", -1)) != int(info.get("steps", -2)):
        return None
    reports = {}
    for h in arm.eval_hands:
        f = d / "eval" / f"{h}.json"
        if not f.is_file():
            return None
        reports[h] = json.loads(f.read_text())
    return {"steps": int(info["steps"]), "reports": reports}


def _floor(out: Path, d: Path, arm, hand: str, seed: int) -> float | None:
    """The bank floor's success of ``hand`` made from the arm's own token folder and seed, or ``None``."""
    cfg = yaml.safe_load((d / "train" / "config.yaml").read_text())
    names = [Path(p).name for p in cfg.get("data", []) if Path(p).name.startswith(f"{hand}-")]
    for name in names:
        f = out / "floors" / arm.representation / name / f"seed{seed}" / f"{hand}.json"
        if f.is_file():
            rep = json.loads(f.read_text())
            if rep.get("init") == "bank":
                return rep["eval"]["success_rate"]
    return None


def merge(folders: list[Path], seeds: int) -> dict:
    """The ``table.json`` document of seeds 0..seeds-1 gathered from ``folders``; each row records its folder."""
    idents = []
    for out in folders:
        f = out / IDENTITY_FILE
        if not f.is_file():
            raise UsageError(f"{out}: no {IDENTITY_FILE}; name `intermash experiment` output folders")
        idents.append(json.loads(f.read_text()))
    if any(i != idents[0] for i in idents[1:]):
        raise UsageError(
            f"{', '.join(map(str, folders))}: their {IDENTITY_FILE} differ (not one design's runs)"
        )
    name, preset = idents[0]["experiment"], idents[0]["preset"]
    _, arms, _ = EXPERIMENTS[name]
    rows = []
    for seed in range(seeds):
        for arm in arms:
            for out in folders:
                d = _arm_dir(out, arm, seed)
                got = _finished(d, arm)
                if got is None:
                    continue
                for h in arm.eval_hands:
                    row = arm_row(arm.name, h, seed, got["reports"][h], got["steps"])
                    row["floor_success"] = _floor(out, d, arm, h, seed) if h in arm.hands else None
                    row["folder"] = str(out)
                    rows.append(row)
                break
            else:
                raise UsageError(
                    f"arm {arm.name!r} seed {seed}: not finished in any of {[str(f) for f in folders]}"
                )
    return experiment_table(name, preset, rows, seeds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", type=Path, help="experiment folders of one design, first wins")
    ap.add_argument("--seeds", type=int, required=True, help="seeds 0..N-1, each found in one of the folders")
    ap.add_argument("--json", required=True, help="the merged table.json")
    ap.add_argument("--md", help="also its table.md")
    args = ap.parse_args()
    doc = merge(args.folders, args.seeds)
    merged = {**doc, "merged_from": [str(f) for f in args.folders], "merged_by": "bench/experiment_merge.py"}
    atomic_write_json(Path(args.json), merged)  # a table.json: bench/experiment_verdicts.py reads it
    if args.md:
        atomic_write_text(Path(args.md), table_markdown(doc))
    print(table_markdown(doc))


if __name__ == "__main__":
    main()
