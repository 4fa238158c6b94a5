"""Small helpers shared by the benchmark scripts: timing, the result table, JSON output."""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path


def timeit(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def machine() -> dict:
    import torch

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }


def print_table(rows: list[dict], columns: list[str], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    for c in columns:
        t.add_column(c)
    for r in rows:
        t.add_row(*[_fmt(r.get(c)) for c in columns])
    Console(highlight=False, width=200).print(t)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
    return "" if v is None else str(v)


def write_json(path: str | None, rows: list[dict], **extra) -> None:
    if not path:
        return
    from intermash_core.files import atomic_write_json

    atomic_write_json(Path(path), {"rows": rows, "machine": machine(), **extra})


REPO = Path(__file__).resolve().parents[1]
SYNTH_ROOT = REPO / "runs" / "synth"


def synth_grasps(hand: str, n: int, root: Path = SYNTH_ROOT):
    """Grasps of ``hand`` from an ``intermash data synth`` run in ``root/hand``, spread over its objects.

    Per object the SAPIEN-accepted grasps come first, then the remaining optimised candidates (hand poses
    in contact with the object that the filter rejected or has not judged yet). Returns ``(chosen, rest,
    info)``: ``n`` grasps picked round-robin over objects, the grasps not picked (e.g. for training a
    baseline), and counts.
    """
    import numpy as np

    from intermash_core import GraspBatch, load_grasps

    run = Path(root) / hand
    raw_files = sorted((run / "raw").glob("*.grasps.safetensors"))
    if not raw_files:
        raise SystemExit(
            f"no synthesized grasps for {hand!r} in {run}/raw; create them with\n"
            f"  intermash data synth --hand {hand} --objects primitives --out {run}"
        )
    per_obj = []
    n_acc = 0
    for f in raw_files:
        raw = load_grasps(f)
        acc_file = run / "accepted" / f.name
        ok = np.zeros(len(raw), dtype=bool)
        if acc_file.is_file():
            acc = load_grasps(acc_file)
            for j in range(len(acc)):
                ok |= np.all(np.isclose(raw.joints, acc.joints[j]), axis=1) & np.all(
                    np.isclose(raw.root_pose, acc.root_pose[j]).reshape(len(raw), -1), axis=1
                )
        n_acc += int(ok.sum())
        per_obj.append((raw, list(np.where(ok)[0]) + list(np.where(~ok)[0]), ok))
    picked: list[list[int]] = [[] for _ in per_obj]
    total = sum(len(o[1]) for o in per_obj)
    if n > total:
        raise SystemExit(f"{run} has {total} grasps of {hand!r}; asked for {n}")
    k = 0
    while sum(map(len, picked)) < n:
        for i, (_, order, _) in enumerate(per_obj):
            if k < len(order) and sum(map(len, picked)) < n:
                picked[i].append(order[k])
        k += 1
    chosen = GraspBatch.concatenate([o[0].select(p) for o, p in zip(per_obj, picked) if p])
    rest_parts = [
        o[0].select(sorted(set(range(len(o[0]))) - set(p)))
        for o, p in zip(per_obj, picked)
        if len(p) < len(o[0])
    ]
    rest = GraspBatch.concatenate(rest_parts) if rest_parts else None
    accepted_chosen = sum(int(o[2][p].sum()) for o, p in zip(per_obj, picked) if p)
    info = {
        "objects": len(per_obj),
        "candidates": total,
        "accepted": n_acc,
        "accepted_in_set": accepted_chosen,
    }
    return chosen, rest, info


def chamfer_l1(a, b, workers: int = 2) -> float:
    """L1 Chamfer distance (mean nearest-neighbour distance in each direction, summed) of (P, 3) and (Q, 3)."""
    from scipy.spatial import cKDTree

    return float(
        cKDTree(b).query(a, workers=workers)[0].mean() + cKDTree(a).query(b, workers=workers)[0].mean()
    )
