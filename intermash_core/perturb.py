"""Perturbed copies of grasps: how robust a simulator's verdict on a grasp is to small errors of its pose.

A grasp that a simulator accepts may be marginal: its verdict flips under errors far smaller than those of any
generator and IK (docs/evaluation.md, "Float precision"). :func:`perturb_grasps` makes seeded copies of each
grasp with its root moved and turned and its independent joints moved by Gaussian errors, inside the hand's
limits, with mimic joints following; simulating them tells robust grasps from marginal ones.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .types import GraspBatch

__all__ = ["Perturbation", "perturb_grasps"]


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Standard deviations of the errors: root translation (m, per axis), root rotation (rad, about a uniformly
    random axis through the base link) and every independent joint (rad, or m for a prismatic one)."""

    root_m: float = 0.002
    root_rad: float = 0.0175  # 1 degree
    joint_rad: float = 0.02

    def __post_init__(self) -> None:
        for k in ("root_m", "root_rad", "joint_rad"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"Perturbation.{k} must be >= 0, got {getattr(self, k)!r}")


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(N, 3) unit axes and (N,) angles -> (N, 3, 3) rotation matrices (Rodrigues)."""
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * k + (1 - c) * (k @ k)


def perturb_grasps(grasps: GraspBatch, hand, copies: int, scale: Perturbation | None = None, seed: int = 0):
    """``copies`` perturbed copies of every grasp, copy-major: row ``c * N + i`` is copy ``c`` of grasp ``i``.

    Parameters
    ----------
    grasps : GraspBatch
        N grasps of ``hand``.
    hand : HandEmbodiment
        Their hand (its limits, DoF reduction and mimic expansion are used; any dtype, computed in float64).
    copies : int
        Copies per grasp (>= 1).
    scale : Perturbation, optional
        The errors' standard deviations (default :class:`Perturbation`).
    seed : int
        Seed of the errors (``numpy.random.default_rng``).

    Returns
    -------
    GraspBatch
        ``copies * N`` grasps; extras ``perturbed_from`` (the source row) and ``perturbed_copy``; the source's
        extras are not carried over.
    """
    import torch

    if copies < 1:
        raise ValueError(f"perturb_grasps: copies must be >= 1, got {copies}")
    scale = scale or Perturbation()
    h = hand.to(dtype="float64")
    rng = np.random.default_rng(seed)
    n = len(grasps)
    src = np.tile(np.arange(n), copies)
    root = np.array(grasps.root_pose[src], dtype=np.float64)  # (C*N, 4, 4)
    axis = rng.normal(size=(len(src), 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    root[:, :3, :3] = root[:, :3, :3] @ _axis_angle(axis, rng.normal(0.0, scale.root_rad, len(src)))
    root[:, :3, 3] += rng.normal(0.0, scale.root_m, (len(src), 3))
    with torch.no_grad():
        qd = h.reduce(torch.as_tensor(np.asarray(grasps.joints, dtype=np.float64)[src]))  # (C*N, D)
        qd = qd + torch.as_tensor(rng.normal(0.0, scale.joint_rad, tuple(qd.shape)))
        lo, hi = h.reduce(h.lower[None])[0], h.reduce(h.upper[None])[0]  # (D,) the independent DoF's limits
        q = h.expand(torch.minimum(torch.maximum(qd, lo), hi)).numpy()  # (C*N, J), mimic joints following
    return GraspBatch(
        grasps.hand,
        grasps.joint_names,
        [grasps.object_ids[i] for i in src],
        np.asarray(grasps.object_scales)[src],
        root,
        q,
        extras={"perturbed_from": src, "perturbed_copy": np.repeat(np.arange(copies), n)},
        meta={**grasps.meta, "perturbation": {**dataclasses.asdict(scale), "copies": copies, "seed": seed}},
    )
