"""The single home of rotation conversions (6-D <-> matrix, axis-angle, Euler, Umeyama alignment)."""

from __future__ import annotations

import torch

__all__ = [
    "rot6d_to_matrix",
    "matrix_to_rot6d",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "umeyama",
    "align_vectors",
]


def rot6d_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3). The 6 numbers are the first two *columns* of the matrix (Zhou et al. 2019),
    made orthonormal by Gram-Schmidt; continuous and differentiable."""
    a, b = r6[..., 0:3], r6[..., 3:6]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    z = torch.linalg.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def matrix_to_rot6d(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle (Rodrigues) -> (..., 3, 3)."""
    theta = aa.norm(dim=-1, keepdim=True)  # (..., 1)
    k = aa / theta.clamp_min(1e-12)
    K = torch.zeros(*aa.shape[:-1], 3, 3, dtype=aa.dtype, device=aa.device)
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(K)
    small = (theta[..., None] < 1e-8).to(aa.dtype)
    return eye + (s * K + (1 - c) * (K @ K)) * (1 - small)


def matrix_to_axis_angle(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) (the log map; the trace is clamped for stability)."""
    cos = ((R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1) / 2).clamp(-1 + 1e-7, 1 - 1e-7)
    theta = torch.acos(cos)
    w = torch.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    return w * (theta / (2 * torch.sin(theta)).clamp_min(1e-9))[..., None]


def umeyama(src: torch.Tensor, dst: torch.Tensor, weights: torch.Tensor | None = None):
    """Closed-form rigid alignment (rotation + translation, no scale) of src onto dst (Umeyama 1991).

    Parameters
    ----------
    src, dst : Tensor
        (B, N, 3) corresponding points.
    weights : Tensor, optional
        (B, N) non-negative weights.

    Returns
    -------
    R : Tensor
        (B, 3, 3) with ``dst ~ src @ R^T + t``.
    t : Tensor
        (B, 3).
    """
    w = torch.ones(src.shape[:2], dtype=src.dtype, device=src.device) if weights is None else weights
    w = w / w.sum(1, keepdim=True).clamp_min(1e-12)
    mu_s = (w[..., None] * src).sum(1)
    mu_d = (w[..., None] * dst).sum(1)
    S = torch.einsum("bn,bni,bnj->bij", w, dst - mu_d[:, None], src - mu_s[:, None])  # (B, 3, 3)
    U, _, Vh = torch.linalg.svd(S)
    d = torch.sign(torch.det(U @ Vh))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    R = U @ D @ Vh
    t = mu_d - torch.einsum("bij,bj->bi", R, mu_s)
    return R, t


def align_vectors(src: torch.Tensor, dst: torch.Tensor, roll: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations taking the unit vector ``src`` (3,) onto ``dst`` (B, 3), then rolling by ``roll`` (B,)
    radians about ``dst`` (Rodrigues; the antiparallel case rotates by pi about an axis orthogonal to ``src``)."""
    src = src / src.norm()
    dst = dst / dst.norm(dim=-1, keepdim=True)
    v = torch.linalg.cross(src.expand_as(dst), dst)
    c = (dst * src).sum(-1)
    K = torch.zeros(dst.shape[0], 3, 3, dtype=dst.dtype, device=dst.device)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    eye = torch.eye(3, dtype=dst.dtype, device=dst.device).expand_as(K)
    R = eye + K + K @ K / (1 + c).clamp_min(1e-6)[:, None, None]
    # antiparallel case: rotate by pi about any axis orthogonal to src
    anti = c < -0.9999
    if anti.any():
        o = src.new_tensor([1.0, 0, 0]) if abs(float(src[0])) < 0.9 else src.new_tensor([0, 1.0, 0])
        o = o - (o @ src) * src
        o = o / o.norm()
        R[anti] = 2 * torch.outer(o, o) - torch.eye(3, dtype=dst.dtype, device=dst.device)
    # roll about dst
    k = dst
    Kr = torch.zeros_like(K)
    Kr[:, 0, 1], Kr[:, 0, 2], Kr[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kr[:, 1, 0], Kr[:, 2, 0], Kr[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    Rr = eye + torch.sin(roll)[:, None, None] * Kr + (1 - torch.cos(roll))[:, None, None] * (Kr @ Kr)
    return Rr @ R
