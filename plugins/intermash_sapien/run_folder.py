"""An evaluation's output folder: its identity (``run.json``), its lock, and its ``results.jsonl``.

A folder holds the results of exactly one run identity: the evaluator and its options, the protocol spec's hash,
the hand (name and a hash of its description), the object set and a hash of every object mesh the grasps use, a
hash of the grasps and the seed. A run whose identity differs in any of these is refused before anything is
written, naming the fields that differ. While a run works on a folder it holds the folder's lock
(``intermash_core.files.folder_lock``): a second run on the same folder is refused and told which process holds
it. On resume, a torn last line of ``results.jsonl`` (a crash mid-write) is cut off before anything is appended,
and grasps are counted by their unique index.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from intermash_core.errors import DataFormatError, UsageError
from intermash_core.files import atomic_write_json, read_jsonl, repair_jsonl_tail
from intermash_core.grasp_file import grasps_hash  # in core: the viewer compares it too
from intermash_core.types import GraspBatch, GraspResult

__all__ = [
    "finish_run",
    "RUN_FILE",
    "check_joints",
    "evaluate_run",
    "grasps_hash",
    "hand_hash",
    "mesh_hash",
    "run_identity",
    "check_run",
    "write_run",
    "load_results",
]

RUN_FILE = "run.json"


def check_joints(hand, grasps: GraspBatch) -> None:
    """Refuse grasps whose joint order is not the hand's, saying the counts and the first difference."""
    g, h = list(grasps.joint_names), list(hand.joint_names)
    if g == h:
        return
    k = next((i for i, (a, b) in enumerate(zip(g, h)) if a != b), min(len(g), len(h)))
    if k < min(len(g), len(h)):
        first = f"first difference at position {k}: the grasps have {g[k]!r}, the hand has {h[k]!r}"
    elif len(g) < len(h):
        first = f"the grasps stop after {len(g)} joints; the hand continues with {h[k : k + 3]}"
    else:
        first = f"the hand stops after {len(h)} joints; the grasps continue with {g[k : k + 3]}"
    raise UsageError(
        f"the grasps (hand {grasps.hand!r}) have {len(g)} joints, hand {hand.name!r} has {len(h)}; {first}. "
        f"Evaluate them with their own hand (--hand {grasps.hand}) or convert them to this hand's joint order"
    )


def hand_hash(hand) -> str:
    """Hash of the hand's description: its manifest and model files, joint order and limits, and its info."""
    h = hashlib.sha256()
    for p in hand.source_files():  # the manifest and the model file (MANO: its model file)
        if p and Path(p).is_file():
            h.update(Path(p).read_bytes())
    h.update(json.dumps(list(hand.joint_names)).encode())
    for t in (hand.lower, hand.upper):
        h.update(np.ascontiguousarray(t.detach().cpu().double().numpy()).tobytes())
    info = getattr(hand, "info", None)
    if callable(info):
        d = dict(info())
        d.pop("files", None)  # paths, not contents (the contents are hashed above)
        h.update(json.dumps(d, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def mesh_hash(obj) -> str:
    """Hash of an object mesh's vertices and faces."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(obj.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


def run_identity(
    evaluator: str,
    protocol: str,
    spec_hash: str,
    options: dict,
    hand,
    grasps: GraspBatch,
    objects,
    seed: int,
) -> dict:
    """Everything that changes a result of this run (what ``run.json`` holds)."""
    oids = sorted(set(grasps.object_ids))
    return {
        "evaluator": evaluator,
        "protocol": protocol,
        "spec_hash": spec_hash,
        "evaluator_options": options,
        "hand": hand.name,
        "hand_hash": hand_hash(hand),
        "objects": getattr(objects, "name", type(objects).__name__),
        "object_meshes": {o: mesh_hash(objects[o]) for o in oids},
        "grasps_hash": grasps_hash(grasps),
        "n": len(grasps),
        "seed": seed,
    }


def _describe(key: str, old, new) -> str:
    if key == "object_meshes" and isinstance(old, dict) and isinstance(new, dict):
        changed = sorted(o for o in set(old) & set(new) if old[o] != new[o])
        parts = []
        if changed:
            parts.append(f"other meshes for {changed[:5]}")
        if set(new) - set(old):
            parts.append(f"objects not in the folder's run {sorted(set(new) - set(old))[:5]}")
        if set(old) - set(new):
            parts.append(f"objects missing from this run {sorted(set(old) - set(new))[:5]}")
        return f"object_meshes ({'; '.join(parts)})"
    if old is None:
        return f"{key} (absent in the folder's run.json, this run has {new!r})"
    if isinstance(old, (dict, list)) or isinstance(new, (dict, list)):
        return key
    return f"{key} (folder: {old!r}, this run: {new!r})"


def check_run(out: str | Path, ident: dict) -> bool:
    """Compare ``ident`` with the folder's ``run.json`` (reads only). Returns whether the folder has one.

    Raises
    ------
    UsageError
        The folder holds results of another run; the message names the fields that differ.
    """
    run_path = Path(out) / RUN_FILE
    if not run_path.is_file():
        if (Path(out) / "results.jsonl").is_file():
            raise UsageError(
                f"{out} holds results.jsonl but no {RUN_FILE}: its results cannot be attributed to this run; "
                f"use another --out folder (or delete it)"
            )
        return False
    try:
        old = json.loads(run_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"{run_path}: not readable JSON ({exc}); use another --out folder") from None
    diff = [k for k in sorted(set(old) | set(ident)) if old.get(k) != ident.get(k)]
    if diff:
        raise UsageError(
            f"{out} holds results of a different run: {', '.join(_describe(k, old.get(k), ident.get(k)) for k in diff)}"
            f" differ; use another --out folder (or delete {out})"
        )
    return True


def write_run(out: str | Path, ident: dict) -> None:
    """Check ``ident`` against the folder and write ``run.json`` when it has none (call under the folder lock)."""
    if not check_run(out, ident):
        atomic_write_json(Path(out) / RUN_FILE, ident)


def load_results(path: str | Path, n: int) -> dict[int, GraspResult]:
    """The results already in ``results.jsonl``, by unique grasp index (first row wins), after cutting off a
    torn last line so that appended rows start on a line of their own."""
    path = Path(path)
    repair_jsonl_tail(path)
    done: dict[int, GraspResult] = {}
    for row in read_jsonl(path):
        try:
            r = GraspResult.from_json(row)
            i = int(r.index)
        except (TypeError, ValueError):
            continue
        if 0 <= i < n and i not in done:
            done[i] = r
    return done


def evaluate_run(evaluator, hand, grasps: GraspBatch, objects, out_dir, progress, indices):
    """The part of ``Evaluator.evaluate`` every evaluator shares: check the inputs, then (with ``out_dir``) refuse
    a folder of another run before writing anything, hold the folder's lock, record ``run.json`` and resume from
    ``results.jsonl``. Calls ``evaluator._evaluate(hand, grasps, objects, out, progress, indices, wanted, done)``
    and returns its report."""
    from intermash_core.errors import EvaluationError
    from intermash_core.files import folder_lock

    check_joints(hand, grasps)
    n = len(grasps)
    wanted = list(range(n)) if indices is None else sorted({int(i) for i in indices})
    if wanted and (wanted[0] < 0 or wanted[-1] >= n):
        raise EvaluationError(f"indices must lie in [0, {n}), got {wanted[0]}..{wanted[-1]}")
    missing = [oid for oid in set(grasps.object_ids) if oid not in objects]
    if missing:
        raise EvaluationError(f"grasps refer to objects not in the object set: {sorted(missing)[:5]}")
    if out_dir is None:
        return evaluator._evaluate(hand, grasps, objects, None, progress, indices, wanted, {})
    out = Path(out_dir)
    ident = evaluator.run_identity(hand, grasps, objects)
    check_run(out, ident)  # before anything is written
    with folder_lock(out, "an evaluation"):
        write_run(out, ident)
        done = load_results(out / "results.jsonl", n)
        return evaluator._evaluate(hand, grasps, objects, out, progress, indices, wanted, done)


def finish_run(
    done: dict, wanted: list[int], grasps: GraspBatch, indices, protocol: str, spec_hash: str, out
):
    """The end every evaluator shares: the results of ``wanted`` (from ``done``: index -> result), their summary
    under ``protocol``, and ``out/summary.json`` when the whole batch was evaluated into a folder.

    With ``indices``, the results are renumbered 0..len(wanted)-1 for the summary (the report keeps the
    batch's indices). Returns the :class:`EvalReport`.
    """
    import dataclasses

    from intermash_core.interfaces import EvalReport

    from .metrics import summarize

    results = [done[i] for i in wanted]
    sub = grasps if indices is None else grasps.select(wanted)
    local = (
        [dataclasses.replace(r, index=k) for k, r in enumerate(results)] if indices is not None else results
    )
    summary = summarize(local, sub, protocol, spec_hash)
    if out is not None and indices is None:
        atomic_write_json(out / "summary.json", summary.to_json())
    return EvalReport(results, summary)
