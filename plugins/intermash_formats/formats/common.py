"""Helpers shared by the public-format importers: safe torch loading, field checks, root-pose conversion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from intermash_core.errors import DataFormatError

__all__ = ["load_pt", "require", "base_to_root", "root_to_base"]


def load_pt(path: Path):
    """``torch.load`` with ``weights_only=True`` (tensors and plain containers only; no code runs)."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path} does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise DataFormatError(
            f"{path}: not a readable .pt file ({type(exc).__name__}: {str(exc).splitlines()[0]})"
        ) from None


def require(cond: bool, path, field: str, what: str):
    if not cond:
        raise DataFormatError(f"{path}: field {field!r} {what}")


def base_to_root(hand, q: np.ndarray, base_pose: np.ndarray, base_link: str) -> np.ndarray:
    """Root poses (pose of ``hand.base_link``) from poses of ``base_link`` of the same hand: (N, 4, 4)."""
    if base_link == hand.base_link:
        return base_pose
    with torch.no_grad():
        T = (
            hand.link_poses(torch.as_tensor(q, dtype=hand.dtype))[:, hand.link_names.index(base_link)]
            .double()
            .numpy()
        )
    return base_pose @ np.linalg.inv(T)


def root_to_base(hand, q: np.ndarray, root: np.ndarray, base_link: str) -> np.ndarray:
    if base_link == hand.base_link:
        return root
    with torch.no_grad():
        T = (
            hand.link_poses(torch.as_tensor(q, dtype=hand.dtype))[:, hand.link_names.index(base_link)]
            .double()
            .numpy()
        )
    return root @ T
