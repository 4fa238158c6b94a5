"""``intermash data synth``: synthesise grasps for many objects at once, filter them in simulation, resume.

The work is a fixed plan of *chunks*: the selected objects in split order, ``batch_objects`` per chunk. A chunk's
``batch_objects x per_object`` candidates are optimised together as one batch (each object with its own
generator, so an object's grasps do not depend on its chunk-mates), written to ``raw/chunk_NNNNN``, then
simulated by one evaluator whose worker processes are started once for the whole job. With several processes
or machines (Lightning Fabric: ``--devices`` / ``--num-nodes``, torchrun or SLURM ranks) rank ``r`` takes the
chunks ``k`` with ``k % world == r``; every rank writes only its own chunk files, and rank 0 merges them by
chunk index after a barrier, so the merged output does not depend on the number of processes.

Output folder::

    job.json                        the run's identity (refused if a rerun's differs)
    config.yaml                     the resolved config
    raw/chunk_NNNNN.grasps.safetensors       every candidate with its energies (extras E, E_fc, ...)
    eval/chunk_NNNNN/results.jsonl           per-candidate simulation results
    accepted/chunk_NNNNN.grasps.safetensors  the candidates that passed
    grasps.grasps.safetensors       all accepted grasps (chunk order)
    summary.json                    counts, success before/after filtering, penetration, diversity, timings
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from intermash_core.devices import device_kind
from intermash_core.errors import ConfigError, ObjectAssetError, UsageError
from intermash_core.files import atomic_write_json
from intermash_core.types import GraspBatch

from .synthesis import GraspSynthesizer, SynthesisConfig

__all__ = ["SynthJobConfig", "run_synthesis", "plan_chunks", "merge_results"]

#: bump when the job's outputs change meaning (part of the run identity)
JOB_VERSION = 2


@dataclasses.dataclass
class SynthJobConfig:
    """A synthesis run (``intermash data synth``; every field can be given as ``key=value``)."""

    hand: str = "allegro"
    objects: str = "primitives"  # object set name or a mesh file / folder
    split: Literal["train", "test", "all"] = "train"
    per_object: int = 12  # candidates optimised per object
    max_objects: int | None = (
        None  # None (null, or left out): every object of the split; N: N spread evenly over it
    )
    seed: int = 0
    protocol: str = "dro"  # simulation protocol of the filter (a built-in name or a spec file)
    workers: int = 2  # simulation worker processes (0: in this process)
    device: str = "cpu"
    batch_objects: int = (
        16  # objects optimised together: one batch holds batch_objects x per_object candidates
    )
    threads: int = 0  # torch threads of the optimisation (0: torch's default, divided among local ranks)
    skip_bad: bool = (
        False  # leave out objects whose mesh cannot be used (listed in the summary) instead of failing
    )
    recheck: bool = True  # simulate the accepted set again from scratch (a determinism check: success_after)
    synthesis: SynthesisConfig = dataclasses.field(default_factory=SynthesisConfig)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        from intermash_core.config import check_choices

        check_choices(self, "data synth")  # split, and the synthesis choices
        checks = [
            ("per_object", self.per_object >= 1, "must be >= 1"),
            (
                "max_objects",
                self.max_objects is None or self.max_objects >= 1,
                "must be >= 1 (leave it out for every object)",
            ),
            ("workers", self.workers >= 0, "must be >= 0 (0: in this process)"),
            ("batch_objects", self.batch_objects >= 1, "must be >= 1"),
            ("threads", self.threads >= 0, "must be >= 0 (0: automatic)"),
            ("synthesis.iterations", self.synthesis.iterations >= 0, "must be >= 0"),
            ("synthesis.n_contact", self.synthesis.n_contact >= 1, "must be >= 1"),
            ("synthesis.hand_points", self.synthesis.hand_points >= 1, "must be >= 1"),
            ("synthesis.sdf_resolution", self.synthesis.sdf_resolution >= 8, "must be >= 8"),
        ]
        for key, ok, why in checks:
            if not ok:
                raise ConfigError(f"data synth: {key} {why}, got {_get(self, key)!r}")


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def plan_chunks(ids: list[str], batch_objects: int) -> list[list[str]]:
    """The fixed chunk plan: ``ids`` in order, ``batch_objects`` per chunk."""
    return [ids[i : i + batch_objects] for i in range(0, len(ids), batch_objects)]


def _identity(cfg: SynthJobConfig, hand, objects_ref: dict) -> dict:
    """Everything that changes the job's results (workers and threads do not)."""
    d = dataclasses.asdict(cfg)
    for k in ("workers", "threads", "recheck", "skip_bad"):
        d.pop(k)
    d["device"] = device_kind(d["device"])  # the ranks of one job on cuda:0, cuda:1 ...: one identity
    d["objects"] = objects_ref
    d["hand_description"] = _hand_hash(hand)
    d["job_version"] = JOB_VERSION
    return d


def _hand_hash(hand) -> str:
    h = hashlib.sha256()
    for p in hand.source_files():
        if p and Path(p).is_file():
            h.update(Path(p).read_bytes())
    h.update(np.ascontiguousarray(hand.lower.double().cpu().numpy()).tobytes())
    h.update(np.ascontiguousarray(hand.upper.double().cpu().numpy()).tobytes())
    return h.hexdigest()[:16]


def _check_identity(out: Path, ident: dict) -> None:
    path = out / "job.json"
    if path.is_file():
        old = json.loads(path.read_text())
        old.pop("code_version", None)  # recorded, not part of the identity
        diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
        if diff:
            raise UsageError(
                f"{out} holds a synthesis run with different settings ({', '.join(diff)} differ); "
                f"use another --out folder or delete it"
            )
    else:
        from .pack import code_version

        atomic_write_json(path, {**ident, "code_version": code_version()})


def _object_generator(seed: int, index: int) -> torch.Generator:
    """The generator of the object at position ``index`` of the full split (independent of subsets/chunks)."""
    state = int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
    return torch.Generator().manual_seed(state)


def _hull_samples(obj, seed: int, index: int, n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted points on the object's convex hull and their outward normals, (n, 3) each."""
    from intermash_core.geometry.sampling import sample_mesh_points

    hull = obj.to_trimesh().convex_hull
    pts, nrm, _ = sample_mesh_points(hull.vertices, hull.faces, n, np.random.default_rng([seed, index]))
    return pts, nrm


def _chunk_name(k: int) -> str:
    return f"chunk_{k:05d}"


def run_synthesis(cfg: SynthJobConfig, out: Path, progress=None, rank: int = 0, world_size: int = 1) -> dict:
    """Run (or resume) this rank's part of a synthesis job in ``out``; rank 0 of a single-process run also
    merges and writes ``summary.json`` (a distributed run merges with :func:`merge_results` after a barrier).

    The steps: pick and check the objects (:func:`_pick_objects`), optimise each chunk of this rank not yet in
    ``raw/`` (:func:`_optimise_chunk`), simulate each chunk not yet in ``accepted/`` (:func:`_filter_chunks`),
    then merge.

    ``progress(kind, done, total, label)`` is called with kinds ``"objects"``, ``"iterations"`` and ``"filter"``.

    Returns
    -------
    dict
        The summary (also ``out/summary.json``), or this rank's counts when ``world_size > 1``.
    """
    from intermash_core import create
    from intermash_core.config import save_resolved
    from intermash_core.interfaces import resolve_object_set

    cfg.validate()
    out = Path(out)
    t_job = time.perf_counter()
    objects = resolve_object_set(cfg.objects)
    objects_ref = objects.reference()
    ids, seed_index, bad = _pick_objects(cfg, objects)
    hand = create("hands", cfg.hand, {"dtype": "float32", "device": cfg.device})
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        _check_identity(out, _identity(cfg, hand, objects_ref))
        save_resolved(cfg, out)
    for d in ("raw", "accepted", "eval"):
        (out / d).mkdir(parents=True, exist_ok=True)
    chunks = plan_chunks(ids, cfg.batch_objects)
    mine = [k for k in range(len(chunks)) if k % world_size == rank]
    threads = cfg.threads or max(
        1, torch.get_num_threads() // max(1, min(world_size, torch.get_num_threads()))
    )
    synth = GraspSynthesizer(hand, cfg.synthesis, device=cfg.device)
    timing = {"sdf_s": 0.0, "optimize_s": 0.0, "filter_s": 0.0}
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        for n_done, k in enumerate(mine):
            raw_path = out / "raw" / f"{_chunk_name(k)}.grasps.safetensors"
            if progress:
                progress("objects", n_done * cfg.batch_objects, len(mine) * cfg.batch_objects, _chunk_name(k))
            if raw_path.is_file():
                continue  # finished before: resume
            sdf_s, optimize_s = _optimise_chunk(
                cfg, synth, objects, objects_ref, chunks[k], k, seed_index, raw_path, progress
            )
            timing["sdf_s"] += sdf_s
            timing["optimize_s"] += optimize_s
    finally:
        torch.set_num_threads(prev_threads)
    timing["filter_s"] = _filter_chunks(cfg, out, objects, mine, progress)
    timing["wall_s"] = time.perf_counter() - t_job
    atomic_write_json(out / "eval" / f"timing_rank{rank}_of_{world_size}.json", timing)
    if world_size > 1:
        return {"rank": rank, "chunks": len(mine), **timing}
    return merge_results(cfg, out, recheck=cfg.recheck, skipped=bad)


def _pick_objects(cfg: SynthJobConfig, objects) -> tuple[list[str], dict[str, int], dict[str, str]]:
    """The job's objects: the split's, ``max_objects`` of them spread evenly, those whose mesh cannot be used
    left out with ``skip_bad`` (else every bad one is reported at once, before any work).

    Returns
    -------
    ids : list of str
        The objects to synthesise for, in the split's order.
    seed_index : dict
        Object id -> its position in the whole split (an object's seed does not depend on the subset).
    bad : dict
        Object id -> why its mesh cannot be used (left out).
    """
    all_ids = objects.ids(None if cfg.split == "all" else cfg.split)
    if not all_ids:
        raise UsageError(f"data synth: the object set {cfg.objects!r} has no {cfg.split!r} objects")
    ids = all_ids
    if cfg.max_objects and cfg.max_objects < len(all_ids):
        ids = [all_ids[i] for i in np.linspace(0, len(all_ids) - 1, cfg.max_objects).round().astype(int)]
    seed_index = {oid: i for i, oid in enumerate(all_ids)}
    bad = {}
    for oid in ids:
        try:
            objects[oid]
        except ObjectAssetError as exc:
            bad[oid] = str(exc)
    if bad and not cfg.skip_bad:
        lines = "\n  ".join(f"{k}: {v}" for k, v in bad.items())
        raise ObjectAssetError(
            f"{len(bad)} of {len(ids)} objects cannot be used (rerun with skip_bad=true to leave them out):\n  {lines}"
        )
    return [o for o in ids if o not in bad], seed_index, bad


def _optimise_chunk(
    cfg: SynthJobConfig,
    synth,
    objects,
    objects_ref: dict,
    chunk: list[str],
    k: int,
    seed_index: dict,
    raw_path: Path,
    progress,
) -> tuple[float, float]:
    """Optimise ``cfg.per_object`` candidates on each object of chunk ``k`` and save them to ``raw_path``.

    Returns
    -------
    (sdf_s, optimize_s) : (float, float)
        Seconds building the objects' SDF grids and hull samples, and seconds optimising.
    """
    from intermash_core import save_grasps
    from intermash_core.geometry.sdf_grid import SdfStack, build_sdf_grid

    t0 = time.perf_counter()
    objs = [objects[oid] for oid in chunk]
    grids = [build_sdf_grid(o.vertices, o.faces, resolution=cfg.synthesis.sdf_resolution) for o in objs]
    hulls = [_hull_samples(o, cfg.seed, seed_index[o.id]) for o in objs]
    t1 = time.perf_counter()
    res = synth.optimize(
        SdfStack.stack(grids),
        [h[0] for h in hulls],
        [h[1] for h in hulls],
        cfg.per_object,
        [_object_generator(cfg.seed, seed_index[oid]) for oid in chunk],
        progress=(lambda d, n: progress("iterations", d, n, _chunk_name(k))) if progress else None,
    )
    t2 = time.perf_counter()
    B = len(res.joints)
    b = GraspBatch(
        synth.hand.name,
        synth.hand.joint_names,
        [oid for oid in chunk for _ in range(cfg.per_object)],
        np.ones(B),
        res.root_pose,
        res.joints,
        extras={
            **res.energy,
            "synthesis_seconds": np.full(B, (t2 - t1) / B),
            "candidate": np.tile(np.arange(cfg.per_object), len(chunk)),
        },
        meta={"source": "intermash data synth", "objects": objects_ref, "seed": cfg.seed, "chunk": k},
    )
    save_grasps(raw_path, b)
    return t1 - t0, t2 - t1


def _filter_chunks(cfg: SynthJobConfig, out: Path, objects, mine: list[int], progress) -> float:
    """Simulate every candidate of this rank's chunks not filtered yet with one evaluator (its workers start
    once) and save the successes to ``accepted/``; returns the seconds it took."""
    from intermash_core import create, load_grasps, save_grasps

    t_f = time.perf_counter()
    h64 = create("hands", cfg.hand, {"dtype": "float64"})
    with create(
        "evaluators", "sapien", {"protocol": cfg.protocol, "workers": cfg.workers, "seed": cfg.seed}
    ) as ev:
        for n_done, k in enumerate(mine):
            acc_path = out / "accepted" / f"{_chunk_name(k)}.grasps.safetensors"
            if acc_path.is_file():
                continue
            raw = load_grasps(out / "raw" / f"{_chunk_name(k)}.grasps.safetensors")
            if progress:
                progress("filter", n_done, len(mine), _chunk_name(k))
            rep = ev.evaluate(h64, raw, objects, out_dir=out / "eval" / _chunk_name(k))
            ok = np.array([bool(r.success) for r in rep.results])
            acc = raw.select(np.where(ok)[0])
            acc.extras["penetration_mm"] = np.array([r.penetration_mm for r in rep.results if r.success])
            save_grasps(acc_path, acc)
    return time.perf_counter() - t_f


def merge_results(cfg: SynthJobConfig, out: Path, recheck: bool = True, skipped: dict | None = None) -> dict:
    """Merge every chunk (in chunk order) into ``grasps.grasps.safetensors`` and write ``summary.json``."""
    from intermash_core import create, load_grasps, save_grasps
    from intermash_core.interfaces import resolve_object_set
    from intermash_core.metrics import joint_diversity

    out = Path(out)
    raw_files = sorted((out / "raw").glob("chunk_*.grasps.safetensors"))
    acc_files = sorted((out / "accepted").glob("chunk_*.grasps.safetensors"))
    if len(acc_files) != len(raw_files):
        raise UsageError(f"{out}: {len(raw_files)} raw chunks but {len(acc_files)} filtered; rerun to finish")
    raws = [load_grasps(f) for f in raw_files]
    accepted = [a for a in (load_grasps(f) for f in acc_files) if len(a)]
    n_raw = sum(len(r) for r in raws)
    n_acc = sum(len(a) for a in accepted)
    merged = GraspBatch.concatenate(accepted) if accepted else None
    after = None
    # the accepted file always exists (empty when nothing was accepted), so a finished run can be packed
    if merged is not None or raws:
        save_grasps(out / "grasps.grasps.safetensors", merged if merged is not None else raws[0].select([]))
    if merged is not None:
        if recheck:
            objects = resolve_object_set(None, merged.meta)
            h64 = create("hands", cfg.hand, {"dtype": "float64"})
            with create(
                "evaluators", "sapien", {"protocol": cfg.protocol, "workers": cfg.workers, "seed": cfg.seed}
            ) as ev:
                after = ev.evaluate(h64, merged, objects, out_dir=out / "eval_accepted").summary.success_rate
    pen = merged.extras["penetration_mm"] if merged is not None else np.zeros(0)
    timings = [json.loads(p.read_text()) for p in sorted((out / "eval").glob("timing_rank*.json"))]
    synth_s = float(sum(float(r.extras["synthesis_seconds"].sum()) for r in raws))
    per_object = {}
    if merged is not None:
        for o in merged.object_ids:
            per_object[o] = per_object.get(o, 0) + 1
    energies = {}
    for key in ("E", "E_fc", "E_dis", "E_pen", "E_spen", "E_joints"):
        vals = np.concatenate([r.extras[key] for r in raws]) if raws else np.zeros(0)
        energies[key] = float(np.mean(vals)) if len(vals) else float("nan")
    summary = {
        "hand": cfg.hand,
        "objects": len({o for r in raws for o in r.object_ids}),
        "candidates": n_raw,
        "accepted": n_acc,
        "success_before": n_acc / n_raw if n_raw else float("nan"),
        "success_after": after,
        "diversity": joint_diversity(merged.joints) if merged is not None else float("nan"),
        "penetration_mm_mean": float(np.mean(pen)) if len(pen) else float("nan"),
        "penetration_mm_max": float(np.max(pen)) if len(pen) else float("nan"),
        "penetration_mm_p95": float(np.percentile(pen, 95)) if len(pen) else float("nan"),
        "synthesis_seconds": synth_s,
        "seconds_per_candidate": synth_s / n_raw if n_raw else float("nan"),
        "seconds_per_accepted_grasp": synth_s / n_acc if n_acc else float("nan"),
        "sdf_seconds": float(sum(t.get("sdf_s", 0.0) for t in timings)),
        "filter_seconds": float(sum(t.get("filter_s", 0.0) for t in timings)),
        "energy_mean": energies,
        "accepted_per_object": per_object,
        "skipped_objects": skipped or {},
        "protocol": cfg.protocol,
        "iterations": cfg.synthesis.iterations,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary


def _fabric_main(fabric, cfg: SynthJobConfig, out: Path):  # pragma: no cover - launched by Fabric
    from intermash_core.devices import rank_device

    cfg = dataclasses.replace(
        cfg, device=rank_device(cfg.device, fabric.device)
    )  # cuda:K: this rank's own GPU
    res = run_synthesis(cfg, out, None, fabric.global_rank, fabric.world_size)
    fabric.barrier()
    if fabric.global_rank == 0:
        res = merge_results(cfg, out, recheck=cfg.recheck)
        print(json.dumps(res, default=str))
