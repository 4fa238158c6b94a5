"""The on-disk grasp file every command reads and writes: ``*.grasps.safetensors``.

Layout (schema ``intermash.grasps``, version :data:`SCHEMA_VERSION`):

* tensors ``root_pose`` (N, 4, 4) float64, ``joints`` (N, J) float64, ``object_scales`` (N,) float64, and
  ``extras.<key>`` (N, ...) for each extra array;
* safetensors metadata (all strings): ``schema`` = ``intermash.grasps``, ``schema_version``, ``hand``,
  ``joint_names`` (JSON list), ``object_ids`` (JSON list), ``meta`` (JSON object).

Not a pickle: loading never executes code. Files are written to a temporary file and renamed, so a crash
never leaves a partial file. A file with another schema version raises
:class:`~intermash_core.errors.SchemaVersionError`.
"""

from __future__ import annotations

import json
from pathlib import Path

from .errors import DataFormatError, SchemaVersionError
from .files import atomic_write_bytes, canonical_safetensors
from .types import GraspBatch

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "SUFFIX",
    "save_grasps",
    "load_grasps",
    "grasp_files",
    "read_schema_file",
    "grasps_hash",
]

SCHEMA = "intermash.grasps"
SCHEMA_VERSION = 1
SUFFIX = ".grasps.safetensors"


def grasps_hash(grasps: GraspBatch) -> str:
    """Hash of everything of the grasps an evaluation reads (poses, joints, joint order, objects, scales): what
    an evaluation folder's ``run.json`` records as ``grasps_hash``, so that any reader of the folder can tell
    whether a grasp file is the one evaluated."""
    import hashlib

    import numpy as np

    h = hashlib.sha256()
    for a in (grasps.joints, grasps.root_pose, grasps.object_scales):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    h.update(json.dumps([list(grasps.joint_names), list(grasps.object_ids)]).encode())
    return h.hexdigest()[:16]


def save_grasps(path: str | Path, batch: GraspBatch) -> Path:
    """Write ``batch`` to ``path`` atomically and return the path."""
    import numpy as np
    from safetensors.numpy import save

    tensors = {
        "root_pose": np.ascontiguousarray(batch.root_pose, dtype=np.float64),
        "joints": np.ascontiguousarray(batch.joints, dtype=np.float64),
        "object_scales": np.ascontiguousarray(batch.object_scales, dtype=np.float64),
    }
    for k, v in batch.extras.items():
        v = np.asarray(v)
        if v.dtype == bool:
            v = v.astype(np.uint8)
        tensors[f"extras.{k}"] = np.ascontiguousarray(v)
    meta = {
        "schema": SCHEMA,
        "schema_version": str(SCHEMA_VERSION),
        "hand": batch.hand,
        "joint_names": json.dumps(list(batch.joint_names)),
        "object_ids": json.dumps(list(batch.object_ids)),
        "meta": json.dumps(batch.meta, default=str),
    }
    return atomic_write_bytes(path, canonical_safetensors(save(tensors, metadata=meta)))


def read_schema_file(
    path: str | Path,
    schema: str,
    version: int,
    *,
    framework: str,
    kind: str,
    suffix: str,
    tensors: bool = True,
) -> tuple[dict, dict]:
    """Read a schema-versioned safetensors file: returns ``(metadata, tensors)`` after checking both fields.

    The one reader behind every intermash safetensors container (grasp files here, token shards in the data
    plugin, the viewer's shard headers). ``framework`` is safetensors' (``"numpy"`` or ``"pt"``); ``kind`` and
    ``suffix`` name the file in the messages; ``tensors=False`` reads and checks the header only (the tensors
    returned are ``{}``).

    Raises
    ------
    DataFormatError
        The file is missing, not a safetensors file, or its ``schema`` field is not ``schema``.
    SchemaVersionError
        Its ``schema_version`` is not ``version``.
    """
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{kind} {str(path)!r} does not exist")
    try:
        with safe_open(str(path), framework=framework) as f:
            meta = f.metadata() or {}
            arrays = {k: f.get_tensor(k) for k in f.keys()} if tensors else {}
    except Exception as exc:
        raise DataFormatError(f"{path}: not a readable {kind} ({exc}); expected a {suffix} file") from exc
    if meta.get("schema") != schema:
        raise DataFormatError(
            f"{path}: metadata field 'schema' is {meta.get('schema')!r}, expected {schema!r}"
        )
    if meta.get("schema_version") != str(version):
        raise SchemaVersionError(
            f"{path}: {kind} schema_version {meta.get('schema_version')!r} is not supported by this "
            f"intermash (reads version {version}); convert it with the intermash version that wrote it"
        )
    return meta, arrays


def load_grasps(path: str | Path) -> GraspBatch:
    """Read a grasp file written by :func:`save_grasps`.

    Raises
    ------
    DataFormatError
        The file is missing, not a safetensors file, or lacks a required field (named in the message).
    SchemaVersionError
        The file's schema version is not :data:`SCHEMA_VERSION`.
    """
    import numpy as np

    meta, tensors = read_schema_file(
        path, SCHEMA, SCHEMA_VERSION, framework="numpy", kind="grasp file", suffix=SUFFIX
    )
    for field in ("hand", "joint_names", "object_ids"):
        if field not in meta:
            raise DataFormatError(f"{path}: metadata field {field!r} is missing")
    for field in ("root_pose", "joints", "object_scales"):
        if field not in tensors:
            raise DataFormatError(f"{path}: tensor {field!r} is missing")
    try:
        joint_names = json.loads(meta["joint_names"])
        object_ids = json.loads(meta["object_ids"])
        extra_meta = json.loads(meta.get("meta", "{}"))
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{path}: a metadata field is not valid JSON ({exc})") from exc
    extras = {k[len("extras.") :]: v for k, v in tensors.items() if k.startswith("extras.")}
    try:
        return GraspBatch(
            hand=meta["hand"],
            joint_names=tuple(joint_names),
            object_ids=object_ids,
            object_scales=tensors["object_scales"],
            root_pose=tensors["root_pose"],
            joints=tensors["joints"],
            extras={k: np.asarray(v) for k, v in extras.items()},
            meta=extra_meta,
        )
    except DataFormatError as exc:
        raise DataFormatError(f"{path}: {exc}") from exc


def grasp_files(path: str | Path) -> list[Path]:
    """Return the grasp files at ``path``: the file itself, or every ``*.grasps.safetensors`` in a folder."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.rglob(f"*{SUFFIX}"))
        if not files:
            raise DataFormatError(f"folder {str(path)!r} contains no {SUFFIX} files")
        return files
    if not path.exists():
        raise DataFormatError(f"{str(path)!r} does not exist")
    return [path]
