"""NumPy rigid-transform helpers for robot descriptions (float64): URDF roll-pitch-yaw, MJCF quaternions.

The torch rotation conversions used at run time live in :mod:`intermash_core.geometry.rotations`; these are
the exact float64 conversions the description readers and the URDF writer need.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rpy_to_matrix", "matrix_to_rpy", "quat_wxyz_to_matrix", "make_pose"]


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw -> (3, 3) rotation ``Rz(y) Ry(p) Rx(r)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """(3, 3) rotation -> URDF roll-pitch-yaw (the inverse of :func:`rpy_to_matrix`; yaw 0 at gimbal lock)."""
    sp = -R[2, 0]
    sp = max(-1.0, min(1.0, sp))
    p = math.asin(sp)
    if abs(math.cos(p)) > 1e-9:
        r = math.atan2(R[2, 1], R[2, 2])
        y = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock
        r = math.atan2(-R[1, 2], R[1, 1])
        y = 0.0
    return r, p, y


def quat_wxyz_to_matrix(q) -> np.ndarray:
    """MJCF quaternion ``(w, x, y, z)`` (normalised here; zero -> identity) -> (3, 3) rotation."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def make_pose(xyz=(0, 0, 0), R=None) -> np.ndarray:
    """(4, 4) homogeneous transform from a translation and an optional (3, 3) rotation."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(xyz, dtype=np.float64)
    if R is not None:
        T[:3, :3] = R
    return T
