"""Two rows of ``bench/generator_quality.py`` on the same grasps, paired: the exact McNemar test per hand.

    python bench/paired_rows.py --out runs/gq/sdedit --rows trained,bank [--hands allegro,shadow,barrett,human]
    python bench/paired_rows.py --out runs/gq/sdfinal --out-b runs/adapt/own_allegro_left --rows trained,adapted

(``--out-b``: the second row's folder, when the two rows were made by two runs of the bench, e.g. two checkpoints
sampled with the same seed.)

Both rows must have evaluated the same number of grasps in the same order (e.g. ``trained`` with
``sampling.init=retrieval`` and ``bank``, its starting grasps: the same draws). Prints, per hand, the successes
of each row, the grasps only the first / only the second row holds, and the two-sided exact binomial p-value
of the discordant pairs.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def _successes(path: Path) -> dict[int, bool]:
    rows = (json.loads(line) for line in path.read_text().splitlines() if line.strip())
    return {r["index"]: bool(r["success"]) for r in rows if r.get("error") is None}


def mcnemar(a: dict[int, bool], b: dict[int, bool]) -> dict:
    """Paired outcomes ``{index: success}`` of two rows -> counts and the exact two-sided p-value."""
    keys = sorted(set(a) & set(b))
    only_a = sum(a[i] and not b[i] for i in keys)
    only_b = sum(b[i] and not a[i] for i in keys)
    n = only_a + only_b
    p = min(1.0, 2 * sum(math.comb(n, j) for j in range(min(only_a, only_b) + 1)) / 2**n) if n else 1.0
    return {"n": len(keys), "a": sum(a[i] for i in keys), "b": sum(b[i] for i in keys), "only_a": only_a,
            "only_b": only_b, "p": p}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="the --out folder of bench/generator_quality.py")
    ap.add_argument("--rows", default="trained,bank", help="two row folders, A,B")
    ap.add_argument("--hands", default="allegro,shadow,barrett,human")
    ap.add_argument("--out-b", type=Path, default=None, help="the second row's --out folder (default: --out)")
    args = ap.parse_args(argv)
    ra, rb = args.rows.split(",")
    out_b = args.out_b or args.out
    for hand in args.hands.split(","):
        a = _successes(args.out / hand / ra / "eval" / "results.jsonl")
        b = _successes(out_b / hand / rb / "eval" / "results.jsonl")
        print(json.dumps({"hand": hand, "rows": [ra, rb], **mcnemar(a, b)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
