"""Each design's verdicts from finished experiment tables (docs/results.md, "Verdicts").

    python bench/experiment_verdicts.py docs/experiments/*-cpu*.json --json docs/experiments/verdicts.json

For every ``table.json`` given (an ``intermash experiment`` output, or a copy of one under docs/experiments/),
the differences are recomputed from its rows with the current ``CLAIMS`` and statistics
(``intermash_pipeline.experiments.differences``), so tables written before the statistics existed get the same
verdicts, detectable effects and sizes as new ones. With one seed per arm the test is the pooled two-proportion
test at 5 %; with several, the Welch interval over the seed means. Prints one markdown table, one row per
difference, and writes the rows as JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from intermash_core.files import atomic_write_json
from intermash_pipeline.experiments import CLAIMS, CONTROLS, differences


def verdicts(path: Path) -> list[dict]:
    """The differences of one experiment table, each with the table's file, design and seed count."""
    doc = json.loads(path.read_text())
    name, rows = doc["experiment"], doc["rows"]
    seeds = max(1, len({r.get("seed", 0) for r in rows}))
    return [
        {"table": path.name, "experiment": name, "seeds": seeds, **x}
        for x in differences(rows, CLAIMS[name], CONTROLS.get(name, ()))
    ]


def _pct(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:+.1f}"


def _n(v) -> str:
    return "-" if v is None or not math.isfinite(v) else str(int(math.ceil(v)))


def markdown(rows: list[dict]) -> str:
    head = ["table", "seeds", "hand", "arm - baseline", "difference", "p", "detectable", "paper", "grasps needed",
            "grasps needed (paper's)", "verdict"]  # fmt: skip
    out = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    for x in rows:
        out.append(
            "| "
            + " | ".join(
                [
                    x["table"],
                    str(x["seeds"]),
                    x["hand"],
                    f"{x['arm']} - {x['baseline']}",
                    _pct(x["difference"]),
                    f"{x['p_two_proportion']:.3g}",
                    _pct(x["detectable"]).lstrip("+"),
                    _pct(x.get("paper_difference")) if "paper_difference" in x else "-",
                    _n(x.get("grasps_needed")),
                    _n(x.get("grasps_needed_paper")),
                    x["verdict"],
                ]  # fmt: skip
            )
            + " |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs="+", type=Path, help="experiment table.json files")
    ap.add_argument("--json", type=Path, help="write the rows here")
    a = ap.parse_args()
    rows = [x for p in a.tables for x in verdicts(p)]
    print(markdown(rows))
    if a.json:
        atomic_write_json(a.json, {"tables": [str(p) for p in a.tables], "rows": rows})


if __name__ == "__main__":
    main()
