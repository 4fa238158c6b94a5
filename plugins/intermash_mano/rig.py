"""The MANO rig: everything a :class:`~.embodiment.ManoHand` needs, derived once from the model arrays.

:func:`build_rig` turns the arrays of :func:`~.model.load_mano_model` and a shape (``betas``) into the shaped
template, the joint locations, and the rigid annotations in link frames (fingertips, palm normal, contact
candidates, self-collision spheres, keypoints), each computed by a named step. Everything is float64.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
import trimesh

from intermash_core.errors import DataFormatError
from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

__all__ = ["MANO_JOINTS", "MANO_TIPS", "FINGER_JOINTS", "ManoRig", "build_rig"]

MANO_JOINTS = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "pinky1",
    "pinky2",
    "pinky3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
)
#: common fingertip vertex ids of the official MANO mesh (thumb, index, middle, ring, pinky)
MANO_TIPS = {"thumb": 745, "index": 317, "middle": 444, "ring": 556, "little": 673}
#: semantic finger -> its three MANO joints (proximal to distal), thumb first
FINGER_JOINTS = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "little": (7, 8, 9),
}
#: contact candidates per finger link (farthest-point among its palmar-facing vertices)
CANDIDATES_PER_LINK = 10


@dataclasses.dataclass
class ManoRig:
    """A shaped MANO model and its annotations (float64 tensors, CPU).

    Attributes
    ----------
    betas : (S,) shape coefficients used.
    v_shaped : (V, 3) template plus shape blend shapes.
    J : (16, 3) rest joint locations (``J_regressor @ v_shaped``).
    posedirs : (135, V * 3) pose blend shapes.
    weights : (V, 16) skinning weights.
    faces : (F, 3) int64.
    parents : parent joint of each of the 16 joints (-1 for the wrist).
    tip_vid : finger -> fingertip vertex id.
    palm_normal : (3,) unit vector out of the palm.
    cc_link, cc_local : (C,) link and (C, 3) link-frame contact candidates.
    px_link, px_local, px_radius : (S,), (S, 3), (S,) self-collision spheres.
    proxy_pairs : (P, 2) sphere pairs checked for self-collision.
    kp_link, kp_local : (K,) link and (K, 3) link-frame keypoints (:data:`KEYPOINT_NAMES` order).
    """

    betas: torch.Tensor
    v_shaped: torch.Tensor
    J: torch.Tensor
    posedirs: torch.Tensor
    weights: torch.Tensor
    faces: torch.Tensor
    parents: list[int]
    tip_vid: dict[str, int]
    palm_normal: torch.Tensor
    cc_link: torch.Tensor
    cc_local: torch.Tensor
    px_link: torch.Tensor
    px_local: torch.Tensor
    px_radius: torch.Tensor
    proxy_pairs: torch.Tensor
    kp_link: torch.Tensor
    kp_local: torch.Tensor


def _betas(arrays: dict, betas) -> torch.Tensor:
    """(S,) the model's shape space filled with the given ``betas`` (extra ones dropped, missing ones 0)."""
    S = arrays["shapedirs"].shape[2]
    b = torch.zeros(S, dtype=torch.float64)
    if betas is not None:
        bb = torch.as_tensor(list(betas), dtype=torch.float64)[:S]
        b[: len(bb)] = bb
    return b


def _fingertip_vertices(v0, J, w_arg, tips: dict[str, int]) -> dict[str, int]:
    """The given vertex ids, or (when empty) the vertex farthest from each finger's last joint along its bone."""
    if tips:
        return tips
    out = {}
    for fn, (_a, bj, c) in FINGER_JOINTS.items():
        d = (J[c] - J[bj]).numpy()
        cand = np.where(w_arg == c)[0]
        out[fn] = int(cand[np.argmax((v0[cand] - J[c].numpy()) @ d)]) if len(cand) else int(np.argmax(v0 @ d))
    return out


def _palm_normal(J, palm_hint) -> np.ndarray:
    """(3,) normal of the plane of the non-thumb finger joints, oriented toward ``palm_hint``."""
    P = J[[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]].numpy()
    n = np.linalg.svd(P - P.mean(0))[2][2]
    return n if n @ np.asarray(palm_hint) >= 0 else -n


def _contact_candidates(v0, faces, J, w_arg, n) -> tuple[list[int], list[np.ndarray]]:
    """Palmar-facing vertices of each finger link (up to :data:`CANDIDATES_PER_LINK`, farthest-point)."""
    vn = trimesh.Trimesh(v0, faces, process=False).vertex_normals
    cl, cx = [], []
    for k in range(1, 16):
        ids = np.where((w_arg == k) & (vn @ n > 0.5))[0]
        if len(ids) == 0:
            continue
        sel = [ids[0]]
        d = np.linalg.norm(v0[ids] - v0[ids[0]], axis=1)
        for _ in range(min(CANDIDATES_PER_LINK, len(ids)) - 1):
            i = int(np.argmax(d))
            sel.append(ids[i])
            d = np.minimum(d, np.linalg.norm(v0[ids] - v0[ids[i]], axis=1))
        for vid in sel:
            cl.append(k)
            cx.append(v0[vid] - J[k].numpy())
    return cl, cx


def _collision_spheres(v0, J, w_arg, parents, tip_vid) -> tuple[list[int], list, list[float]]:
    """3 spheres per bone (at 20/50/80 %), radius 0.9 x the median vertex distance to the bone."""
    pl, px, pr = [], [], []
    children = {p: i for i, p in enumerate(parents) if p >= 0}
    for k in range(1, 16):
        a = J[k].numpy()
        bpt = (
            J[children[k]].numpy()
            if k in children
            else v0[tip_vid[[f for f, js in FINGER_JOINTS.items() if k in js][0]]]
        )
        ids = np.where(w_arg == k)[0]
        seg = bpt - a
        L2 = max(float(seg @ seg), 1e-12)
        if len(ids):
            t = np.clip(((v0[ids] - a) @ seg) / L2, 0, 1)
            r = float(np.median(np.linalg.norm(v0[ids] - (a + t[:, None] * seg), axis=1)))
        else:
            r = 0.008
        for t in (0.2, 0.5, 0.8):
            pl.append(k), px.append(a + t * seg - a), pr.append(max(r * 0.9, 1e-3))
    return pl, px, pr


def _proxy_pairs(J, parents, pl, px, pr) -> torch.Tensor:
    """(P, 2) pairs on different, non-adjacent links that do not overlap at rest (overlap is structural)."""
    ii, jj = torch.triu_indices(len(pl), len(pl), 1)
    rest = np.array([J[k].numpy() + x for k, x in zip(pl, px)])
    keep = [
        (a, b)
        for a, b in zip(ii.tolist(), jj.tolist())
        if pl[a] != pl[b]
        and parents[pl[a]] != pl[b]
        and parents[pl[b]] != pl[a]
        and np.linalg.norm(rest[a] - rest[b]) >= pr[a] + pr[b] + 1e-3
    ]
    return torch.tensor(keep, dtype=torch.long).reshape(-1, 2)


def _keypoints(v0, J, tip_vid) -> tuple[list[int], list]:
    """Wrist and per-finger joints at their link origins; fingertips at their tip vertices."""
    kl, kx = [], []
    for name in KEYPOINT_NAMES:
        if name == "wrist":
            kl.append(0), kx.append([0.0, 0.0, 0.0])
            continue
        fn, part = name.split("_")
        js = FINGER_JOINTS[fn]
        if part == "tip":
            kl.append(js[2]), kx.append((v0[tip_vid[fn]] - J[js[2]].numpy()).tolist())
        else:
            kl.append(js[("base", "knuckle", "joint").index(part)]), kx.append([0.0, 0.0, 0.0])
    return kl, kx


def build_rig(
    arrays: dict, betas=None, palm_hint=(0.0, -1.0, 0.0), fingertip_vertices=None, source: str = ""
) -> ManoRig:
    """Shape the model and derive its annotations.

    Parameters
    ----------
    arrays
        From :func:`~.model.load_mano_model`.
    betas
        Shape coefficients (default: the mean shape).
    palm_hint
        A direction on the palm side, to orient the palm normal.
    fingertip_vertices
        finger -> vertex id (default: :data:`MANO_TIPS`; ids beyond the mesh, as in converted or synthetic
        models, fall back to each finger's farthest vertex).
    source
        The model file, named in errors.
    """
    f64 = torch.float64
    nj = arrays["kintree_table"].shape[1]
    if nj != 16:
        raise DataFormatError(f"{source}: MANO has 16 joints, this file has {nj}")
    V = arrays["v_template"].shape[0]
    tips = dict(MANO_TIPS if fingertip_vertices is None else fingertip_vertices)
    if max(tips.values()) >= V:  # a converted or synthetic model: use each finger's farthest vertex
        tips = {}
    b = _betas(arrays, betas)
    v_shaped = torch.as_tensor(arrays["v_template"]) + torch.einsum(
        "vcs,s->vc", torch.as_tensor(arrays["shapedirs"]), b
    )  # (V, 3)
    J = torch.as_tensor(arrays["J_regressor"]) @ v_shaped  # (16, 3)
    parents = arrays["kintree_table"][0].copy()
    parents[0] = -1
    parents = parents.tolist()
    v0 = v_shaped.numpy()
    w_arg = arrays["weights"].argmax(1)  # (V,) the joint each vertex follows most
    tip_vid = _fingertip_vertices(v0, J, w_arg, tips)
    n = _palm_normal(J, palm_hint)
    cl, cx = _contact_candidates(v0, arrays["f"], J, w_arg, n)
    pl, px, pr = _collision_spheres(v0, J, w_arg, parents, tip_vid)
    kl, kx = _keypoints(v0, J, tip_vid)
    return ManoRig(
        betas=b,
        v_shaped=v_shaped,
        J=J,
        posedirs=torch.as_tensor(arrays["posedirs"]).reshape(V * 3, -1).T.contiguous(),  # (135, V*3)
        weights=torch.as_tensor(arrays["weights"]),
        faces=torch.as_tensor(arrays["f"]),
        parents=parents,
        tip_vid=tip_vid,
        palm_normal=torch.as_tensor(n, dtype=f64),
        cc_link=torch.tensor(cl, dtype=torch.long),
        cc_local=torch.as_tensor(np.array(cx).reshape(-1, 3), dtype=f64),
        px_link=torch.tensor(pl, dtype=torch.long),
        px_local=torch.as_tensor(np.array(px), dtype=f64),
        px_radius=torch.as_tensor(pr, dtype=f64),
        proxy_pairs=_proxy_pairs(J, parents, pl, px, pr),
        kp_link=torch.tensor(kl, dtype=torch.long),
        kp_local=torch.tensor(kx, dtype=f64),
    )
