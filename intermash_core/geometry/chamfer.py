"""The single home of the L1 Chamfer distance (the representation's fitting loss, IK, VAE, benchmarks, reports).

L1 Chamfer of point sets ``a`` and ``b``: the mean nearest-neighbour distance from ``a`` to ``b`` plus the mean
from ``b`` to ``a`` (metres, not squared).
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["chamfer_l1", "chamfer_l1_np"]


def chamfer_l1(a: torch.Tensor, b: torch.Tensor, b_mask: torch.Tensor | None = None, eps: float = 1e-8):
    """Batched, differentiable L1 Chamfer: a (..., R, 3), b (..., K, 3) -> (...).

    Nearest neighbours are found without autograd; the distances of the matched pairs carry the gradient (the
    gradient of a minimum flows through its argmin anyway), which makes the backward pass cheap. ``b_mask``
    (..., K) marks which points of ``b`` exist (invalid ones are neither matched nor averaged). ``eps`` keeps
    the square root differentiable at zero distance.
    """
    lead = a.shape[:-2]
    A = a.reshape(-1, *a.shape[-2:])  # (M, R, 3)
    B = b.reshape(-1, *b.shape[-2:])  # (M, K, 3)
    bm = None
    with torch.no_grad():
        d2 = torch.cdist(A, B)  # (M, R, K)
        if b_mask is not None:
            bm = b_mask.reshape(-1, b.shape[-2]).bool()
            if bm.all():
                bm = None  # nothing to mask (and no per-set weighting needed)
            else:
                d2.masked_fill_(~bm[:, None, :], float("inf"))
        # min(dim).indices is about twice as fast as argmin on CPU, and reducing over dim 1 needs no transpose copy
        ia = d2.min(-1).indices  # (M, R): nearest b of each a
        ib = d2.min(1).indices  # (M, K): nearest a of each b
    nb = torch.gather(B, 1, ia[..., None].expand(-1, -1, 3))  # (M, R, 3)
    na = torch.gather(A, 1, ib[..., None].expand(-1, -1, 3))  # (M, K, 3)
    ab = torch.sqrt(((A - nb) ** 2).sum(-1) + eps).mean(-1)  # (M,)
    ba_all = torch.sqrt(((B - na) ** 2).sum(-1) + eps)  # (M, K)
    if bm is not None:
        m = bm.to(ba_all.dtype)
        ba = (ba_all * m).sum(-1) / m.sum(-1).clamp_min(1)
    else:
        ba = ba_all.mean(-1)
    return (ab + ba).reshape(lead)


def chamfer_l1_np(a: np.ndarray, b: np.ndarray, workers: int = 1) -> float:
    """Exact L1 Chamfer of two (P, 3) and (Q, 3) point clouds with k-d trees (for reports; float64)."""
    from scipy.spatial import cKDTree

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return float(
        cKDTree(b).query(a, workers=workers)[0].mean() + cKDTree(a).query(b, workers=workers)[0].mean()
    )
