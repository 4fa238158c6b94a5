"""``intermash data pack``: turn finished synthesis runs (one per hand) into a versioned dataset folder.

Each run contributes ``configs/<hand>.yaml`` (its resolved config), ``<hand>/grasps.grasps.safetensors`` (the
accepted grasps) and ``<hand>/candidates.grasps.safetensors`` (every candidate with its energies, its
verdict ``success`` and ``penetration_mm``); the manifest (:mod:`intermash_core.dataset`) records counts per
hand and object, the code version and every file's sha256.
"""

from __future__ import annotations

import datetime
import json
import shutil
from pathlib import Path

import numpy as np

from intermash_core.dataset import code_version, hand_files
from intermash_core.errors import UsageError
from intermash_core.files import replace_folder

__all__ = ["pack_dataset", "code_version"]


def _candidates(run: Path):
    """Every raw candidate of a run, with its simulation verdict as extras (chunk order)."""
    from intermash_core import GraspBatch, load_grasps
    from intermash_core.files import read_jsonl

    parts = []
    for f in sorted((run / "raw").glob("chunk_*.grasps.safetensors")):
        raw = load_grasps(f)
        name = f.name.split(".")[0]
        rows = {r["index"]: r for r in read_jsonl(run / "eval" / name / "results.jsonl")}
        if len(rows) != len(raw):
            raise UsageError(
                f"{run}: chunk {name} has {len(raw)} candidates but {len(rows)} results; finish the run"
            )
        raw.extras["success"] = np.array([bool(rows[i]["success"]) for i in range(len(raw))], dtype=np.uint8)
        raw.extras["penetration_mm"] = np.array([float(rows[i]["penetration_mm"]) for i in range(len(raw))])
        parts.append(raw)
    if not parts:
        raise UsageError(f"{run}: no raw chunks; run `intermash data synth` into it first")
    return GraspBatch.concatenate(parts)


def pack_dataset(
    runs: list[Path], out: Path, name: str, version: int = 1, synthesis_commit: str | None = None
) -> dict:
    """Pack finished synthesis runs into the dataset folder ``out`` (replaced atomically at the end).

    The manifest's ``code_version`` is the packing code's; ``synthesis_code`` is the commit the runs were made
    with (each run's ``job.json``, or ``synthesis_commit`` for runs that do not record it).

    The steps: copy each run into a partial folder beside ``out`` (:func:`_pack_run`), write and verify its
    manifest, then put it in place of ``out`` (:func:`intermash_core.files.replace_folder`).

    Returns the manifest's ``hands`` entry.
    """
    from intermash_core.dataset import open_dataset, write_manifest

    out = Path(out)
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "configs").mkdir(parents=True)
    hands, objects_ref, protocol, synth_code = {}, None, None, set()
    for run in map(Path, runs):
        hand, entry, ref, protocol, commit = _pack_run(run, tmp, synthesis_commit, hands)
        if objects_ref is not None and ref != objects_ref:
            raise UsageError(f"{run}: made on another object set ({ref}) than the other runs ({objects_ref})")
        hands[hand], objects_ref = entry, ref
        synth_code.add(commit)
    for h in hands.values():
        h.pop("run")
    write_manifest(
        tmp,
        {
            "name": name,
            "version": version,
            "created": datetime.date.today().isoformat(),
            "code_version": code_version(),
            "synthesis_code": sorted(synth_code),
            "objects": objects_ref,
            "protocol": protocol,
            "recipe": "make data (Makefile): intermash data synth --config configs/<hand>.yaml per hand, then "
            "intermash data pack",
            "hands": dict(sorted(hands.items())),
        },
    )
    open_dataset(tmp)  # verify before replacing anything
    replace_folder(out, tmp)
    return hands


def _pack_run(
    run: Path, tmp: Path, synthesis_commit: str | None, packed: dict
) -> tuple[str, dict, dict, str, str]:
    """Copy one finished run into the partial dataset folder ``tmp``; ``packed`` holds the entries of the hands
    packed before (a second run of one of them is an error naming both runs).

    Returns
    -------
    hand : str
    entry : dict
        The manifest's entry of the hand (with ``run``, which the manifest leaves out).
    objects_ref : dict
        The object set the grasps were made on.
    protocol : str
        The simulation protocol of the filter.
    commit : str
        The commit the run was made with (its ``job.json``, else ``synthesis_commit``).
    """
    from intermash_core import load_grasps, save_grasps

    s_path = run / "summary.json"
    if not s_path.is_file():
        raise UsageError(f"{run}: no summary.json; the synthesis run is not finished (rerun it to finish)")
    summary = json.loads(s_path.read_text())
    hand = summary["hand"]
    if hand in packed:
        raise UsageError(f"two runs for hand {hand!r}: {packed[hand]['run']} and {run}")
    accepted = load_grasps(run / "grasps.grasps.safetensors")
    cands = _candidates(run)
    (tmp / hand).mkdir()
    save_grasps(tmp / hand / "grasps.grasps.safetensors", accepted)
    save_grasps(tmp / hand / "candidates.grasps.safetensors", cands)
    shutil.copyfile(run / "config.yaml", tmp / "configs" / f"{hand}.yaml")
    shutil.copyfile(s_path, tmp / hand / "summary.json")
    job = json.loads((run / "job.json").read_text()) if (run / "job.json").is_file() else {}
    commit = str(job.get("code_version", {}).get("commit") or synthesis_commit)
    per_object = {}
    for o in accepted.object_ids:
        per_object[o] = per_object.get(o, 0) + 1
    entry = {
        "accepted": len(accepted),
        "candidates": len(cands),
        "objects": len(set(cands.object_ids)),
        "objects_with_grasps": len(per_object),
        "success_before": summary["success_before"],
        "diversity": summary["diversity"],
        "penetration_mm_mean": summary["penetration_mm_mean"],
        "seconds_per_accepted_grasp": summary["seconds_per_accepted_grasp"],
        "iterations": summary["iterations"],
        "per_object": dict(sorted(per_object.items())),
        "config": f"configs/{hand}.yaml",
        "files": hand_files(hand),
        "run": str(run),
    }
    return hand, entry, accepted.meta.get("objects"), summary["protocol"], commit
