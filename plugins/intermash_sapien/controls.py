"""Control inputs that a sound evaluator must reject: grasps moved away from the object, hands opened."""

from __future__ import annotations

import numpy as np
import torch

from intermash_core.geometry.sampling import sample_mesh_points
from intermash_core.types import GraspBatch

from .protocols import closing_targets

__all__ = ["moved_away", "opened", "finger_opened"]


def moved_away(
    hand,
    grasps: GraspBatch,
    distance: float = 0.05,
    objects=None,
    n_directions: int = 64,
    n_points: int = 256,
    spec: dict | None = None,
) -> GraspBatch:
    """The same grasps with the hand translated ``distance`` metres away from the object.

    With ``objects``, each grasp moves along the direction (of ``n_directions`` on a sphere) that leaves the hand
    farthest from the object (hand surface samples to object surface samples); enclosing grasps cannot be freed by
    every translation, this picks the one that frees them most. With ``spec`` (a protocol that closes the hand,
    like ``dro``), the clearance is that of the hand at the grasp and at the protocol's squeeze target, so the
    closing fingers cannot reach the object either. Without ``objects``, the hand backs out along the direction
    from the object centre to its wrist keypoint.
    """
    from intermash_core.geometry.sampling import fibonacci_sphere

    h = hand.to(dtype="float64")
    q = torch.as_tensor(grasps.joints)
    root = torch.as_tensor(grasps.root_pose)
    with torch.no_grad():
        wrist = h.keypoints(q, root)[:, 0].numpy()  # (N, 3)
    dirs = wrist / np.linalg.norm(wrist, axis=1, keepdims=True).clip(1e-9)
    if objects is not None:
        s = h.surface_samples(n_points, seed=0)
        cand = torch.as_tensor(fibonacci_sphere(n_directions), dtype=torch.float64)  # (D, 3)
        clouds = {}
        with torch.no_grad():
            pts = h.surface_points(q, s, root)  # (N, P, 3)
            if spec is not None:
                inner = np.stack(
                    [
                        closing_targets(h, grasps.joints[i], grasps.root_pose[i], spec)[1]
                        for i in range(len(grasps))
                    ]
                )
                pts = torch.cat([pts, h.surface_points(torch.as_tensor(inner), s, root)], dim=1)  # (N, 2P, 3)
        for i in range(len(grasps)):
            key = (grasps.object_ids[i], float(grasps.object_scales[i]))
            if key not in clouds:
                o = objects[key[0]]
                m = o.to_trimesh(key[1])
                from scipy.spatial import cKDTree

                clouds[key] = cKDTree(_even_points(m, 2000))
            moved = (pts[i][None] + distance * cand[:, None]).numpy()  # (D, P, 3)
            d, _ = clouds[key].query(moved.reshape(-1, 3))
            clearance = d.reshape(len(cand), -1).min(1)  # (D,)
            best = int(np.argmax(clearance))
            dirs[i] = cand[best].numpy()
    root = grasps.root_pose.copy()
    root[:, :3, 3] += distance * dirs
    out = grasps.select(np.arange(len(grasps)))
    out.root_pose = root
    out.meta = {**grasps.meta, "control": f"moved {distance} m away"}
    return out


def _even_points(mesh, n: int) -> np.ndarray:
    """Deterministic area-weighted surface samples (n, 3)."""
    return sample_mesh_points(mesh.vertices, mesh.faces, n, seed=0)[0]


def opened(hand, grasps: GraspBatch, spec: dict) -> GraspBatch:
    """The same grasps with every closing joint at its opening limit (the limit it opens toward, as the
    protocol derives it); spread, wrist and virtual joints keep their values."""
    h = hand.to(dtype="float64")
    lo, hi = h.lower.numpy(), h.upper.numpy()
    q = grasps.joints.copy()
    for i in range(len(grasps)):
        _, _, sign = closing_targets(h, grasps.joints[i], grasps.root_pose[i], spec)
        q[i] = np.where(sign > 0, lo, np.where(sign < 0, hi, q[i]))
    q = h.expand(h.reduce(torch.as_tensor(q))).numpy()
    out = grasps.select(np.arange(len(grasps)))
    out.joints = q
    out.meta = {**grasps.meta, "control": "joints at their opening limits"}
    return out


def finger_opened(hand, grasps: GraspBatch, finger: str, spec: dict) -> GraspBatch:
    """The same grasps with one finger's closing joints at their opening limits (as :func:`opened` does for every
    finger): the hand is opened on that finger's side only.

    Raises
    ------
    ValueError
        ``finger`` is not one of the hand's fingers (the message lists them).
    """
    from .protocols import _joint_fingers

    h = hand.to(dtype="float64")
    of = _joint_fingers(h)
    if finger not in set(of.values()):
        raise ValueError(
            f"finger {finger!r} is not one of {h.name}'s fingers: {', '.join(sorted(set(of.values())))}"
        )
    mine = np.array([of.get(n) == finger for n in h.joint_names])
    lo, hi = h.lower.numpy(), h.upper.numpy()
    q = grasps.joints.copy()
    for i in range(len(grasps)):
        _, _, sign = closing_targets(h, grasps.joints[i], grasps.root_pose[i], spec)
        sign = np.where(mine, sign, 0.0)
        q[i] = np.where(sign > 0, lo, np.where(sign < 0, hi, q[i]))
    q = h.expand(h.reduce(torch.as_tensor(q))).numpy()
    out = grasps.select(np.arange(len(grasps)))
    out.joints = q
    out.meta = {**grasps.meta, "control": f"finger {finger} at its opening limits"}
    return out
