"""``intermash data rebuild``: a new version of a dataset from an old one's accepted grasps.

Each hand's accepted grasps are projected into the hand's joint limits (``iterations=0``, the default: the
independent DoF clamped, mimic joints following, nothing else changed) or refined with the synthesis energy
(``iterations=N``: :func:`.refine.refine_grasps`, whose every step is projected into the limits), then simulated
again under the filter's protocol; the grasps that pass are the new version's. This is how
``intermash-synth-v2`` was made from v1, whose grasps lay outside their hands' joint limits (issue 28): the
simulator clamped those joints, so what it accepted was not the stored grasp.

Work folder (``--work``, default ``.OUT.work`` beside ``OUT``)::

    rebuild.json                        the request: source manifest hash and options (a rerun must match)
    <hand>/refined.grasps.safetensors   the projected or refined grasps (written atomically; a refinement
                                        keeps its finished batches in .refine.parts)
    <hand>/eval/                        the evaluation folder (resumes)

A rerun skips what is finished; the dataset is written last (:func:`intermash_core.dataset.
write_evaluated_dataset`), so ``OUT`` is either the previous folder or the finished new one.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from intermash_core.config import check_fields
from intermash_core.errors import ConfigError, UsageError
from intermash_core.files import check_request

from .refine import RefineConfig, refine_grasps

__all__ = ["RebuildConfig", "rebuild_dataset"]


@dataclasses.dataclass
class RebuildConfig:
    """Options of ``intermash data rebuild`` (every field can be given as ``key=value``)."""

    hands: list[str] = dataclasses.field(default_factory=list)  # the hands to rebuild (empty: all)
    iterations: int = 0  # refinement steps from each accepted grasp (0: the joints projected into the limits)
    seed: int = 0  # refinement draws and evaluation seed
    protocol: str = ""  # the filter's protocol (empty: the source dataset's)
    workers: int = 2  # simulation worker processes
    name: str = ""  # the new dataset's name (empty: the source's, with its version suffix replaced)
    version: int = 0  # the new dataset's version (0: the source's + 1)
    refine: RefineConfig = dataclasses.field(default_factory=RefineConfig)  # energy and batching

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        check_fields(
            self,
            "data rebuild",
            [
                ("iterations", self.iterations >= 0, "must be >= 0"),
                ("workers", self.workers >= 0, "must be >= 0 (0: in this process)"),
                ("version", self.version >= 0, "must be >= 0 (0: the source's + 1)"),
            ],
        )
        self.refine.validate()


def _new_name(src: dict, version: int) -> str:
    """``intermash-synth-v1`` -> ``intermash-synth-v2``: the source's name with its ``-vN`` suffix replaced."""
    import re

    base = re.sub(r"-v\d+$", "", str(src["name"]))
    return f"{base}-v{version}"


def _request(src_manifest: Path, cfg: RebuildConfig, protocol: str) -> dict:
    """What the work folder's ``rebuild.json`` holds: the source manifest's hash and the options that change
    the grasps (not which hands, nor how fast)."""
    from intermash_core.files import sha256_file

    opts = dataclasses.asdict(cfg)
    for k in ("hands", "workers", "name", "version"):  # what to write and how fast, not what the grasps are
        opts.pop(k)
    opts["protocol"] = protocol
    opts["refine"].pop("threads")
    opts["refine"].pop("device")
    return {"source_manifest_sha256": sha256_file(src_manifest), "options": opts}


def _refined(ds, hand: str, cfg: RebuildConfig, work: Path, progress):
    """The hand's accepted grasps refined (``work/<hand>/refined.grasps.safetensors``, made once)."""
    import shutil

    from intermash_core import load_grasps, save_grasps
    from intermash_core.interfaces import resolve_object_set

    f = work / hand / "refined.grasps.safetensors"
    src = ds.load(hand)
    n = len(src)
    if f.is_file():
        g = load_grasps(f)
        made = g.meta.get("refine", {})
        seed = None if cfg.iterations == 0 else cfg.seed  # a projection draws nothing
        if len(g) != n or made.get("iterations") != cfg.iterations or made.get("seed") != seed:
            raise UsageError(
                f"{f}: {len(g)} grasps refined with iterations={made.get('iterations')} seed={made.get('seed')}, "
                f"not the {n} of {ds.root}/{hand} with iterations={cfg.iterations} seed={cfg.seed}; "
                f"delete it or give another --work"
            )
        g.extras.setdefault("source_index", np.arange(n, dtype=np.int64))  # refinement keeps the order
        return g
    if cfg.iterations == 0:
        out = _projected(src)
        out.extras["source_index"] = np.arange(len(src), dtype=np.int64)
        save_grasps(f, out)
        return out
    rcfg = dataclasses.replace(cfg.refine, iterations=cfg.iterations, seed=cfg.seed)
    parts = work / hand / ".refine.parts"
    out = refine_grasps(
        src,
        resolve_object_set(None, src.meta),
        rcfg,
        progress=None if progress is None else (lambda d, n: progress(hand, "refine", d, n)),
        work_dir=parts,
    )
    out.extras["source_index"] = np.arange(len(src), dtype=np.int64)  # the row of the source's accepted file
    save_grasps(f, out)
    shutil.rmtree(parts, ignore_errors=True)
    return out


def _projected(src):
    """``src`` with its joints projected into the hand's limits (the independent DoF clamped, mimic joints
    following), in float64; poses, objects and the source's extras (its synthesis energies) kept as they are.
    ``meta["refine"]`` records ``iterations: 0``; extra ``projected_rad``: each grasp's largest joint change."""
    import torch

    from intermash_core import GraspBatch, create

    h = create("hands", src.hand, {"dtype": "float64"})
    col = [list(h.joint_names).index(n) for n in src.joint_names]
    q = torch.zeros(len(src), len(h.joint_names), dtype=torch.float64)
    q[:, col] = torch.as_tensor(src.joints, dtype=torch.float64)
    qd = h.reduce(q)  # (N, D)
    lo, hi = h.reduce(h.lower[None])[0], h.reduce(h.upper[None])[0]
    joints = h.expand(torch.maximum(torch.minimum(qd, hi), lo))[:, col].numpy()  # (N, J) in the file's order
    extras = {**src.extras, "projected_rad": np.abs(joints - src.joints).max(1) if len(src) else np.zeros(0)}
    meta = {**src.meta, "refine": {"iterations": 0, "seed": None, "projection": "joint limits (float64)"}}
    return GraspBatch(
        src.hand, src.joint_names, src.object_ids, src.object_scales, src.root_pose, joints, extras, meta
    )


def _evaluated(grasps, hand: str, protocol: str, cfg: RebuildConfig, work: Path, progress):
    """``grasps`` with their verdict as extras ``success`` and ``penetration_mm`` (``work/<hand>/eval``)."""
    from intermash_core import create
    from intermash_core.interfaces import resolve_object_set

    ev = create("evaluators", "sapien", {"protocol": protocol, "workers": cfg.workers, "seed": cfg.seed})
    try:
        rep = ev.evaluate(
            create("hands", hand, {"dtype": "float64"}),
            grasps,
            resolve_object_set(None, grasps.meta),
            out_dir=work / hand / "eval",
            progress=None if progress is None else (lambda d, n: progress(hand, "simulate", d, n)),
        )
    finally:
        ev.close()
    grasps.extras["success"] = np.array([bool(r.success) for r in rep.results], dtype=np.uint8)
    grasps.extras["penetration_mm"] = np.array([float(r.penetration_mm) for r in rep.results])
    return grasps


def rebuild_dataset(source, out, cfg: RebuildConfig | None = None, work=None, progress=None) -> dict:
    """Rebuild the dataset ``source`` (a folder) into ``out``: per hand, refine its accepted grasps, simulate them
    again and keep those that pass.

    ``progress(hand, stage, done, total)`` is called as the work advances. Returns the new manifest's ``hands``
    entry (per hand: ``accepted``, ``candidates``, ...).
    """
    from intermash_core.dataset import HandGrasps, open_dataset, write_evaluated_dataset

    cfg = cfg or RebuildConfig()
    cfg.validate()
    ds = open_dataset(source)
    out = Path(out)
    if out.resolve() == ds.root.resolve():
        raise UsageError(f"data rebuild: --out {out} is the source dataset; give a new folder")
    hands = list(cfg.hands) or list(ds.hands)
    unknown = sorted(set(hands) - set(ds.hands))
    if unknown:
        raise ConfigError(f"data rebuild: hands {unknown} are not in {ds.root} (it has {ds.hands})")
    protocol = cfg.protocol or str(ds.manifest.get("protocol") or "dro")
    work = Path(work) if work is not None else out.with_name(f".{out.name}.work")
    request = _request(ds.root / "manifest.json", cfg, protocol)
    check_request(
        work / "rebuild.json",
        request,
        "a work folder of another rebuild",
        "rerun with those options, give another --work, or delete it to start over",
    )
    version = cfg.version or int(ds.manifest.get("version", 1)) + 1
    how = (
        "projected into the joint limits"
        if cfg.iterations == 0
        else f"refined {cfg.iterations} steps inside the joint limits"
    )
    parts = {}
    for hand in hands:
        g = _evaluated(_refined(ds, hand, cfg, work, progress), hand, protocol, cfg, work, progress)
        src_cfg = (ds.root / "configs" / f"{hand}.yaml").read_text() if (ds.root / "configs").is_dir() else ""
        opts = {**dataclasses.asdict(cfg), "protocol": protocol}
        for k in ("hands", "name", "version", "workers") + (("refine",) if cfg.iterations == 0 else ()):
            opts.pop(k)
        config = (
            f"# data rebuild of {ds.manifest['name']} v{ds.manifest.get('version')}: its accepted grasps, {how}, "
            f"then simulated again\n"
            + "".join(f"{k}: {json.dumps(v)}\n" for k, v in opts.items())
            + f"# the source's config (configs/{hand}.yaml there):\n"
            + "".join(f"#   {line}\n" for line in src_cfg.splitlines())
        )
        summary = {"source_accepted": len(g), "iterations": cfg.iterations}
        parts[hand] = HandGrasps(g, config, summary)
    name = cfg.name or _new_name(ds.manifest, version)
    return write_evaluated_dataset(
        out,
        name,
        version,
        parts,
        protocol,
        f"intermash data rebuild {ds.manifest['name']} iterations={cfg.iterations} seed={cfg.seed} "
        f"(the source's accepted grasps, {how}, then simulated again under {protocol})",
        extra={
            "source": {
                "name": ds.manifest["name"],
                "version": ds.manifest.get("version"),
                "manifest_sha256": _request(ds.root / "manifest.json", cfg, protocol)[
                    "source_manifest_sha256"
                ],
            }
        },
    )
