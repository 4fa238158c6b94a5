"""Rigid transforms of point sets (the single home of pose-a-point-by-its-link)."""

from __future__ import annotations

import torch

__all__ = ["pose_link_points", "transform_points", "invert_rigid"]


def pose_link_points(T: torch.Tensor, link_index: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
    """Move points attached to links by the links' poses.

    Parameters
    ----------
    T : Tensor
        (B, L, 4, 4) link poses.
    link_index : Tensor
        (P,) int64 link of each point.
    local : Tensor
        (P, 3) points in their link frames.

    Returns
    -------
    Tensor
        (B, P, 3). Computed link by link (one small matmul per link), never materialising a (B, P, 4, 4)
        gather of the transforms; differentiable in ``T`` and ``local``. Points already grouped by link
        (``link_index`` non-decreasing) skip the sort and its inverse permutation.
    """
    local = local.to(T)
    presorted = bool((link_index[1:] >= link_index[:-1]).all()) if len(link_index) > 1 else True
    order = None if presorted else torch.argsort(link_index, stable=True)
    li = link_index if presorted else link_index[order]
    links, counts = torch.unique_consecutive(li, return_counts=True)
    pts = local if presorted else local[order]
    chunks = []
    start = 0
    for lk, n in zip(links.tolist(), counts.tolist()):
        x = pts[start : start + n]  # (n, 3)
        R, t = T[:, lk, :3, :3], T[:, lk, :3, 3]  # (B, 3, 3), (B, 3)
        chunks.append(torch.matmul(x, R.transpose(1, 2)) + t[:, None])  # (B, n, 3)
        start += n
    out = torch.cat(chunks, dim=1)  # (B, P, 3) in sorted order
    if presorted:
        return out
    inverse = torch.empty_like(order)
    inverse[order] = torch.arange(len(order), device=order.device)
    return out[:, inverse]


def transform_points(T: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) poses applied to (B, P, 3) points -> (B, P, 3)."""
    return torch.matmul(x, T[:, :3, :3].transpose(1, 2)) + T[:, None, :3, 3]


def invert_rigid(T: torch.Tensor) -> torch.Tensor:
    """Inverse of (..., 4, 4) rigid transforms."""
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = torch.zeros_like(T)
    out[..., :3, :3] = R.transpose(-1, -2)
    out[..., :3, 3] = -(R.transpose(-1, -2) @ t[..., None])[..., 0]
    out[..., 3, 3] = 1
    return out
