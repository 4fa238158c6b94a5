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


def add_data_arguments(ap, grasps: int) -> None:
    """``--runs`` (a dataset folder or synthesis run folders; default: the shipped dataset) and ``--grasps``."""
    from intermash_core.dataset import default_dataset

    ap.add_argument(
        "--runs",
        type=Path,
        default=default_dataset(),
        help="a dataset folder (default: the shipped data/intermash-synth-v1) or a folder of synthesis runs "
        "(<runs>/<hand>/raw, eval)",
    )
    ap.add_argument("--grasps", type=int, default=grasps, help="grasps per hand (spread over objects)")


ALL_HANDS = ("allegro", "barrett", "shadow", "human")


def data_hands(requested: str | None, root: Path) -> list[str]:
    """The hands to run: ``--hands`` when given, else every built-in hand the data under ``root`` holds (a hand
    the shipped dataset does not hold yet is skipped with a note)."""
    import sys

    from intermash_core.dataset import is_dataset, open_dataset

    if requested:
        return requested.split(",")
    if is_dataset(root):
        have = set(open_dataset(root).hands)
    else:
        have = {h for h in ALL_HANDS if (Path(root) / h / "raw").is_dir()}
    missing = [h for h in ALL_HANDS if h not in have]
    if missing:
        print(f"note: {root} holds no grasps of {', '.join(missing)}; skipped", file=sys.stderr)
    return [h for h in ALL_HANDS if h in have]


def _candidates(hand: str, root: Path):
    """All candidates of ``hand`` with their simulator verdicts: ``(GraspBatch, accepted (N,) bool)``."""
    import numpy as np

    from intermash_core import GraspBatch, load_grasps
    from intermash_core.dataset import is_dataset, open_dataset
    from intermash_core.files import read_jsonl

    if is_dataset(root):
        ds = open_dataset(root)
        if hand not in ds.hands:
            raise SystemExit(f"dataset {root} has no grasps of {hand!r}; it has {', '.join(ds.hands)}")
        c = ds.load(hand, "candidates")
        return c, c.extras["success"].astype(bool)
    run = Path(root) / hand
    parts, flags = [], []
    for f in sorted((run / "raw").glob("*.grasps.safetensors")):
        raw = load_grasps(f)
        rows = {r["index"]: r for r in read_jsonl(run / "eval" / f.name.split(".")[0] / "results.jsonl")}
        parts.append(raw)
        flags.append(np.array([bool(rows.get(i, {}).get("success")) for i in range(len(raw))]))
    if not parts:
        raise SystemExit(
            f"no synthesized grasps for {hand!r} in {run}/raw; give --runs a dataset folder or create them with\n"
            f"  intermash data synth --hand {hand} --objects primitives --out {run}"
        )
    return GraspBatch.concatenate(parts), np.concatenate(flags)


def synth_grasps(hand: str, n: int, root: Path):
    """``n`` grasps of ``hand`` spread over objects, from a dataset folder or a folder of synthesis runs.

    Per object the simulator-accepted grasps come first, then the remaining optimised candidates (hand poses in
    contact with the object that the filter rejected). Returns ``(chosen, rest, info)``: the grasps picked
    round-robin over objects, the grasps not picked (e.g. for training a baseline), and counts.
    """

    cands, ok = _candidates(hand, Path(root))
    total = len(cands)
    if n > total:
        raise SystemExit(f"{root} has {total} grasps of {hand!r}; asked for {n}")
    picked = cands.spread_over_objects(n, first=ok)
    chosen = cands.select(picked)
    rest_idx = sorted(set(range(total)) - set(picked))
    rest = cands.select(rest_idx) if rest_idx else None
    info = {
        "source": str(root),
        "objects": len(set(cands.object_ids)),
        "candidates": total,
        "accepted": int(ok.sum()),
        "accepted_in_set": int(ok[sorted(picked)].sum()),
    }
    return chosen, rest, info


def chamfer_l1(a, b, workers: int = 2) -> float:
    """L1 Chamfer distance of (P, 3) and (Q, 3) point clouds (:func:`intermash_core.geometry.chamfer.chamfer_l1_np`)."""
    from intermash_core.geometry.chamfer import chamfer_l1_np

    return chamfer_l1_np(a, b, workers=workers)


def dexgraspnet_released(hand_name: str):
    """``(hand, grasps, objects)``: DexGraspNet's released, Isaac-validated sample grasps on the MJCF Shadow hand
    (added under ``hand_name`` in a temporary ``INTERMASH_HOME``), from the reference assets
    (``INTERMASH_SHARED_ASSETS``; a usage error naming it when unset or without the samples)."""
    import os
    import tempfile

    from intermash_core import create
    from intermash_core.errors import UsageError
    from intermash_core.locations import location
    from intermash_hands.cli import add_hand

    assets = location("assets", "the DexGraspNet sample grasps")
    if not (assets / "grasps/dexgraspnet_samples").is_dir():
        raise UsageError(
            f"{assets / 'grasps/dexgraspnet_samples'} is missing (INTERMASH_SHARED_ASSETS={assets})"
        )
    os.environ.setdefault("INTERMASH_HOME", tempfile.mkdtemp(prefix="intermash-bench-"))
    add_hand(
        assets / "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml",
        hand_name,
        out=Path(os.environ["INTERMASH_HOME"]) / "hands",
        force=True,
    )
    fmt = create(
        "grasp_formats",
        "dexgraspnet",
        {"meshes": str(assets / "objects/dexgraspnet_samples"), "hand": hand_name},
    )
    [b] = fmt.read(assets / "grasps/dexgraspnet_samples")
    objects = create("object_sets", "mesh_folder", b.meta["objects"]["options"])
    return create("hands", hand_name, {"dtype": "float64"}), b, objects
