"""``intermash data refine``: optimise given grasps (e.g. generated ones) further with the synthesis energy.

The grasps of a file are grouped by object; objects with the same number of grasps are optimised together,
``batch_objects`` at a time, from the grasps' own poses (:meth:`GraspSynthesizer.refine`: force closure, contact
distance, penetration, self-penetration and joint limits, with the synthesizer's annealed RMSProp steps). Each
object draws from its own generator, seeded by ``(seed, position of the object in the file)``, so a grasp's result
does not depend on the batch it was refined in. The output keeps the input's order, objects and metadata.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch

from intermash_core.config import check_fields
from intermash_core.errors import ConfigError
from intermash_core.types import GraspBatch

from .job import _object_generator
from .synthesis import GraspSynthesizer, SynthesisConfig

__all__ = ["RefineConfig", "refine_grasps"]


@dataclasses.dataclass
class RefineConfig:
    """Options of ``intermash data refine`` (every field can be given as ``key=value``)."""

    iterations: int = 200  # annealing steps from the given poses
    batch_objects: int = 16  # objects refined together
    seed: int = 0
    device: str = "cpu"
    threads: int = 0  # torch threads (0: torch's default)
    synthesis: SynthesisConfig = dataclasses.field(default_factory=SynthesisConfig)  # energy and schedule

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        check_fields(
            self,
            "data refine",
            [
                ("iterations", self.iterations >= 0, "must be >= 0"),
                ("batch_objects", self.batch_objects >= 1, "must be >= 1"),
                ("threads", self.threads >= 0, "must be >= 0 (0: automatic)"),
                ("synthesis.n_contact", self.synthesis.n_contact >= 1, "must be >= 1"),
                ("synthesis.sdf_resolution", self.synthesis.sdf_resolution >= 8, "must be >= 8"),
            ],
        )


def refine_grasps(
    grasps: GraspBatch, objects, cfg: RefineConfig | None = None, progress=None, work_dir=None
) -> GraspBatch:
    """Refine every grasp of ``grasps`` on its object (``objects``: the object set the grasps refer to).

    With ``work_dir``, each finished batch of objects is kept there (``batch_NNNN.npz``, written atomically,
    beside ``request.json``: the grasps' hash and the options), and a rerun after an interruption refines only
    the batches that are missing; a folder of another request is refused naming what differs. The caller
    removes the folder once the result is saved.

    Returns
    -------
    GraspBatch
        The same grasps (order, objects, scales), with refined ``root_pose`` and ``joints``; extras ``E`` and
        its terms (``E_fc``, ``E_dis``, ``E_pen``, ...) after refinement; ``meta["refine"]`` records the options.
    """
    from intermash_core import create

    cfg = cfg or RefineConfig()
    cfg.validate()
    t0 = time.perf_counter()
    hand = create("hands", grasps.hand, {"dtype": "float32", "device": cfg.device})
    if list(grasps.joint_names) != list(hand.joint_names):
        raise ConfigError(
            f"data refine: the grasps' {len(grasps.joint_names)} joints are not hand {hand.name!r}'s "
            f"{len(hand.joint_names)} joints in its order"
        )
    if not np.allclose(np.asarray(grasps.object_scales), 1.0):
        raise ConfigError("data refine: grasps on scaled objects (object_scales != 1) are not supported yet")
    synth = GraspSynthesizer(hand, cfg.synthesis, device=cfg.device)
    prev = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        root, joints, energy = _refine_by_object(
            synth, grasps, objects, cfg, progress, _work(work_dir, grasps, cfg)
        )
    finally:
        torch.set_num_threads(prev)
    meta = dict(grasps.meta)
    meta["refine"] = {
        "iterations": cfg.iterations,
        "seed": cfg.seed,
        "synthesis": dataclasses.asdict(cfg.synthesis),
        "seconds": time.perf_counter() - t0,
    }
    return GraspBatch(
        grasps.hand,
        list(grasps.joint_names),
        list(grasps.object_ids),
        np.asarray(grasps.object_scales),
        root,
        joints,
        extras=energy,
        meta=meta,
    )


def _work(work_dir, grasps: GraspBatch, cfg: RefineConfig):
    """The resume folder ``work_dir`` (created, with ``request.json``: the grasps' hash and the options), or
    ``None``; a folder made for other grasps or options is a :class:`UsageError` naming the differing keys."""
    from pathlib import Path

    from intermash_core.files import check_request
    from intermash_core.grasp_file import grasps_hash

    if work_dir is None:
        return None
    work = Path(work_dir)
    opts = dataclasses.asdict(cfg)
    for k in ("threads", "device"):  # how, not what: a resume may use other threads or another device
        opts.pop(k)
    check_request(
        work / "request.json",
        {"grasps_hash": grasps_hash(grasps), "options": opts},
        "holds an interrupted refinement of other grasps or options",
        "rerun with those, or delete the folder to start over",
    )
    return work


def _save_batch(path, idx, root, joints, energy) -> None:
    """One finished batch, written atomically (a temporary file renamed into place)."""
    import os

    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, idx=idx, root=root, joints=joints, **{f"E:{k}": v for k, v in energy.items()})
    os.replace(tmp, path)


def _load_batch(path):
    """``(idx, root, joints, energy)`` of a batch saved by :func:`_save_batch`, or ``None`` if unreadable."""
    try:
        with np.load(path) as z:
            return z["idx"], z["root"], z["joints"], {k[2:]: z[k] for k in z.files if k.startswith("E:")}
    except (OSError, ValueError, KeyError):  # a damaged batch is refined again
        return None


def _refine_by_object(
    synth: GraspSynthesizer, grasps: GraspBatch, objects, cfg: RefineConfig, progress, work=None
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Refine the grasps in batches of ``cfg.batch_objects`` objects with the same number of grasps each
    (objects in order of first appearance; each object's generator is seeded by that position). With
    ``work`` (a folder), finished batches are kept there and reused.

    Returns
    -------
    root : ndarray
        (N, 4, 4) refined root poses, in the grasps' order.
    joints : ndarray
        (N, J) refined joints.
    energy : dict of str -> ndarray
        (N,) each energy term after refinement.
    """
    from intermash_core.geometry.sdf_grid import SdfStack, build_sdf_grid

    order = list(dict.fromkeys(grasps.object_ids))
    position = {o: i for i, o in enumerate(order)}
    rows = {o: np.flatnonzero(np.asarray(grasps.object_ids) == o) for o in order}
    by_size: dict[int, list[str]] = {}
    for o in order:
        by_size.setdefault(len(rows[o]), []).append(o)
    root = np.array(grasps.root_pose, dtype=np.float64)  # (N, 4, 4)
    joints = np.array(grasps.joints, dtype=np.float64)  # (N, J)
    energy: dict[str, np.ndarray] = {}
    done = 0
    batch = 0
    for M, objs in by_size.items():
        for a in range(0, len(objs), cfg.batch_objects):
            chunk = objs[a : a + cfg.batch_objects]
            idx = np.concatenate([rows[o] for o in chunk])  # (K M,) object-major
            path = None if work is None else work / f"batch_{batch:04d}.npz"
            batch += 1
            kept = _load_batch(path) if path is not None and path.is_file() else None
            if kept is not None and np.array_equal(kept[0], idx):
                _, root[idx], joints[idx], e = kept
                for k, v in e.items():
                    energy.setdefault(k, np.full(len(grasps), np.nan))[idx] = v
                done += len(idx)
                if progress is not None:
                    progress(done, len(grasps))
                continue
            grids = [
                build_sdf_grid(objects[o].vertices, objects[o].faces, resolution=cfg.synthesis.sdf_resolution)
                for o in chunk
            ]
            res = synth.refine(
                SdfStack.stack(grids),
                root[idx],
                joints[idx],
                M,
                [_object_generator(cfg.seed, position[o]) for o in chunk],
                iterations=cfg.iterations,
            )
            root[idx], joints[idx] = res.root_pose, res.joints
            for k, v in res.energy.items():
                energy.setdefault(k, np.full(len(grasps), np.nan))[idx] = v
            if path is not None:
                _save_batch(path, idx, res.root_pose, res.joints, res.energy)
            done += len(idx)
            if progress is not None:
                progress(done, len(grasps))
    return root, joints, energy
