"""``intermash eval`` over several processes or machines: split by rank, one shard folder per rank, merge by index.

Rank ``r`` of ``w`` evaluates the grasps ``i`` with ``i % w == r`` that no earlier run finished, into
``OUT/ranks/rank<r>-of-<w>/`` (its own ``results.jsonl``); after a barrier rank 0 merges every shard and the
folder's own ``results.jsonl`` by grasp index (a grasp evaluated twice keeps its first row) into
``OUT/results.jsonl`` and writes ``OUT/summary.json``. The evaluator is deterministic per grasp, so the merged
output equals a single-process run's. Launched by Lightning Fabric (``--devices``, ``--num-nodes``; torchrun and
SLURM variables are read by Fabric's cluster environments).
"""

from __future__ import annotations

import json
from pathlib import Path

from intermash_core.files import atomic_write_json, atomic_write_text, read_jsonl
from intermash_core.types import GraspResult

__all__ = ["evaluate_rank", "merge_results", "finished_indices"]


def _shard_dirs(out: Path) -> list[Path]:
    return sorted(p for p in (out / "ranks").glob("rank*-of-*") if p.is_dir())


def finished_indices(out: Path, n: int) -> set[int]:
    """Grasp indices with a result anywhere in ``out`` (merged file or any rank's shard)."""
    done = set()
    for f in [out / "results.jsonl", *(d / "results.jsonl" for d in _shard_dirs(out))]:
        for row in read_jsonl(f):
            i = int(row.get("index", -1))
            if 0 <= i < n:
                done.add(i)
    return done


def evaluate_rank(ev, hand, grasps, objects, out: Path, rank: int, world: int, progress=None):
    """Evaluate this rank's share of the unfinished grasps into its shard folder; returns the EvalReport.

    The folder's identity (``run.json``) is checked first: a folder of another run is refused on every rank
    before anything is written; rank 0 records it when the folder has none."""
    from .run_folder import check_run, write_run

    out = Path(out)
    if hasattr(ev, "run_identity"):
        ident = ev.run_identity(hand, grasps, objects)
        check_run(out, ident)
        if rank == 0:
            write_run(out, ident)
    n = len(grasps)
    done = finished_indices(out, n)
    mine = [i for i in range(n) if i % world == rank and i not in done]
    shard = out / "ranks" / f"rank{rank}-of-{world}"
    return ev.evaluate(hand, grasps, objects, out_dir=str(shard), progress=progress, indices=mine)


def merge_results(out: Path, grasps, protocol: str, spec_hash: str):
    """Merge every shard into ``out/results.jsonl`` (sorted by index, atomically) and write the summary."""
    from intermash_core.files import folder_lock

    out = Path(out)
    with folder_lock(out, "merging evaluation shards"):
        return _merge(out, grasps, protocol, spec_hash)


def _merge(out: Path, grasps, protocol: str, spec_hash: str):
    from .metrics import summarize

    n = len(grasps)
    rows: dict[int, dict] = {}
    for f in [out / "results.jsonl", *(d / "results.jsonl" for d in _shard_dirs(out))]:
        for row in read_jsonl(f):
            i = int(row.get("index", -1))
            if 0 <= i < n and i not in rows:
                rows[i] = row
    missing = [i for i in range(n) if i not in rows]
    if missing:
        raise RuntimeError(
            f"{out}: {len(missing)} grasps have no result yet (first {missing[:5]}); rerun to finish"
        )
    atomic_write_text(out / "results.jsonl", "".join(json.dumps(rows[i]) + "\n" for i in range(n)))
    results = [GraspResult.from_json(rows[i]) for i in range(n)]
    summary = summarize(results, grasps, protocol, spec_hash)
    atomic_write_json(out / "summary.json", summary.to_json())
    return summary


def _fabric_main(
    fabric, ev_cfg: dict, hand_name: str, grasps_path: str, objects_spec, out: str
):  # pragma: no cover
    import torch

    from intermash_core import create, load_grasps
    from intermash_core.interfaces import resolve_object_set

    torch.set_num_threads(1)
    grasps = load_grasps(grasps_path)
    hand = create("hands", hand_name, {"dtype": "float64"})
    objects = resolve_object_set(objects_spec, grasps.meta)
    with create("evaluators", ev_cfg["name"], ev_cfg["options"]) as ev:
        evaluate_rank(ev, hand, grasps, objects, Path(out), fabric.global_rank, fabric.world_size)
        fabric.barrier()
        if fabric.global_rank == 0:
            s = merge_results(
                Path(out), grasps, ev.spec["protocol"] if hasattr(ev, "spec") else ev.name, ev.spec_hash
            )
            print(json.dumps(s.to_json(), default=str))
