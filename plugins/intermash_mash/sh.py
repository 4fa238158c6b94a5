"""Real spherical harmonics (orthonormal, degree <= 4) and the Fourier basis of the view-cone boundary.

Order of coefficients: l = 0..L, m = -l..l (so index l^2 + l + m). Y_lm is orthonormal over the sphere.
"""

from __future__ import annotations

import math

import torch

__all__ = ["num_sh", "real_sh", "fourier", "num_fourier"]


def num_sh(degree: int) -> int:
    return (degree + 1) ** 2


def num_fourier(degree: int) -> int:
    return 2 * degree + 1


def real_sh(theta: torch.Tensor, phi: torch.Tensor, degree: int) -> torch.Tensor:
    """Real SH at polar angle ``theta`` and azimuth ``phi`` (same shapes ``S``) -> ``S + ((degree + 1)^2,)``."""
    if degree > 4:
        raise ValueError("real_sh supports degree <= 4")
    theta, phi = torch.broadcast_tensors(theta, phi)
    ct, st = torch.cos(theta), torch.sin(theta)
    x, y, z = st * torch.cos(phi), st * torch.sin(phi), ct
    out = [torch.full_like(theta, 0.5 * math.sqrt(1 / math.pi))]
    if degree >= 1:
        c1 = math.sqrt(3 / (4 * math.pi))
        out += [c1 * y, c1 * z, c1 * x]
    if degree >= 2:
        out += [
            0.5 * math.sqrt(15 / math.pi) * x * y,
            0.5 * math.sqrt(15 / math.pi) * y * z,
            0.25 * math.sqrt(5 / math.pi) * (3 * z * z - 1),
            0.5 * math.sqrt(15 / math.pi) * x * z,
            0.25 * math.sqrt(15 / math.pi) * (x * x - y * y),
        ]
    if degree >= 3:
        out += [
            0.25 * math.sqrt(35 / (2 * math.pi)) * y * (3 * x * x - y * y),
            0.5 * math.sqrt(105 / math.pi) * x * y * z,
            0.25 * math.sqrt(21 / (2 * math.pi)) * y * (5 * z * z - 1),
            0.25 * math.sqrt(7 / math.pi) * z * (5 * z * z - 3),
            0.25 * math.sqrt(21 / (2 * math.pi)) * x * (5 * z * z - 1),
            0.25 * math.sqrt(105 / math.pi) * z * (x * x - y * y),
            0.25 * math.sqrt(35 / (2 * math.pi)) * x * (x * x - 3 * y * y),
        ]
    if degree >= 4:
        out += [
            0.75 * math.sqrt(35 / math.pi) * x * y * (x * x - y * y),
            0.75 * math.sqrt(35 / (2 * math.pi)) * y * z * (3 * x * x - y * y),
            0.75 * math.sqrt(5 / math.pi) * x * y * (7 * z * z - 1),
            0.75 * math.sqrt(5 / (2 * math.pi)) * y * z * (7 * z * z - 3),
            3 / 16 * math.sqrt(1 / math.pi) * (35 * z**4 - 30 * z * z + 3),
            0.75 * math.sqrt(5 / (2 * math.pi)) * x * z * (7 * z * z - 3),
            3 / 8 * math.sqrt(5 / math.pi) * (x * x - y * y) * (7 * z * z - 1),
            0.75 * math.sqrt(35 / (2 * math.pi)) * x * z * (x * x - 3 * y * y),
            3 / 16 * math.sqrt(35 / math.pi) * (x * x * (x * x - 3 * y * y) - y * y * (3 * x * x - y * y)),
        ]
    return torch.stack(out, dim=-1)


def fourier(phi: torch.Tensor, degree: int) -> torch.Tensor:
    """``[1, cos phi, sin phi, ..., cos(M phi), sin(M phi)]`` -> ``phi.shape + (2M + 1,)``."""
    out = [torch.ones_like(phi)]
    for k in range(1, degree + 1):
        out += [torch.cos(k * phi), torch.sin(k * phi)]
    return torch.stack(out, dim=-1)
