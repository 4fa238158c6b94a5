"""MASH patch mathematics in torch: parameters -> points, batched over any leading dimensions, differentiable.

A patch seen from anchor ``p`` has an orientation ``R`` (local +z = view direction), a view cone whose boundary
is ``theta_b(phi) = pi * sigmoid(sum_k V_k F_k(phi))`` (Fourier basis of degree M) and a distance function
``d = sum_lm C_lm Y_lm`` (real SH of degree L). A direction at normalised polar coordinate ``u in [0, 1]`` and
azimuth ``phi`` has polar angle ``theta = u theta_b(phi)``; the SH are evaluated at ``(u pi / 2, phi)`` when
``stretch`` is on (the cone stretched to a hemisphere, which keeps the basis well conditioned for the narrow
cones of far anchors) or at ``(theta, phi)`` otherwise. The point is ``p + R q`` with ``q = d(...) dir(theta, phi)``,
optionally passed through MASH's inversion about ``(0, 0, -r)`` with radius ``2 r``, ``r = Y00 C00``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import torch

from intermash_core.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_rot6d,
    rot6d_to_matrix,
)

from .sh import fourier, num_fourier, num_sh, real_sh

__all__ = [
    "PatchSpec",
    "PatchGrid",
    "get_grid",
    "patch_grid",
    "decode_patches",
    "rotation_from_params",
    "rotation_to_params",
    "split_params",
]

Y00 = 0.5 / math.sqrt(math.pi)


@dataclasses.dataclass(frozen=True)
class PatchSpec:
    """How a patch is parameterised."""

    sh_degree: int = 2
    mask_degree: int = 3
    rotation: Literal["6d", "axis_angle"] = "6d"  # 6d: continuous, the first two matrix columns
    inversion: bool = False
    stretch: bool = True

    @property
    def n_rot(self) -> int:
        return 6 if self.rotation == "6d" else 3

    @property
    def n_sh(self) -> int:
        return num_sh(self.sh_degree)

    @property
    def n_mask(self) -> int:
        return num_fourier(self.mask_degree)

    @property
    def size(self) -> int:
        return self.n_rot + self.n_sh + self.n_mask


def split_params(params: torch.Tensor, spec: PatchSpec):
    """(..., size) -> rotation (..., n_rot), SH (..., n_sh), mask (..., n_mask)."""
    a, b = spec.n_rot, spec.n_rot + spec.n_sh
    return params[..., :a], params[..., a:b], params[..., b:]


def rotation_from_params(r: torch.Tensor, spec: PatchSpec) -> torch.Tensor:
    return rot6d_to_matrix(r) if spec.rotation == "6d" else axis_angle_to_matrix(r)


def rotation_to_params(R: torch.Tensor, spec: PatchSpec) -> torch.Tensor:
    return matrix_to_rot6d(R) if spec.rotation == "6d" else matrix_to_axis_angle(R)


def patch_grid(resolution: int, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample directions of a patch: ``u`` (R,) and ``phi`` (R,), roughly uniform in area, boundary ring included."""
    n_phi = max(3, int(math.ceil(math.sqrt(2.0 * resolution))))
    n_u = max(1, int(math.ceil(resolution / n_phi)))
    k = torch.arange(n_u, dtype=torch.float64)
    u = torch.sqrt((k + 0.5) / n_u)
    u[-1] = 1.0  # the boundary ring
    U, J = torch.meshgrid(u, torch.arange(n_phi, dtype=torch.float64), indexing="ij")
    phi = 2 * math.pi * (J + 0.5 * (torch.arange(n_u)[:, None] % 2)) / n_phi
    return U.reshape(-1)[:resolution].to(device=device, dtype=dtype), phi.reshape(-1)[:resolution].to(
        device=device, dtype=dtype
    )


def boundary(mask: torch.Tensor, phi: torch.Tensor, spec: PatchSpec) -> torch.Tensor:
    """theta_b at azimuths: mask (..., n_mask), phi (..., R) or (R,) -> (..., R)."""
    F = fourier(phi, spec.mask_degree)  # (..., R, n_mask)
    return math.pi * torch.sigmoid((F * mask[..., None, :]).sum(-1))


def sh_angle(u: torch.Tensor, theta: torch.Tensor, spec: PatchSpec) -> torch.Tensor:
    return u * (math.pi / 2) if spec.stretch else theta


class PatchGrid:
    """Sample directions of a patch with their bases precomputed (the SH basis is fixed when ``stretch`` is on)."""

    def __init__(self, resolution: int, spec: PatchSpec, device=None, dtype=torch.float32):
        self.u, self.phi = patch_grid(resolution, device=device, dtype=dtype)
        self.cos_phi, self.sin_phi = torch.cos(self.phi), torch.sin(self.phi)
        self.F = fourier(self.phi, spec.mask_degree)  # (R, n_mask)
        self.Y = (
            real_sh(self.u * (math.pi / 2), self.phi, spec.sh_degree) if spec.stretch else None
        )  # (R, n_sh)
        self.spec = spec


_GRIDS: dict = {}


def get_grid(resolution: int, spec: PatchSpec, device, dtype) -> PatchGrid:
    key = (resolution, spec, str(device), dtype)
    if key not in _GRIDS:
        _GRIDS[key] = PatchGrid(resolution, spec, device, dtype)
    return _GRIDS[key]


def decode_patches(
    params: torch.Tensor,
    anchors: torch.Tensor,
    u: torch.Tensor | None,
    phi: torch.Tensor | None,
    spec: PatchSpec,
    sh_degree: int | None = None,
    grid: PatchGrid | None = None,
    resolution: int | None = None,
) -> torch.Tensor:
    """Points of patches.

    Parameters
    ----------
    params : Tensor
        (..., size) patch parameters.
    anchors : Tensor
        (..., 3) anchor positions (broadcast against ``params``).
    u, phi : Tensor
        (R,) sample directions (see :func:`patch_grid`); or pass ``grid`` / ``resolution`` for a cached grid.
    sh_degree : int, optional
        Use only SH up to this degree (coarse-to-fine fitting).

    Returns
    -------
    Tensor
        (..., R, 3) points.
    """
    if grid is None:
        if u is None:
            grid = get_grid(resolution, spec, params.device, params.dtype)
        elif spec.stretch and u.ndim == 1:
            grid = PatchGrid.__new__(PatchGrid)
            grid.u, grid.phi, grid.spec = u, phi, spec
            grid.cos_phi, grid.sin_phi = torch.cos(phi), torch.sin(phi)
            grid.F = fourier(phi, spec.mask_degree)
            grid.Y = real_sh(u * (math.pi / 2), phi, spec.sh_degree)
    r, C, V = split_params(params, spec)
    R = rotation_from_params(r, spec)  # (..., 3, 3)
    L = spec.sh_degree if sh_degree is None else sh_degree
    n = num_sh(L)
    if grid is not None:
        u, phi = grid.u, grid.phi
        tb = math.pi * torch.sigmoid(V @ grid.F.T)  # (..., R)
        theta = u * tb
        if grid.Y is not None:
            d = C[..., :n] @ grid.Y[:, :n].T  # (..., R)
        else:
            d = (real_sh(theta, phi.expand_as(theta), L) * C[..., None, :n]).sum(-1)
        cp, sp = grid.cos_phi, grid.sin_phi
    else:
        tb = boundary(V, phi, spec)
        theta = u * tb
        Y = real_sh(sh_angle(u, theta, spec), phi.expand_as(theta), L)
        d = (Y * C[..., None, :n]).sum(-1)
        cp, sp = torch.cos(phi), torch.sin(phi)
    st = torch.sin(theta)
    q = torch.stack([st * cp, st * sp, torch.cos(theta)], -1) * d[..., None]  # (..., R, 3)
    if spec.inversion:
        rr = (Y00 * C[..., :1])[..., None]  # (..., 1, 1)
        c = torch.zeros_like(q)
        c[..., 2] = -rr[..., 0]
        diff = q - c
        q = c + (4 * rr**2) / (diff * diff).sum(-1, keepdim=True).clamp_min(1e-12) * diff
    return anchors[..., None, :] + q @ R.transpose(-1, -2)
