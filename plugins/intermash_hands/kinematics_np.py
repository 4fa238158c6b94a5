"""NumPy forward kinematics on a parsed description (for derivation and checks; float64, unbatched).

The batched, differentiable FK used everywhere else is pytorch-kinematics (:mod:`.embodiment`); a test
checks the two agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .robot_model import RobotDescription

__all__ = ["joint_motion", "link_transforms_np"]


def joint_motion(jtype: str, axis: np.ndarray, q: float) -> np.ndarray:
    """(4, 4) motion of a joint at value ``q`` about/along ``axis`` (in the joint frame)."""
    T = np.eye(4)
    if jtype in ("revolute", "continuous"):
        a = axis / np.linalg.norm(axis)
        c, s = math.cos(q), math.sin(q)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        T[:3, :3] = np.eye(3) + s * K + (1 - c) * (K @ K)
    elif jtype == "prismatic":
        T[:3, 3] = axis * q
    return T


def link_transforms_np(desc: RobotDescription, q: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Link poses (root frame) for joint values ``q`` (missing joints are 0; mimic joints follow their source)."""
    vals = dict(q)
    for j in desc.joints:
        if j.mimic is not None and j.name not in q:
            src, mult, off = j.mimic
            vals[j.name] = mult * vals.get(src, 0.0) + off
    out = {desc.root: np.eye(4)}

    def rec(link: str) -> None:
        for j in desc.children(link):
            out[j.child] = out[link] @ j.origin @ joint_motion(j.type, j.axis, vals.get(j.name, 0.0))
            rec(j.child)

    rec(desc.root)
    return out
