"""Token files (``*.tokens.safetensors``): the fitted tokens of a shard of grasps, with their ground truth.

Tensors: ``tokens`` (N, n, D) float32, ``loss`` (N,), ``object_scales`` (N,), ``grasp_index`` (N,) (position in
the source grasp file, or the sample index), and the ground truth ``root_pose`` (N, 4, 4) / ``joints`` (N, J)
when the tokens were encoded from grasps (sampled tokens have none: ``kind`` = ``"sampled"``). Metadata
(strings): ``schema`` ``intermash.tokens``, ``schema_version``, ``kind``, ``representation``,
``representation_config`` (JSON), ``layout`` (JSON), ``hand``, ``joint_names`` (JSON), ``object_ids`` (JSON),
``source`` (grasp file or checkpoint), ``failed`` (JSON list of ``[index, loss]`` left out), ``objects`` (the
object-set reference). Written atomically; the schema version is checked on load.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from intermash_core.errors import DataFormatError
from intermash_core.files import atomic_write_bytes, canonical_safetensors
from intermash_core.grasp_file import read_schema_file

__all__ = ["TokenShard", "save_tokens", "load_tokens", "SCHEMA", "SCHEMA_VERSION", "SUFFIX"]

SCHEMA = "intermash.tokens"
SCHEMA_VERSION = 1
SUFFIX = ".tokens.safetensors"


@dataclasses.dataclass
class TokenShard:
    """A shard of token sequences (see the module docstring); ``root_pose`` / ``joints`` are ``None`` for
    sampled tokens."""

    tokens: torch.Tensor
    loss: torch.Tensor
    root_pose: np.ndarray | None
    joints: np.ndarray | None
    object_scales: np.ndarray
    grasp_index: np.ndarray
    representation: str
    representation_config: dict
    layout: dict
    hand: str
    joint_names: list[str]
    object_ids: list[str]
    source: str = ""
    failed: list = dataclasses.field(default_factory=list)
    objects: dict | None = None  # the source grasp file's object set reference ({"set", "options"})

    def __len__(self) -> int:
        return int(self.tokens.shape[0])

    @property
    def kind(self) -> str:
        """``"encoded"`` (with ground-truth poses) or ``"sampled"``."""
        return "encoded" if self.joints is not None else "sampled"


def save_tokens(path: str | Path, s: TokenShard) -> Path:
    from safetensors.torch import save

    t = {
        "tokens": s.tokens.float().contiguous(),
        "loss": s.loss.double().contiguous(),
        "object_scales": torch.as_tensor(s.object_scales, dtype=torch.float64).contiguous(),
        "grasp_index": torch.as_tensor(s.grasp_index, dtype=torch.int64).contiguous(),
    }
    if (s.root_pose is None) != (s.joints is None):
        raise DataFormatError(f"{path}: a token shard has both root_pose and joints or neither")
    if s.joints is not None:
        t["root_pose"] = torch.as_tensor(s.root_pose, dtype=torch.float64).contiguous()
        t["joints"] = torch.as_tensor(s.joints, dtype=torch.float64).contiguous()
    meta = {
        "schema": SCHEMA,
        "schema_version": str(SCHEMA_VERSION),
        "kind": s.kind,
        "representation": s.representation,
        "representation_config": json.dumps(s.representation_config),
        "layout": json.dumps(s.layout),
        "hand": s.hand,
        "joint_names": json.dumps(s.joint_names),
        "object_ids": json.dumps(s.object_ids),
        "source": s.source,
        "failed": json.dumps(s.failed),
        "objects": json.dumps(s.objects),
    }
    return atomic_write_bytes(path, canonical_safetensors(save(t, metadata=meta)))


def load_tokens(path: str | Path) -> TokenShard:
    meta, t = read_schema_file(path, SCHEMA, SCHEMA_VERSION, framework="pt", kind="token file", suffix=SUFFIX)
    kind = meta.get("kind", "encoded")
    needed = ["tokens", "loss", "object_scales", "grasp_index"] + (
        ["root_pose", "joints"] if kind == "encoded" else []
    )
    for k in needed:
        if k not in t:
            raise DataFormatError(f"{path}: tensor {k!r} is missing")
    return TokenShard(
        t["tokens"],
        t["loss"],
        t["root_pose"].numpy() if kind == "encoded" else None,
        t["joints"].numpy() if kind == "encoded" else None,
        t["object_scales"].numpy(),
        t["grasp_index"].numpy(),
        meta["representation"],
        json.loads(meta["representation_config"]),
        json.loads(meta["layout"]),
        meta["hand"],
        json.loads(meta["joint_names"]),
        json.loads(meta["object_ids"]),
        meta.get("source", ""),
        json.loads(meta.get("failed", "[]")),
        json.loads(meta.get("objects", "null")),
    )
