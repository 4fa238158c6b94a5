"""``intermash encode``: fit tokens for every grasp of a dataset, sharded, resumable, written atomically.

Work is split by shard; with several processes (``--devices``) or machines (``--num-nodes``) each rank takes every
``world_size``-th shard, launched through Lightning Fabric's DDP machinery (see docs/data.md for a multi-machine
run). A finished shard is never redone; a crashed run resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from intermash_core.files import atomic_write_json
from intermash_core.token_data import INDEX_SCHEMA, INDEX_VERSION
from intermash_core.token_file import SUFFIX, TokenShard, load_tokens, save_tokens

__all__ = ["EncodeJob", "run_encode", "shard_plan", "check_representation_options"]

#: integer options that count things (must be >= 1); every other number must be finite and >= 0
_COUNT_SUFFIXES = ("_points", "_samples", "_resolution", "batch_size")
_COUNT_NAMES = ("latent", "hidden")
#: float options that are sizes or scales (must be > 0)
_POSITIVE_FLOATS = ("radius", "unit", "max_loss_m", "contact_sharpness")


def check_representation_options(name: str, options: dict) -> None:
    """Refuse numbers no representation can use, naming the option: non-finite or negative values, counts
    (``n_*``, ``*_points``, ``*_samples``, ``*_resolution``, ``batch_size``) below 1, sizes (``radius`` ...) of 0."""
    import math

    from intermash_core.errors import ConfigError

    for k, v in options.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        where = f"encode: representation {name!r} option {k}={v!r}"
        if not math.isfinite(v):
            raise ConfigError(f"{where} must be a finite number")
        if isinstance(v, int) and (k.startswith("n_") or k.endswith(_COUNT_SUFFIXES) or k in _COUNT_NAMES):
            if v < 1:
                raise ConfigError(f"{where}: a count must be >= 1")
        elif k in _POSITIVE_FLOATS:
            if v <= 0:
                raise ConfigError(f"{where} must be > 0")
        elif v < 0:
            raise ConfigError(f"{where} must be >= 0")


@dataclasses.dataclass
class EncodeJob:
    representation: str = "intermash"
    representation_options: dict = dataclasses.field(default_factory=dict)
    shard_size: int = 256
    objects: str = ""  # object set / mesh folder (default: from each grasp file)


def shard_plan(files: list[Path], shard_size: int) -> list[tuple[Path, int, int]]:
    """``[(grasp file, start, stop)]`` shards, in a fixed order."""
    from intermash_core import load_grasps

    plan = []
    for f in files:
        n = len(load_grasps(f))
        for s in range(0, n, shard_size):
            plan.append((f, s, min(n, s + shard_size)))
    return plan


def _shard_path(out: Path, f: Path, s: int) -> Path:
    stem = f.name[: -len(".grasps.safetensors")] if f.name.endswith(".grasps.safetensors") else f.stem
    return out / stem / f"shard_{s:07d}{SUFFIX}"


def run_encode(
    job: EncodeJob, data: Path, out: Path, rank: int = 0, world_size: int = 1, progress=None
) -> dict:
    """Encode (this rank's part of) ``data`` into ``out``. Rank 0 writes ``index.json`` and ``stats.json`` once
    every shard exists."""
    from intermash_core.errors import ConfigError

    if job.shard_size < 1:
        raise ConfigError(f"encode: --shard-size must be >= 1, got {job.shard_size}")
    check_representation_options(job.representation, job.representation_options or {})
    if world_size == 1:  # one process owns the folder for the run (ranks of one job share it)
        from intermash_core.files import folder_lock

        with folder_lock(out, "intermash encode"):
            return _run_encode(job, data, out, rank, world_size, progress)
    return _run_encode(job, data, out, rank, world_size, progress)


def _run_encode(job: EncodeJob, data: Path, out: Path, rank: int, world_size: int, progress) -> dict:
    """This rank's shards of the plan not yet written (:func:`_encode_shard`), after the folder's identity is
    checked (:func:`_check_identity`); rank 0 finalises a complete folder."""
    from intermash_core import create, load_grasps
    from intermash_core.grasp_file import grasp_files
    from intermash_core.interfaces import resolve_object_set

    files = grasp_files(data)
    plan = shard_plan(files, job.shard_size)
    rep = create("representations", job.representation, job.representation_options or None)
    rep_cfg = dataclasses.asdict(rep.cfg) if dataclasses.is_dataclass(getattr(rep, "cfg", None)) else {}
    _check_identity(job, files, rep_cfg, out, rank)
    done = skipped = 0
    failed_total = []
    loaded = (None, None, None, None)  # (file, grasps, hand, objects): the plan is ordered by file
    for k, (f, s, e) in enumerate(plan):
        if k % world_size != rank:
            continue
        path = _shard_path(out, f, s)
        if path.is_file():
            skipped += 1
            continue
        if loaded[0] != f:
            g = load_grasps(f)
            loaded = (
                f,
                g,
                create("hands", g.hand, {"dtype": "float32"}),
                resolve_object_set(job.objects or None, g.meta),
            )
        _, g, hand, objects = loaded
        failed_total += _encode_shard(job, rep, rep_cfg, g, hand, objects, f, s, e, path)
        done += 1
        if progress is not None:
            progress(k + 1, len(plan), f"{f.name}[{s}:{e}]")
    summary = {"shards": len(plan), "encoded_now": done, "already_done": skipped, "failed": failed_total}
    if rank == 0 and all(_shard_path(out, f, s).is_file() for f, s, _ in plan):
        index = out / "index.json"  # written last by _finalise: a folder with it and nothing new is complete
        ix = json.loads(index.read_text()) if done == 0 and index.is_file() else {}
        if ix.get("schema_version") == INDEX_VERSION:
            # a rerun of a finished folder (experiments share token folders) leaves its files as they are
            summary.update(_index_summary(ix))
        else:
            summary.update(_finalise(out, plan, rep))
    return summary


def _same_but_file_paths(old: dict, new: dict) -> bool:
    """True when two representation configs differ only in options naming files (weights) whose bytes are the
    same: the tokens depend on what a file holds, not on where it lies."""
    from intermash_core.files import sha256_file

    keys = [k for k in set(old) | set(new) if old.get(k) != new.get(k)]

    def same_file(a, b) -> bool:
        return (
            isinstance(a, str) and isinstance(b, str) and Path(a).is_file() and Path(b).is_file()
            and sha256_file(Path(a)) == sha256_file(Path(b))
        )  # fmt: skip

    return bool(keys) and all(same_file(old.get(k), new.get(k)) for k in keys)


def _check_identity(job: EncodeJob, files: list[Path], rep_cfg: dict, out: Path, rank: int) -> None:
    """The folder's identity: everything that changes the shards (``job.json``); a rerun with other settings is
    refused, naming what differs. Rank 0 writes it (and the resolved config) into a new folder."""
    from intermash_core.devices import device_kind
    from intermash_core.errors import UsageError
    from intermash_core.files import sha256_file

    if "device" in rep_cfg:  # the ranks of one job compute on cuda:0, cuda:1 ...: one identity
        rep_cfg = {**rep_cfg, "device": device_kind(rep_cfg["device"])}
    ident = {
        "representation": job.representation,
        "representation_config": rep_cfg,
        "shard_size": job.shard_size,
        "objects": job.objects,
        "data": {f.name: sha256_file(f) for f in files},
    }
    ident = json.loads(json.dumps(ident, default=str))
    id_path = Path(out) / "job.json"
    if id_path.is_file():
        old = json.loads(id_path.read_text())
        diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
        if diff == ["representation_config"] and _same_but_file_paths(old[diff[0]], ident[diff[0]]):
            diff = []  # e.g. the same VAE weights, trained again into another experiment's folder
        if diff:
            raise UsageError(
                f"{out} holds tokens made with other settings ({', '.join(diff)} differ); "
                f"use another --out folder or delete it"
            )
    elif rank == 0:
        atomic_write_json(id_path, ident)
    if rank == 0:
        from intermash_core.config import save_resolved

        save_resolved(job, out, "encode_config.yaml")  # only after the identity check passed


def _encode_shard(job: EncodeJob, rep, rep_cfg: dict, g, hand, objects, f: Path, s: int, e: int, path: Path):
    """Encode grasps ``s:e`` of file ``f`` (loaded as ``g``) into the shard ``path``, leaving out the grasps the
    representation reports failed; returns those as ``[(file, index, loss)]``."""
    from intermash_core.interfaces import object_set_reference

    part = g.select(np.arange(s, e))
    enc = rep.encode(hand, part, objects)
    bad = {i for i, _ in enc.failed}
    keep = np.array([i for i in range(len(part)) if i not in bad], dtype=np.int64)
    shard = TokenShard(
        enc.tokens[keep],
        enc.loss[keep],
        part.root_pose[keep],
        part.joints[keep],
        part.object_scales[keep],
        s + keep,
        job.representation,
        rep_cfg,
        rep.layout.to_json(),
        g.hand,
        list(g.joint_names),
        [part.object_ids[i] for i in keep],
        str(f),
        [[s + i, loss] for i, loss in enc.failed],
        object_set_reference(job.objects or None, g.meta),
    )
    save_tokens(path, shard)
    return [(str(f), s + i, loss) for i, loss in enc.failed]


def _finalise(out: Path, plan, rep) -> dict:
    """Write ``stats.json``, ``templates.safetensors`` (each hand's template tokens) and ``index.json``."""
    from safetensors.torch import save

    from intermash_core import create
    from intermash_core.files import atomic_write_bytes, canonical_safetensors
    from intermash_core.tokens import TokenStats

    shards = [load_tokens(_shard_path(out, f, s)) for f, s, _ in plan]
    tokens = torch.cat([sh.tokens for sh in shards]) if shards else torch.zeros(0)
    stats = TokenStats.fit(tokens) if len(tokens) else None
    if stats is not None:
        stats.save(out / "stats.json")
    per_hand = {}
    for sh in shards:
        per_hand[sh.hand] = per_hand.get(sh.hand, 0) + len(sh)
    hands = sorted(per_hand)  # the hand vocabulary is keyed by name, never by read order
    templates = {
        h: rep.template_tokens(create("hands", h, {"dtype": "float64"})).float().contiguous() for h in hands
    }
    atomic_write_bytes(
        out / "templates.safetensors",
        canonical_safetensors(save(templates, metadata={"schema": "intermash.templates"})),
    )
    index = {
        "schema": INDEX_SCHEMA,
        "schema_version": INDEX_VERSION,
        "shards": [str(_shard_path(out, f, s).relative_to(out)) for f, s, _ in plan],
        "hands": hands,
        "per_hand": per_hand,
        "tokens": int(len(tokens)),
        "layout": rep.layout.to_json(),
        "template_groups": [g.name for g in rep.layout.template_groups()],
        "representation": shards[0].representation if shards else rep.name,
        "representation_config": shards[0].representation_config if shards else {},
        "objects": sorted({json.dumps(sh.objects, sort_keys=True) for sh in shards}),
        "templates": "templates.safetensors",
        "failed": sum(len(sh.failed) for sh in shards),
    }
    index["objects"] = [json.loads(o) for o in index["objects"]]
    atomic_write_json(out / "index.json", index)
    return _index_summary(index)


def _index_summary(index: dict) -> dict:
    """What an encode run reports of a finished folder, read from its ``index.json``."""
    return {"tokens": index["tokens"], "per_hand": index["per_hand"], "failed_left_out": index["failed"]}


def rank_job(job: EncodeJob, fabric_device) -> EncodeJob:
    """The job as one Fabric rank runs it: on its own accelerator (``cuda:K``) when it has one
    (:func:`intermash_core.devices.rank_device`); representations without a ``device`` option as they are."""
    from intermash_core.devices import rank_device

    opts = dict(job.representation_options or {})
    if "device" not in opts:
        return job
    return dataclasses.replace(
        job, representation_options={**opts, "device": rank_device(opts["device"], fabric_device)}
    )


def _fabric_main(fabric, job: EncodeJob, data: Path, out: Path):  # pragma: no cover - launched by Fabric
    torch.set_num_threads(max(1, torch.get_num_threads() // fabric.world_size))
    job = rank_job(job, fabric.device)
    res = run_encode(job, data, out, fabric.global_rank, fabric.world_size)
    fabric.barrier()
    if fabric.global_rank == 0:
        res = run_encode(job, data, out, 0, 1)  # everything exists now: rank 0 finalises
        print(json.dumps(res, default=str))
