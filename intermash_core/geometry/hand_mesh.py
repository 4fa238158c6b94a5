"""A hand's link meshes posed by forward kinematics: what every picture and viewer of a hand draws.

The meshes come from the hand's capabilities: ``surface_meshes`` (one mesh per link), else the merged
``collision_meshes``; a hand with neither (MANO) has no link meshes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hand_link_meshes", "link_poses_np", "posed_hand_mesh"]


def hand_link_meshes(hand) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``link -> (vertices (V, 3) float64, faces (F, 3) int64)`` in link frames.

    ``surface_meshes`` where the hand provides them, else its ``collision_meshes`` merged per link, else ``{}``.
    """
    caps = hand.capabilities
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    surface = hand.require("surface_meshes") if "surface_meshes" in caps else None
    if surface:
        for link, m in surface.items():
            out[link] = (np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64))
        return out
    if "collision_meshes" not in caps:
        return out
    for link, parts in (hand.require("collision_meshes") or {}).items():
        vs, fs, o = [], [], 0
        for m in parts:
            vs.append(np.asarray(m.vertices, dtype=np.float64))
            fs.append(np.asarray(m.faces, dtype=np.int64) + o)
            o += len(m.vertices)
        if vs:
            out[link] = (np.concatenate(vs), np.concatenate(fs))
    return out


def link_poses_np(hand, q: np.ndarray, root_pose: np.ndarray | None = None) -> np.ndarray:
    """(L, 4, 4) float64 link poses of one joint vector ``q`` (J,) at ``root_pose`` (4, 4) (no gradients)."""
    import torch

    qt = torch.as_tensor(np.asarray(q, dtype=np.float64)[None], dtype=hand.dtype)
    rt = None if root_pose is None else torch.as_tensor(np.asarray(root_pose)[None], dtype=hand.dtype)
    with torch.no_grad():
        return hand.link_poses(qt, rt)[0].double().numpy()


def posed_hand_mesh(hand, q: np.ndarray, root_pose: np.ndarray | None = None, link_meshes=None):
    """The hand's link meshes moved by forward kinematics, merged into one mesh.

    Parameters
    ----------
    hand : HandEmbodiment
    q : ndarray
        (J,) joint vector.
    root_pose : ndarray, optional
        (4, 4) pose of the base link (identity when ``None``).
    link_meshes : dict, optional
        ``link -> (vertices, faces)`` to pose (default: :func:`hand_link_meshes`); links the hand does not have
        are skipped.

    Returns
    -------
    tuple or None
        ``(vertices (V, 3), faces (F, 3), link_of_vertex (V,))`` in the root pose's frame, or ``None`` when there
        are no link meshes.
    """
    meshes = hand_link_meshes(hand) if link_meshes is None else link_meshes
    if not meshes:
        return None
    T = link_poses_np(hand, q, root_pose)
    index = {n: i for i, n in enumerate(hand.link_names)}
    vs, fs, ls, o = [], [], [], 0
    for link, (v, f) in meshes.items():
        if link not in index:
            continue
        Tl = T[index[link]]
        vs.append(np.asarray(v) @ Tl[:3, :3].T + Tl[:3, 3])
        fs.append(np.asarray(f) + o)
        ls.append(np.full(len(v), index[link], dtype=np.int64))
        o += len(v)
    if not vs:
        return None
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ls)
