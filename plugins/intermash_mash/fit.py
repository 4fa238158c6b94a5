"""Fitting patch parameters to point sets (encode): closed-form initialisation, then coarse-to-fine refinement.

Initialisation (per patch, float64): the view direction is the direction to the points' centroid; the view-cone
boundary is a Fourier fit of the largest polar angle per azimuth sector; the SH coefficients are the linear
least-squares fit of the points' distances at their normalised polar angles. Refinement: Adam on the per-patch
L1 Chamfer distance between decoded points and the patch's points (correspondence is known, so no global nearest
neighbour search), with the SH degree raised 0 -> 1 -> 2 when the loss stops improving (or all degrees at once
with ``schedule="direct"``). Batched over grasps x anchors; CPU or CUDA.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import torch

from intermash_core.geometry.chamfer import chamfer_l1

from .patches import Y00, PatchSpec, boundary, decode_patches, rotation_to_params, sh_angle
from .sh import fourier, num_sh, real_sh

__all__ = ["FitConfig", "fit_patches"]


@dataclasses.dataclass
class FitConfig:
    """Options of patch fitting."""

    schedule: Literal["coarse_to_fine", "direct"] = "coarse_to_fine"  # direct: all SH degrees from the start
    iterations: int = 40  # refinement steps of the last degree stage (at most)
    coarse_iterations: int = 15  # refinement steps of each earlier (coarse) stage (at most)
    lr: float = 0.003
    plateau_window: int = 8
    plateau_tol: float = 0.01  # a stage ends when the loss improved less than this fraction over the window
    resolution: int = 48  # decoded points per patch during refinement
    refine_points: int = (
        64  # patch points used by the refinement (the first ones; all are used for the closed form)
    )
    mask_bins: int = 16  # azimuth sectors for the boundary initialisation
    mask_margin: float = 1.0  # boundary initialised this much outside the outermost point per sector
    cover_quantile: float = 0.8  # then raised until this fraction of the points is inside the cone
    lr_rotation: float = 0.002
    lr_sh: float = 0.0015
    lr_mask: float = 0.01
    ridge: float = 1e-3  # on the SH coefficients above degree 0, per point
    refine: bool = True


def _frames(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit view directions -> (..., 3, 3) rotations with z = v."""
    z = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    ref = torch.zeros_like(z)
    ref[..., 2] = 1.0
    alt = torch.zeros_like(z)
    alt[..., 0] = 1.0
    ref = torch.where((z[..., 2:3].abs() > 0.9), alt, ref)
    x = torch.linalg.cross(ref, z, dim=-1)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    y = torch.linalg.cross(z, x, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def _lstsq(A: torch.Tensor, b: torch.Tensor, w: torch.Tensor, ridge: float, free: int = 0) -> torch.Tensor:
    """Weighted ridge least squares, batched: A (..., K, n), b (..., K), w (..., K) -> (..., n).

    The ridge is scaled by the number of points and spares the first ``free`` coefficients (the mean distance)."""
    Aw = A * w[..., None]
    lam = torch.full((A.shape[-1],), ridge, dtype=A.dtype, device=A.device)
    lam[:free] = 1e-12
    AtA = Aw.transpose(-1, -2) @ A + torch.diag(lam) * w.sum(-1, keepdim=True)[..., None].clamp_min(1)
    Atb = (Aw * b[..., None]).sum(-2)
    return torch.linalg.solve(AtA, Atb[..., None])[..., 0]


def _local(points, anchors, R):
    y = points - anchors[..., None, :]  # (..., K, 3)
    loc = torch.einsum("...ji,...kj->...ki", R, y)  # R^T y
    rho = loc.norm(dim=-1).clamp_min(1e-9)
    theta = torch.acos((loc[..., 2] / rho).clamp(-1, 1))
    phi = torch.atan2(loc[..., 1], loc[..., 0]) % (2 * math.pi)
    return rho, theta, phi


def init_patches(points, mask, anchors, spec: PatchSpec, cfg: FitConfig, degree: int | None = None):
    """Closed-form parameters (..., size) for points (..., K, 3) with validity mask (..., K) seen from anchors (..., 3)."""
    dt = torch.float64
    P, M, A = points.to(dt), mask.to(dt), anchors.to(dt)
    cnt = M.sum(-1, keepdim=True).clamp_min(1)
    cen = (P * M[..., None]).sum(-2) / cnt
    R = _frames(cen - A)
    rho, theta, phi = _local(P, A, R)
    if spec.inversion:
        r0 = (rho * M).sum(-1, keepdim=True) / cnt
        # invert the points (the inversion is an involution) so the fitted d describes the inverted patch
        y = torch.einsum("...ji,...kj->...ki", R, P - A[..., None, :])
        c = torch.zeros_like(y)
        c[..., 2] = -r0
        diff = y - c
        y = c + (4 * r0[..., None] ** 2) / (diff * diff).sum(-1, keepdim=True).clamp_min(1e-12) * diff
        rho = y.norm(dim=-1).clamp_min(1e-9)
        theta = torch.acos((y[..., 2] / rho).clamp(-1, 1))
        phi = torch.atan2(y[..., 1], y[..., 0]) % (2 * math.pi)
    # boundary: the largest polar angle per azimuth sector, Fourier-fitted in logit space
    nb = cfg.mask_bins
    sector = (phi / (2 * math.pi) * nb).long().clamp(0, nb - 1)
    tmax = torch.zeros(*theta.shape[:-1], nb, dtype=dt, device=theta.device)
    tmax = tmax.scatter_reduce(-1, sector, theta * M, reduce="amax", include_self=True)
    overall = (theta * M).amax(-1, keepdim=True)
    tmax = torch.where(tmax > 0, tmax, overall)
    tmax = (tmax * cfg.mask_margin).clamp(1e-3, math.pi - 1e-3)
    centres = (torch.arange(nb, dtype=dt, device=theta.device) + 0.5) / nb * 2 * math.pi
    F = fourier(centres, spec.mask_degree).expand(*tmax.shape[:-1], nb, spec.n_mask)
    logit = torch.log(tmax / math.pi) - torch.log1p(-tmax / math.pi)
    V = _lstsq(F, logit, torch.ones_like(logit), 1e-6)
    # raise the boundary until (nearly) every point is inside the cone: the decoded patch must cover the patch
    Fp = fourier(phi, spec.mask_degree)  # (..., K, n_mask)
    lp = torch.log(theta.clamp(1e-6, math.pi - 1e-6) / math.pi) - torch.log1p(
        -theta.clamp(1e-6, math.pi - 1e-6) / math.pi
    )
    excess = (lp - (Fp * V[..., None, :]).sum(-1)).masked_fill(M == 0, -1e9)
    V = V.clone()
    V[..., 0] = V[..., 0] + torch.quantile(excess, cfg.cover_quantile, dim=-1).clamp_min(0)
    # SH: least squares of the distances at the normalised polar angles
    tb = boundary(V, phi, spec)
    u = (theta / tb).clamp(0, 1)
    L = spec.sh_degree if degree is None else degree
    Y = real_sh(sh_angle(u, theta, spec), phi, L)  # (..., K, nL)
    C = torch.zeros(*theta.shape[:-1], spec.n_sh, dtype=dt, device=theta.device)
    C[..., : num_sh(L)] = _lstsq(Y, rho, M, cfg.ridge, free=1)
    return torch.cat([rotation_to_params(R, spec), C, V], dim=-1)


def fit_patches(points, mask, anchors, spec: PatchSpec, cfg: FitConfig, dtype=torch.float32):
    """Fit patches; returns ``(params (..., size) float64, loss (...))`` where loss is the per-patch L1 Chamfer (m)."""
    dev = points.device
    from .patches import get_grid

    grid = get_grid(cfg.resolution, spec, dev, dtype)
    stages = [0, 1, 2][: spec.sh_degree + 1] if cfg.schedule == "coarse_to_fine" else [spec.sh_degree]
    k = min(cfg.refine_points, points.shape[-2])
    pts, msk, anc = (
        points[..., :k, :].to(dtype).contiguous(),
        mask[..., :k].bool().contiguous(),
        anchors.to(dtype),
    )
    params = init_patches(
        points, mask, anchors, spec, cfg, degree=stages[0] if cfg.refine else spec.sh_degree
    )
    if not cfg.refine:
        with torch.no_grad():
            loss = chamfer_l1(decode_patches(params.to(dtype), anc, None, None, spec, grid=grid), pts, msk)
        return params, loss
    x = params.to(dtype).clone().requires_grad_(True)
    lrs = torch.zeros(spec.size, dtype=dtype, device=dev)
    lrs[: spec.n_rot] = cfg.lr_rotation
    lrs[spec.n_rot : spec.n_rot + spec.n_sh] = cfg.lr_sh
    lrs[spec.n_rot + spec.n_sh :] = cfg.lr_mask
    with torch.no_grad():
        best_loss = chamfer_l1(
            decode_patches(x, anc, None, None, spec, sh_degree=stages[0], grid=grid), pts, msk
        )
    best = x.detach().clone()
    for si, deg in enumerate(stages):
        if si > 0:
            # warm start the new degree: least squares of all coefficients up to it, keeping orientation and mask
            with torch.no_grad():
                x.data = _resolve_sh(best.double(), points, mask, anchors, spec, cfg, deg).to(dtype)
                best_loss = chamfer_l1(
                    decode_patches(x, anc, None, None, spec, sh_degree=deg, grid=grid), pts, msk
                )
                best = x.detach().clone()
        keep = torch.zeros(spec.size, dtype=dtype, device=dev)
        keep[: spec.n_rot] = 1
        keep[spec.n_rot : spec.n_rot + num_sh(deg)] = 1
        keep[spec.n_rot + spec.n_sh :] = 1
        # Adam with one learning rate per parameter group (orientation, SH in metres, mask logits)
        m1 = torch.zeros_like(x)
        m2 = torch.zeros_like(x)
        history = []
        n_it = cfg.iterations if si == len(stages) - 1 else cfg.coarse_iterations
        for it in range(n_it):
            if x.grad is not None:
                x.grad = None
            per = chamfer_l1(decode_patches(x, anc, None, None, spec, sh_degree=deg, grid=grid), pts, msk)
            per.sum().backward()
            with torch.no_grad():
                improved = per < best_loss
                best = torch.where(improved[..., None], x.detach(), best)
                best_loss = torch.where(improved, per, best_loss)
                g = (x.grad * keep).nan_to_num_(0.0)
                m1.mul_(0.9).add_(g, alpha=0.1)
                m2.mul_(0.999).addcmul_(g, g, value=0.001)
                mh = m1 / (1 - 0.9 ** (it + 1))
                vh = m2 / (1 - 0.999 ** (it + 1))
                x -= lrs * mh / (vh.sqrt() + 1e-12)
            history.append(float(per.detach().mean()))
            w = cfg.plateau_window
            if len(history) > w and history[-w - 1] - history[-1] < cfg.plateau_tol * history[-w - 1]:
                break
        x = best.clone().requires_grad_(True)
    with torch.no_grad():
        # the refinement sees a subset of the points; per patch, keep the full-degree closed form where it fits
        # all points better (so refining never makes a patch worse than not refining)
        closed = params if stages[0] == spec.sh_degree else init_patches(points, mask, anchors, spec, cfg)
        pa, ma = points.to(dtype), mask.bool()
        full_r = chamfer_l1(decode_patches(best, anc, None, None, spec, grid=grid), pa, ma)
        full_c = chamfer_l1(decode_patches(closed.to(dtype), anc, None, None, spec, grid=grid), pa, ma)
        best = torch.where((full_c < full_r)[..., None], closed.to(dtype), best)
        loss = chamfer_l1(decode_patches(best, anc, None, None, spec, grid=grid), pts, msk)
    return best.double(), loss


def _resolve_sh(params, points, mask, anchors, spec: PatchSpec, cfg: FitConfig, degree: int):
    """Re-fit the SH coefficients up to ``degree`` by least squares for the current orientation and mask."""
    from .patches import rotation_from_params, split_params

    dt = torch.float64
    r, C, V = split_params(params, spec)
    R = rotation_from_params(r, spec)
    P, M, A = points.to(dt), mask.to(dt), anchors.to(dt)
    rho, theta, phi = _local(P, A, R)
    if spec.inversion:
        rr = Y00 * C[..., :1]
        y = torch.einsum("...ji,...kj->...ki", R, P - A[..., None, :])
        c = torch.zeros_like(y)
        c[..., 2] = -rr
        diff = y - c
        y = c + (4 * rr[..., None] ** 2) / (diff * diff).sum(-1, keepdim=True).clamp_min(1e-12) * diff
        rho = y.norm(dim=-1).clamp_min(1e-9)
        theta = torch.acos((y[..., 2] / rho).clamp(-1, 1))
        phi = torch.atan2(y[..., 1], y[..., 0]) % (2 * math.pi)
    tb = boundary(V, phi, spec)
    u = (theta / tb).clamp(0, 1)
    Y = real_sh(sh_angle(u, theta, spec), phi, degree)
    C = C.clone()
    C[..., : num_sh(degree)] = _lstsq(Y, rho, M, cfg.ridge, free=1)
    C[..., num_sh(degree) :] = 0
    return torch.cat([r, C, V], dim=-1)
