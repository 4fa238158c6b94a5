"""Versioned grasp datasets: a folder of grasp files with a manifest of counts, recipes and sha256 checksums.

Layout of a dataset folder (e.g. ``data/intermash-synth-v1``)::

    manifest.json                       schema "intermash.dataset", name, version, code version, hands, files
    configs/<hand>.yaml                 the exact synthesis config each hand's grasps were made with
    <hand>/grasps.grasps.safetensors    the accepted grasps (with their synthesis energies as extras)
    <hand>/candidates.grasps.safetensors  every optimised candidate, its energies and its verdict (analysis)

``manifest.json`` lists every file with its sha256; :func:`open_dataset` verifies them, and a mismatch is a
:class:`~intermash_core.errors.DataFormatError` naming the file. The manifest is written last (atomically), so
a half-written dataset has no manifest and is never mistaken for a finished one.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from .errors import DataFormatError, SchemaVersionError
from .files import atomic_write_json, sha256_file

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "Dataset",
    "open_dataset",
    "is_dataset",
    "write_manifest",
    "HandGrasps",
    "hand_files",
    "write_evaluated_dataset",
    "default_dataset",
    "code_version",
]

SCHEMA = "intermash.dataset"
SCHEMA_VERSION = 1
MANIFEST = "manifest.json"


@dataclasses.dataclass
class Dataset:
    """An opened (and verified) dataset folder.

    Attributes
    ----------
    root : Path
    manifest : dict
        The parsed ``manifest.json``.
    """

    root: Path
    manifest: dict

    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def hands(self) -> list[str]:
        return sorted(self.manifest["hands"])

    def grasp_file(self, hand: str, kind: str = "grasps") -> Path:
        """The path of a hand's ``grasps`` (accepted) or ``candidates`` file."""
        if hand not in self.manifest["hands"]:
            from .errors import UnknownComponentError

            raise UnknownComponentError(f"hand in dataset {self.name}", hand, self.hands)
        rel = self.manifest["hands"][hand]["files"][kind]
        return self.root / rel

    def load(self, hand: str, kind: str = "grasps"):
        """The hand's grasps as a :class:`~intermash_core.types.GraspBatch`."""
        from .grasp_file import load_grasps

        return load_grasps(self.grasp_file(hand, kind))

    def limit_violations(self, tol: float = 1e-6) -> dict[str, dict]:
        """Per hand, the accepted grasps whose joints lie outside the hand's own limits by more than ``tol`` rad.

        Returns
        -------
        dict
            hand -> ``{"grasps": N, "outside": n, "max_rad": m, "joints": {joint: [count, max_rad]}}``; a grasp
            outside its limits is not the grasp the simulator accepted (it clamps such joints).
        """
        import numpy as np

        from .config import create

        out = {}
        for hand in self.hands:
            g = self.load(hand)
            h = create("hands", hand, {"dtype": "float64"})
            over = np.maximum(h.lower.numpy() - g.joints, g.joints - h.upper.numpy())
            bad = over > tol
            joints = {
                h.joint_names[j]: [int(bad[:, j].sum()), round(float(over[:, j].max()), 4)]
                for j in np.flatnonzero(bad.any(0))
            }
            out[hand] = {
                "grasps": len(g),
                "outside": int(bad.any(1).sum()),
                "max_rad": round(float(max(over.max(), 0.0)), 4),
                "joints": joints,
            }
        return out

    def info(self) -> dict:
        """What ``intermash data info`` prints: per hand, counts (per object too), the recipe, the code version."""
        return {
            "name": self.name,
            "version": self.manifest.get("version"),
            "root": str(self.root),
            "code_version": self.manifest.get("code_version"),
            "created": self.manifest.get("created"),
            "objects": self.manifest.get("objects"),
            "protocol": self.manifest.get("protocol"),
            "hands": self.manifest["hands"],
            "files": len(self.manifest["files"]),
            "bytes": sum(int(f["bytes"]) for f in self.manifest["files"].values()),
        }


def is_dataset(path: str | Path) -> bool:
    return (Path(path) / MANIFEST).is_file()


def open_dataset(path: str | Path, verify: bool = True) -> Dataset:
    """Open a dataset folder; with ``verify``, check every file's size and sha256 against the manifest.

    Raises
    ------
    DataFormatError
        No manifest, a malformed one, a missing file or a checksum mismatch (the message names the file).
    SchemaVersionError
        The manifest's schema version is not :data:`SCHEMA_VERSION`.
    """
    root = Path(path)
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise DataFormatError(f"{root}: no {MANIFEST}; not a dataset folder (build one with `make data`)")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{mpath}: not valid JSON ({exc})") from None
    if manifest.get("schema") != SCHEMA:
        raise DataFormatError(f"{mpath}: field 'schema' is {manifest.get('schema')!r}, expected {SCHEMA!r}")
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise SchemaVersionError(
            f"{mpath}: schema_version {manifest.get('schema_version')!r} is not supported (reads {SCHEMA_VERSION})"
        )
    for key in ("name", "hands", "files"):
        if key not in manifest:
            raise DataFormatError(f"{mpath}: field {key!r} is missing")
    if verify:
        for rel, entry in manifest["files"].items():
            f = root / rel
            if not f.is_file():
                raise DataFormatError(f"{f}: listed in {mpath} but missing; the dataset is incomplete")
            if f.stat().st_size != int(entry["bytes"]) or sha256_file(f) != entry["sha256"]:
                raise DataFormatError(
                    f"{f}: checksum mismatch with {mpath} (the file was changed or damaged); "
                    f"restore it (git checkout -- {f}) or rebuild the dataset with `make data`"
                )
    return Dataset(root, manifest)


def write_manifest(root: str | Path, fields: dict[str, Any]) -> Path:
    """Write ``manifest.json`` for the files now under ``root`` (every file except the manifest itself).

    ``fields`` holds ``name``, ``version``, ``hands`` and any other top-level entries; ``schema``,
    ``schema_version`` and ``files`` (relative path -> ``{"sha256", "bytes"}``) are added here.
    """
    root = Path(root)
    files = {}
    for f in sorted(
        p for p in root.rglob("*") if p.is_file() and p.name != MANIFEST and not p.name.startswith(".")
    ):
        files[f.relative_to(root).as_posix()] = {"sha256": sha256_file(f), "bytes": f.stat().st_size}
    manifest = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, **fields, "files": files}
    return atomic_write_json(root / MANIFEST, manifest)


def hand_files(hand: str) -> dict[str, str]:
    """A hand's files in a dataset folder (the manifest's ``files`` entry of the hand), relative to the folder."""
    return {
        "grasps": f"{hand}/grasps.grasps.safetensors",
        "candidates": f"{hand}/candidates.grasps.safetensors",
        "summary": f"{hand}/summary.json",
    }


@dataclasses.dataclass
class HandGrasps:
    """One hand's part of a dataset written by :func:`write_evaluated_dataset`.

    ``candidates`` holds every candidate with its verdict as extras ``success`` (0/1) and ``penetration_mm``;
    ``config`` is the text of ``configs/<hand>.yaml`` (how the grasps were made); ``summary`` adds fields to
    ``<hand>/summary.json`` and to the hand's manifest entry.
    """

    candidates: Any  # GraspBatch
    config: str
    summary: dict = dataclasses.field(default_factory=dict)


def write_evaluated_dataset(
    out: str | Path,
    name: str,
    version: int,
    hands: dict[str, HandGrasps],
    protocol: str,
    recipe: str,
    extra: dict | None = None,
) -> dict:
    """Write a dataset folder from evaluated candidates: per hand the candidates, the accepted ones
    (``success``), a summary and its config; then the manifest. The folder is built beside ``out``, verified
    with :func:`open_dataset` and only then put in place of ``out`` (the previous one is kept until then).

    ``extra``: more top-level manifest fields. Returns the manifest's ``hands`` entry.
    """
    import datetime
    import shutil

    import numpy as np

    from .files import replace_folder
    from .grasp_file import save_grasps
    from .metrics import joint_diversity

    out = Path(out)
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "configs").mkdir(parents=True)
    entries, objects = {}, None
    for hand, part in sorted(hands.items()):
        c = part.candidates
        for key in ("success", "penetration_mm"):
            if key not in c.extras:
                raise ValueError(f"write_evaluated_dataset: hand {hand!r}'s candidates have no extra {key!r}")
        ok = np.asarray(c.extras["success"]) > 0
        acc = c.select(np.flatnonzero(ok))
        (tmp / hand).mkdir()
        save_grasps(tmp / hand / "candidates.grasps.safetensors", c)
        save_grasps(tmp / hand / "grasps.grasps.safetensors", acc)
        per_object: dict[str, int] = {}
        for o in acc.object_ids:
            per_object[o] = per_object.get(o, 0) + 1
        summary = {
            "hand": hand,
            "protocol": protocol,
            "accepted": len(acc),
            "candidates": len(c),
            "objects": len(set(c.object_ids)),
            "objects_with_grasps": len(per_object),
            "success_before": float(ok.mean()) if len(c) else 0.0,
            "penetration_mm_mean": float(np.mean(acc.extras["penetration_mm"])) if len(acc) else None,
            "diversity": float(joint_diversity(acc.joints)) if len(acc) > 1 else None,
            **part.summary,
        }
        atomic_write_json(tmp / hand / "summary.json", summary)
        (tmp / "configs" / f"{hand}.yaml").write_text(part.config)
        entries[hand] = {
            **{k: summary[k] for k in summary if k not in ("hand", "protocol")},
            "per_object": dict(sorted(per_object.items())),
            "config": f"configs/{hand}.yaml",
            "files": hand_files(hand),
        }
        objects = objects or c.meta.get("objects")
    write_manifest(
        tmp,
        {
            "name": name,
            "version": int(version),
            "created": datetime.date.today().isoformat(),
            "code_version": code_version(),
            "objects": objects,
            "protocol": protocol,
            "recipe": recipe,
            **dict(extra or {}),
            "hands": entries,
        },
    )
    open_dataset(tmp)  # verify before replacing anything
    replace_folder(out, tmp)
    return entries


def code_version() -> dict:
    """The intermash version and, in a git checkout, the commit (and whether the tree had changes)."""
    import subprocess
    from importlib.metadata import version

    from .errors import UsageError
    from .locations import project_dir

    out = {"intermash": version("intermash"), "commit": None, "dirty": None}
    try:
        root = project_dir()
        out["commit"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True
        ).stdout
        out["dirty"] = bool(status.strip())
    except (OSError, subprocess.CalledProcessError, UsageError):  # not a checkout: no commit to record
        pass
    return out


def default_dataset() -> Path:
    """The shipped dataset: the location ``dataset`` (``INTERMASH_DATASET``, default
    ``<project>/data/intermash-synth-v1``; :mod:`intermash_core.locations`)."""
    from .locations import location

    return location("dataset")
