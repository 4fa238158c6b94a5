"""Which hand region belongs to which anchor: the MANO-centred cross-hand correspondence.

1. Every hand's template surface (dense samples on its representation links at the template pose) is split into
   ``n`` patches: farthest-point centres and a nearest-centre partition. Samples are link-attached, so their patch
   labels follow FK to any posed instance.
2. The reference (the built-in ``human`` hand, MANO topology) is placed in the canonical frame and its patches
   are assigned to the anchors by linear assignment on anchor-to-centre distance.
3. Any other hand's patches are matched to the reference patches by linear assignment on normalised
   skeleton-distance signatures: each patch centre's distance along the hand skeleton (wrist, finger bases,
   knuckles, joints, tips; the keypoints both hands have) to every keypoint, divided by the skeleton's length.

Results are cached per hand in ``$INTERMASH_CACHE_DIR/correspondence`` under a hash of the hand's files and
the parameters, so a changed hand is rebuilt.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from intermash_core.files import atomic_write_bytes, cache_dir, sha256_file
from intermash_core.geometry.hand_frame import canonical_frame
from intermash_core.geometry.sampling import farthest_point_sampling
from intermash_core.interfaces.embodiment import FINGER_NAMES, KEYPOINT_NAMES

__all__ = [
    "Correspondence",
    "canonical_frame",
    "skeleton_bones",
    "skeleton_signatures",
    "build_correspondence",
    "REFERENCE_HAND",
    "CORRESPONDENCE_VERSION",
]

REFERENCE_HAND = "human"
CORRESPONDENCE_VERSION = 2


@dataclasses.dataclass
class Correspondence:
    """A hand's template patches in anchor order.

    Attributes
    ----------
    hand : str
    sample_seed, n_samples : int
        The template samples are ``hand.surface_samples(n_samples, seed=sample_seed)``.
    labels : ndarray
        (S,) anchor index of each template sample.
    centres : ndarray
        (n, 3) patch centres in the hand's canonical frame, anchor order.
    canonical : ndarray
        (4, 4) base frame -> canonical frame at the template pose.
    key : str
        Content hash of what the correspondence was built from.
    """

    hand: str
    n_samples: int
    sample_seed: int
    labels: np.ndarray
    centres: np.ndarray
    canonical: np.ndarray
    key: str

    def patch_indices(self, k: int, seed: int = 0) -> np.ndarray:
        """(n, k) template-sample indices per anchor (sampled with replacement where a patch is smaller)."""
        rng = np.random.default_rng(seed)
        n = self.centres.shape[0]
        out = np.zeros((n, k), dtype=np.int64)
        for i in range(n):
            ids = np.where(self.labels == i)[0]
            out[i] = rng.choice(ids, size=k, replace=len(ids) < k) if len(ids) else 0
        return out


def skeleton_bones(mask: np.ndarray) -> list[tuple[int, int]]:
    """Bones (pairs of keypoint indices) between the keypoints a hand has: wrist -> base -> knuckle -> joint -> tip."""
    names = list(KEYPOINT_NAMES)
    bones = []
    for f in FINGER_NAMES:
        chain = [0] + [names.index(f"{f}_{p}") for p in ("base", "knuckle", "joint", "tip")]
        if all(mask[c] for c in chain):
            bones += list(zip(chain[:-1], chain[1:]))
    return bones


def skeleton_signatures(
    points: np.ndarray, kp: np.ndarray, bones: list[tuple[int, int]], keys: list[int]
) -> np.ndarray:
    """(P, len(keys)) geodesic-like distances along the skeleton from each point to each keypoint in ``keys``.

    A point attaches to its nearest bone point ``s`` (on bone ``a-b`` at fraction ``t``); its distance to keypoint
    ``k`` is ``|p - s| + min(t |ab| + D(a, k), (1 - t) |ab| + D(b, k))`` with ``D`` the distance along the skeleton
    tree.
    """
    nodes = sorted({i for b in bones for i in b})
    D = {a: {b: np.inf for b in nodes} for a in nodes}
    for a in nodes:
        D[a][a] = 0.0
    for a, b in bones:
        w = float(np.linalg.norm(kp[a] - kp[b]))
        D[a][b] = D[b][a] = w
    for m in nodes:  # Floyd-Warshall on a tiny tree
        for a in nodes:
            for b in nodes:
                if D[a][m] + D[m][b] < D[a][b]:
                    D[a][b] = D[a][m] + D[m][b]
    A = np.array([kp[a] for a, _ in bones])
    B = np.array([kp[b] for _, b in bones])
    AB = B - A
    L2 = np.maximum((AB**2).sum(1), 1e-12)
    t = np.clip(((points[:, None] - A[None]) * AB[None]).sum(-1) / L2[None], 0, 1)  # (P, nb)
    S = A[None] + t[..., None] * AB[None]
    off = np.linalg.norm(points[:, None] - S, axis=-1)  # (P, nb)
    nb = np.argmin(off, axis=1)
    rows = np.arange(len(points))
    tt = t[rows, nb]
    length = np.sqrt(L2[nb])
    out = np.zeros((len(points), len(keys)))
    for j, k in enumerate(keys):
        da = np.array([D[bones[b][0]][k] for b in nb])
        db = np.array([D[bones[b][1]][k] for b in nb])
        out[:, j] = off[rows, nb] + np.minimum(tt * length + da, (1 - tt) * length + db)
    return out


def _patches(hand, n: int, n_samples: int, seed: int, normal_weight: float = 0.0):
    s = hand.surface_samples(n_samples, seed=seed)
    with torch.no_grad():
        q = hand.template_q[None].to(hand.dtype)
        pts = hand.surface_points(q, s)[0].double().numpy()  # base frame
        T_links = hand.link_poses(q)[0].double()
        nrm = torch.einsum("pij,pj->pi", T_links[s.link_index][:, :3, :3], s.normal.double()).numpy()
    T = canonical_frame(hand, pts)
    can = pts @ T[:3, :3].T + T[:3, 3]
    # patches: farthest-point centres and a nearest-centre partition in (position, normal_weight x normal), so a
    # patch does not wrap around a thin finger (both sides would overlap as seen from its anchor)
    feat = np.concatenate([can, normal_weight * (nrm @ T[:3, :3].T)], axis=1)
    centres_idx = farthest_point_sampling(feat, n)
    cf = feat[centres_idx]
    lab = np.argmin(((feat[:, None] - cf[None]) ** 2).sum(-1), axis=1)
    centres = np.stack([can[lab == j].mean(0) for j in range(n)])  # patch centroids
    return s, pts, can, lab, centres, T


def _hand_key(hand, n, n_samples, seed, anchors, normal_weight) -> str:
    parts = [
        hand.name,
        str(n),
        str(n_samples),
        str(seed),
        str(CORRESPONDENCE_VERSION),
        repr(normal_weight),
        hashlib.sha256(np.ascontiguousarray(anchors, dtype=np.float64).tobytes()).hexdigest(),
    ]
    parts += _files_digest(hand)
    # every correspondence goes through the reference hand: editing its files must invalidate the cache too
    if hand.name != REFERENCE_HAND:
        from intermash_core import create

        parts += _files_digest(create("hands", REFERENCE_HAND, {"dtype": "float64"}))
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:24]


def _files_digest(hand) -> list[str]:
    """sha256 of the files a hand is made from (``hand.source_files()``: manifest and model; MANO: its model
    file); the path itself for one that is not a file."""
    return [sha256_file(p) if p and Path(p).is_file() else str(p) for p in hand.source_files()]


def _load(path):
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        return Correspondence(
            meta["hand"],
            meta["n_samples"],
            meta["sample_seed"],
            z["labels"],
            z["centres"],
            z["canonical"],
            meta["key"],
        )


def _save(path, c: Correspondence):
    buf = io.BytesIO()
    meta = json.dumps({"hand": c.hand, "n_samples": c.n_samples, "sample_seed": c.sample_seed, "key": c.key})
    np.savez(buf, labels=c.labels, centres=c.centres, canonical=c.canonical, meta=meta)
    atomic_write_bytes(path, buf.getvalue())


def build_correspondence(
    hand,
    anchors: np.ndarray,
    n_samples: int = 16384,
    seed: int = 0,
    normal_weight: float = 0.02,
) -> Correspondence:
    """The correspondence of ``hand`` to the anchors through the built-in reference hand (cached on disk)."""
    from intermash_core import create

    n = len(anchors)
    h = hand.to(dtype="float64")
    key = _hand_key(h, n, n_samples, seed, anchors, normal_weight)
    path = cache_dir("correspondence") / f"{hand.name}_{key}.npz"
    if path.is_file():
        return _load(path)
    ref = create("hands", REFERENCE_HAND, {"dtype": "float64"})
    _, _, _, ref_lab, ref_centres, Tr = _patches(ref, n, n_samples, seed, normal_weight)
    # reference order: anchors <-> reference patch centres (canonical frame), linear assignment
    cost = np.linalg.norm(anchors[:, None] - ref_centres[None], axis=-1)
    ai, pj = linear_sum_assignment(cost)
    ref_patch_of_anchor = pj[np.argsort(ai)]  # (n,)
    if h.name == ref.name:
        lab, centres, T = ref_lab, ref_centres, Tr
        anchor_of_patch = np.empty(n, dtype=np.int64)
        anchor_of_patch[ref_patch_of_anchor] = np.arange(n)
    else:
        _, _, _, lab, centres, T = _patches(h, n, n_samples, seed, normal_weight)
        mask = h.keypoint_mask.numpy() & ref.keypoint_mask.numpy()
        bones = skeleton_bones(mask)
        keys = sorted({i for b in bones for i in b})
        kp_h = _kp_canonical(h, T)
        kp_r = _kp_canonical(ref, Tr)
        sig_h = skeleton_signatures(centres, kp_h, bones, keys) / _skeleton_length(kp_h, bones)
        sig_r = skeleton_signatures(ref_centres, kp_r, bones, keys) / _skeleton_length(kp_r, bones)
        cost = ((sig_r[:, None] - sig_h[None]) ** 2).sum(-1)  # (ref patch, hand patch)
        ri, hj = linear_sum_assignment(cost)
        hand_patch_of_ref = hj[np.argsort(ri)]
        hand_patch_of_anchor = hand_patch_of_ref[ref_patch_of_anchor]
        anchor_of_patch = np.empty(n, dtype=np.int64)
        anchor_of_patch[hand_patch_of_anchor] = np.arange(n)
    labels = anchor_of_patch[lab]
    centres_anchor = np.zeros_like(centres)
    centres_anchor[anchor_of_patch] = centres
    c = Correspondence(hand.name, n_samples, seed, labels, centres_anchor, T, key)
    _save(path, c)
    return c


def _kp_canonical(hand, T) -> np.ndarray:
    with torch.no_grad():
        kp = hand.keypoints(hand.template_q[None].to(hand.dtype))[0].double().numpy()
    return kp @ T[:3, :3].T + T[:3, 3]


def _skeleton_length(kp, bones) -> float:
    return float(sum(np.linalg.norm(kp[a] - kp[b]) for a, b in bones)) / max(len(bones), 1)
