"""Derive a hand's annotations from its robot description alone (no per-hand tables).

Everything ``intermash hand add`` writes into a manifest comes from here, as a pipeline of named steps
(:data:`STEPS`), one per derived field: the base link, the joint order and mimic relations, the semantic
fingers (which chain is the thumb, index, ...), the palm normal, the template pose, homologous keypoints,
the links the representation uses, contact candidates on the palmar side of the finger links and
self-collision spheres. Each step fills its field only when the manifest leaves it empty (a manifest may
override any result by hand) and documents its rule where it is computed.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from intermash_core.errors import HandAssetError
from intermash_core.geometry.sampling import farthest_point_sampling

from .geometry import merge, sample_surface, surface_gap, surface_link_meshes
from .kinematics_np import link_transforms_np
from .manifest import FINGERS, Finger, HandManifest
from .robot_model import RobotDescription
from .topology import (
    SAME_JOINT_M,
    base_link_after,
    chain_links,
    distinct_joints,
    finger_leaves,
    joint_closing_sign,
    joint_limits,
    virtual_root_joints,
)

__all__ = [
    "SPREAD_ALIGNMENT",
    "SAME_JOINT_M",
    "CANDIDATES_PER_LINK",
    "DerivationContext",
    "STEPS",
    "derive_base_link",
    "derive_joint_order",
    "derive_mimic",
    "derive_fingers",
    "derive_palm_normal",
    "derive_template_pose",
    "derive_keypoints",
    "derive_representation_links",
    "derive_contact_candidates",
    "derive_collision_proxies",
    "SURFACE_GAP_M",
    "derive_surface",
    "fill_manifest",
    "derive_manifest",
    "virtual_root_joints",
    "joint_closing_sign",
]

#: a joint axis this aligned with the palm normal is an ab/adduction (spread) joint, not a flexion joint
SPREAD_ALIGNMENT = 0.7
#: contact candidates per finger link (DexGraspNet uses 10)
CANDIDATES_PER_LINK = 10
#: template pose: flexion joints this fraction of the way from the zero pose toward closing
TEMPLATE_FLEXION = 0.15
#: a hand whose links' visual surfaces lie this far (median over links, m) from their collision geometry gets a
#: note on it (:func:`derive_surface`)
SURFACE_GAP_M = 0.002
#: links of the palm's ancestors reaching this far behind the wrist (m) are an arm, not the hand
ARM_BEHIND_WRIST_M = 0.06


# ---------------------------------------------------------------------------------------------------
# steps that need only the description
# ---------------------------------------------------------------------------------------------------
def derive_base_link(m: HandManifest, desc: RobotDescription, virtual: list[str]) -> None:
    """``base_link``: the link after the virtual root joints (the root when there are none)."""
    if m.base_link is None:
        m.base_link = base_link_after(desc, virtual)
    if m.base_link not in desc.links:
        raise HandAssetError(
            f"{m.manifest_path}: base_link {m.base_link!r} is not a link of {desc.path.name}"
        )


def derive_joint_order(m: HandManifest, desc: RobotDescription, virtual: list[str]) -> None:
    """``joint_names``: the movable joints in pytorch-kinematics' depth-first order, virtual root joints
    left out. A given order must name joints of the description and every movable one."""
    vset = set(virtual)
    movable = [n for n in desc.dfs_joint_order() if n not in vset]
    if not m.joint_names:
        m.joint_names = movable
        return
    unknown = [n for n in m.joint_names if n not in {j.name for j in desc.joints}]
    if unknown:
        raise HandAssetError(
            f"{m.manifest_path}: joint_names lists {unknown}, not joints of {desc.path.name}"
        )
    missing = [n for n in movable if n not in m.joint_names]
    if missing:
        raise HandAssetError(f"{m.manifest_path}: joint_names misses movable joints {missing}")


def derive_mimic(m: HandManifest, desc: RobotDescription) -> None:
    """``mimic``: the description's mimic relations among ``joint_names`` (given ones are kept)."""
    for j in desc.joints:
        if j.mimic is not None and j.name not in m.mimic and j.name in m.joint_names:
            m.mimic[j.name] = {"source": j.mimic[0], "multiplier": j.mimic[1], "offset": j.mimic[2]}
    for jn, md in m.mimic.items():
        if jn not in m.joint_names or md.get("source") not in m.joint_names:
            raise HandAssetError(f"{m.manifest_path}: mimic.{jn} refers to joints not in joint_names")


# ---------------------------------------------------------------------------------------------------
# the shared state of the geometric steps
# ---------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class DerivationContext:
    """The description at its zero pose, as the geometric steps see it.

    Attributes
    ----------
    desc
        The robot description.
    seed
        Seed of the sampling steps (contact candidates, collision proxies).
    virtual
        Names of the virtual root joints.
    limits
        joint -> ``(lower, upper)`` for every joint in ``joint_names``.
    q_zero
        joint -> 0 clamped into its limits.
    Ts
        link -> (4, 4) pose at ``q_zero`` in the base-link frame.
    meshes
        link -> surface meshes (link frame).
    palm
        The palm link (lowest link shared by the finger chains).
    leaves
        The finger leaf links.
    chains
        leaf -> links from below the palm down to the leaf.
    """

    desc: RobotDescription
    seed: int
    virtual: set[str]
    limits: dict[str, tuple[float, float]]
    q_zero: dict[str, float]
    Ts: dict[str, np.ndarray]
    meshes: dict[str, list[trimesh.Trimesh]]
    palm: str
    leaves: list[str]
    chains: dict[str, list[str]]

    @classmethod
    def at_zero_pose(
        cls, m: HandManifest, desc: RobotDescription, virtual: list[str], seed: int = 0
    ) -> DerivationContext:
        """Needs ``m.base_link`` and ``m.joint_names`` (:func:`derive_base_link`, :func:`derive_joint_order`)."""
        vset = set(virtual)
        limits = {n: joint_limits(desc, n) for n in m.joint_names}
        q_zero = {n: min(max(0.0, lo), hi) for n, (lo, hi) in limits.items()}
        Ts_root = link_transforms_np(desc, q_zero)
        base_inv = np.linalg.inv(Ts_root[m.base_link])
        Ts = {k: base_inv @ v for k, v in Ts_root.items()}
        meshes = surface_link_meshes(desc, m.surface)
        palm, leaves = finger_leaves(desc, vset)
        chains = {}
        for lf in leaves:
            path = chain_links(desc, lf)
            chains[lf] = path[path.index(palm) + 1 :]
        return cls(desc, seed, vset, limits, q_zero, Ts, meshes, palm, leaves, chains)

    def world(self, link: str, xyz) -> np.ndarray:
        """(3,) base-frame position of the point ``xyz`` of ``link`` at the zero pose."""
        return self.Ts[link][:3, :3] @ np.asarray(xyz, dtype=float) + self.Ts[link][:3, 3]

    def tip_world(self, m: HandManifest) -> dict[str, np.ndarray]:
        """finger -> (3,) base-frame fingertip at the zero pose."""
        return {fn: self.world(f.tip_link, f.tip_xyz) for fn, f in m.fingers.items()}

    def is_flexion(self, jname: str, link: str, n_palm: np.ndarray) -> bool:
        """A rotation joint whose axis (at the zero pose) is not aligned with the palm normal."""
        j = self.desc.joint(jname)
        a = self.Ts[link][:3, :3] @ j.axis
        return j.type != "prismatic" and abs(float(a @ n_palm)) < SPREAD_ALIGNMENT


def _link_vertices(meshes, link, T) -> np.ndarray:
    """(V, 3) vertices of a link's meshes moved by ``T`` (4, 4)."""
    ms = meshes.get(link, [])
    if not ms:
        return np.zeros((0, 3))
    v = np.concatenate([m.vertices for m in ms])
    return v @ T[:3, :3].T + T[:3, 3]


def _tip_point(desc, meshes, leaf: str, Ts) -> list[float]:
    """The fingertip on the leaf link: its frame origin if it has no geometry, else the mean of the geometry's
    most distal vertices (within 1 mm of the extreme along the finger's last segment direction)."""
    ms = meshes.get(leaf, [])
    if not ms:
        return [0.0, 0.0, 0.0]
    j = desc.parent_joint(leaf)
    parent_T = Ts[j.parent] if j is not None else np.eye(4)
    d_world = Ts[leaf][:3, 3] - parent_T[:3, 3]
    v = np.concatenate([m.vertices for m in ms])  # link frame
    if np.linalg.norm(d_world) < 1e-6:
        d_local = v.mean(0)
    else:
        d_local = Ts[leaf][:3, :3].T @ d_world
    if np.linalg.norm(d_local) < 1e-9:
        d_local = np.array([0.0, 0.0, 1.0])
    d_local = d_local / np.linalg.norm(d_local)
    proj = v @ d_local
    sel = proj >= proj.max() - 1e-3
    return [float(x) for x in v[sel].mean(0)]


# ---------------------------------------------------------------------------------------------------
# fingers
# ---------------------------------------------------------------------------------------------------
def _finger_assignment(ctx: DerivationContext) -> dict[str, str]:
    """semantic finger -> leaf link.

    The thumb is the finger whose tip is farthest from the others' mean tip at the zero pose; the other
    fingers form a row across the palm (their base joints), and the index is the end of the row on the
    thumb's side. One chain is an index finger.
    """
    desc, Ts, leaves, chains = ctx.desc, ctx.Ts, ctx.leaves, ctx.chains
    tips = {
        lf: Ts[lf][:3, :3] @ np.array(_tip_point(desc, ctx.meshes, lf, Ts)) + Ts[lf][:3, 3] for lf in leaves
    }
    order = list(leaves)
    if len(order) > 5:
        raise HandAssetError(
            f"{desc.path}: {len(order)} finger chains found ({', '.join(order)}); set 'fingers' in the manifest"
        )
    if len(order) < 2:
        return {"index": order[0]}

    def far(lf):
        others = [tips[o] for o in order if o != lf]
        return float(np.linalg.norm(tips[lf] - np.mean(others, axis=0)))

    thumb = max(order, key=far) if len(order) >= 3 else order[0]
    rest = [lf for lf in order if lf != thumb]
    thumb_base = Ts[chains[thumb][0]][:3, 3]
    if len(rest) >= 2:
        bases = {lf: distinct_joints(desc, chains[lf], Ts, ctx.virtual)[-3:][0][1] for lf in rest}
        P = np.array([bases[lf] for lf in rest])  # (F, 3)
        c = P.mean(0)
        u = np.linalg.svd(P - c)[2][0]  # the row direction
        proj = {lf: float((bases[lf] - c) @ u) for lf in rest}
        rest.sort(key=lambda lf: proj[lf])
        side = float((thumb_base - c) @ u)
        if side > 1e-6:
            rest = rest[::-1]
    sem = ["thumb", *FINGERS[1 : 1 + len(rest)]]
    return dict(zip(sem, [thumb, *rest]))


def derive_fingers(m: HandManifest, ctx: DerivationContext) -> None:
    """``fingers``: each finger chain below the palm, named (:func:`_finger_assignment`), with its tip point."""
    desc = ctx.desc
    if not m.fingers:
        for fname, lf in _finger_assignment(ctx).items():
            m.fingers[fname] = Finger(list(ctx.chains[lf]), lf, _tip_point(desc, ctx.meshes, lf, ctx.Ts))
    for fname, f in m.fingers.items():
        for ln in [*f.links, f.tip_link]:
            if ln not in desc.links:
                raise HandAssetError(
                    f"{m.manifest_path}: fingers.{fname} names link {ln!r}, not in {desc.path.name}"
                )


# ---------------------------------------------------------------------------------------------------
# palm normal
# ---------------------------------------------------------------------------------------------------
def _closing_sum(m: HandManifest, ctx: DerivationContext, tip_world, exclude_aligned_with=None) -> np.ndarray:
    """(3,) sum over the non-thumb finger joints of the unit direction their flexion moves the finger."""
    desc, Ts, limits = ctx.desc, ctx.Ts, ctx.limits
    acc = np.zeros(3)
    for fn, f in m.fingers.items():
        if fn == "thumb" and len(m.fingers) > 1:
            continue
        for k, ln in enumerate(f.links):
            j = desc.parent_joint(ln)
            if j is None or j.name not in limits or j.type == "prismatic":
                continue
            a = Ts[ln][:3, :3] @ j.axis
            if exclude_aligned_with is not None and abs(float(a @ exclude_aligned_with)) >= SPREAD_ALIGNMENT:
                continue  # a spread joint: it moves the finger sideways, not toward the palm side
            s = joint_closing_sign(*limits[j.name])
            p0 = Ts[ln][:3, 3]
            # lever: the segment to the next joint down the finger (or to the tip)
            nxt = [Ts[x][:3, 3] for x in f.links[k + 1 :] if np.linalg.norm(Ts[x][:3, 3] - p0) > SAME_JOINT_M]
            lever = (nxt[0] if nxt else tip_world[fn]) - p0
            v = np.cross(a, lever)
            if np.linalg.norm(v) > 1e-9:
                acc += s * v / np.linalg.norm(v)
    return acc


def derive_palm_normal(m: HandManifest, ctx: DerivationContext) -> None:
    """``palm_normal`` (base frame): the side the fingers close toward.

    The palm plane holds the non-thumb finger joints at the zero pose; its normal, signed toward where the
    fingers close, is the palm normal. (It falls back to the closing direction if they are collinear.)
    """
    if m.palm_normal is not None:
        return
    desc, Ts = ctx.desc, ctx.Ts
    tip_world = ctx.tip_world(m)
    acc = _closing_sum(m, ctx, tip_world)
    if np.linalg.norm(acc) < 1e-9:
        raise HandAssetError(
            f"{desc.path}: cannot tell the palm side (no finger joint closes); set palm_normal"
        )
    acc2 = _closing_sum(m, ctx, tip_world, acc / np.linalg.norm(acc))  # second pass without the spread joints
    acc = acc2 if np.linalg.norm(acc2) > 1e-9 else acc
    acc = acc / np.linalg.norm(acc)

    def flexes(j, ln):
        return (
            j is not None
            and j.movable
            and j.type != "prismatic"
            and abs(float((Ts[ln][:3, :3] @ j.axis) @ acc)) < SPREAD_ALIGNMENT
        )

    pts = np.array([
        Ts[ln][:3, 3]
        for fn, f in m.fingers.items() if fn != "thumb" or len(m.fingers) == 1
        for ln in f.links
        if flexes(desc.parent_joint(ln), ln)
    ]).reshape(-1, 3)  # fmt: skip
    normal = acc
    if len(pts) >= 3:
        sv, vt = np.linalg.svd(pts - pts.mean(0))[1:]
        if sv[1] > 0.2 * sv[0]:
            normal = vt[2] * (1.0 if vt[2] @ acc >= 0 else -1.0)
    m.palm_normal = [float(x) for x in normal]


# ---------------------------------------------------------------------------------------------------
# template pose
# ---------------------------------------------------------------------------------------------------
def derive_template_pose(m: HandManifest, ctx: DerivationContext) -> None:
    """``template_q``: the zero pose with flexion joints :data:`TEMPLATE_FLEXION` of the way toward closing;
    mimic joints follow their source."""
    if m.template_q:
        return
    desc, limits, q_zero = ctx.desc, ctx.limits, ctx.q_zero
    n_palm = np.asarray(m.palm_normal, dtype=float)
    for f in m.fingers.values():
        for ln in f.links:
            j = desc.parent_joint(ln)
            if j is None or j.name not in limits:
                continue
            lo, hi = limits[j.name]
            q0 = q_zero[j.name]
            if ctx.is_flexion(j.name, ln, n_palm):
                s = joint_closing_sign(lo, hi, q0)
                target = hi if s > 0 else lo
                q0 = q0 + TEMPLATE_FLEXION * (target - q0)
            m.template_q[j.name] = float(q0)
    for n in m.joint_names:
        m.template_q.setdefault(n, q_zero[n])
    for jn, md in m.mimic.items():
        m.template_q[jn] = float(md["multiplier"] * m.template_q[md["source"]] + md.get("offset", 0.0))


# ---------------------------------------------------------------------------------------------------
# keypoints
# ---------------------------------------------------------------------------------------------------
def _finger_keypoints(m: HandManifest, ctx: DerivationContext, fn: str, f: Finger) -> None:
    """``<finger>_base|knuckle|joint|tip``: the last three anatomical joints and the tip (a finger with
    fewer joints gets interpolated points)."""
    Ts = ctx.Ts
    pts = distinct_joints(ctx.desc, f.links, Ts, ctx.virtual)
    tip = (f.tip_link, np.asarray(f.tip_xyz, dtype=float))
    kp = [(ln, np.zeros(3)) for ln, _ in pts[-3:]]
    if len(kp) == 2:
        # no third joint: put the middle keypoint halfway along the first segment
        a, b = ctx.world(kp[0][0], [0, 0, 0]), ctx.world(kp[1][0], [0, 0, 0])
        mid = np.linalg.inv(Ts[kp[0][0]]) @ np.r_[(a + b) / 2, 1.0]
        kp = [kp[0], (kp[0][0], mid[:3]), kp[1]]
    elif len(kp) == 1:
        a, t = ctx.world(kp[0][0], [0, 0, 0]), ctx.world(*tip)
        inv = np.linalg.inv(Ts[kp[0][0]])
        kp = [
            kp[0],
            (kp[0][0], (inv @ np.r_[a + (t - a) / 3, 1])[:3]),
            (kp[0][0], (inv @ np.r_[a + 2 * (t - a) / 3, 1])[:3]),
        ]
    for name, (ln, xyz) in zip(("base", "knuckle", "joint"), kp):
        m.keypoints[f"{fn}_{name}"] = {"link": ln, "xyz": [float(x) for x in xyz]}
    m.keypoints[f"{fn}_tip"] = {"link": tip[0], "xyz": [float(x) for x in tip[1]]}


def _wrist_keypoint(m: HandManifest, ctx: DerivationContext, n_palm: np.ndarray) -> None:
    """``wrist``: on the palm link, at the palm geometry's end opposite the fingers, in the palm's mid-plane."""
    palm, Ts = ctx.palm, ctx.Ts
    bases = np.array(
        [ctx.world(m.keypoints[f"{fn}_base"]["link"], m.keypoints[f"{fn}_base"]["xyz"]) for fn in m.fingers]
    )  # (F, 3)
    tip_world = ctx.tip_world(m)
    tipsa = np.array([tip_world[fn] for fn in m.fingers])  # (F, 3)
    axis = tipsa.mean(0) - bases.mean(0)
    axis = axis - (axis @ n_palm) * n_palm
    axis = axis / (np.linalg.norm(axis) or 1.0)
    pv = _link_vertices(ctx.meshes, palm, Ts[palm])
    if len(pv) == 0:
        wrist = Ts[palm][:3, 3]
    else:
        proj = (pv - bases.mean(0)) @ axis
        near = pv[proj <= proj.min() + 0.005]
        wrist = near.mean(0)
        # project onto the palm's mid-plane through the finger bases' centre
        wrist = wrist - ((wrist - bases.mean(0)) @ n_palm) * n_palm + 0.0 * n_palm
    inv = np.linalg.inv(Ts[palm])
    m.keypoints["wrist"] = {"link": palm, "xyz": [float(x) for x in (inv @ np.r_[wrist, 1])[:3]]}


def derive_keypoints(m: HandManifest, ctx: DerivationContext) -> None:
    """``keypoints``: the wrist and, per finger, base / knuckle / joint / tip."""
    if m.keypoints:
        return
    n_palm = np.asarray(m.palm_normal, dtype=float)
    for fn, f in m.fingers.items():
        _finger_keypoints(m, ctx, fn, f)
    _wrist_keypoint(m, ctx, n_palm)


# ---------------------------------------------------------------------------------------------------
# representation links
# ---------------------------------------------------------------------------------------------------
def derive_representation_links(m: HandManifest, ctx: DerivationContext) -> None:
    """``representation_links``: all links with geometry, minus the arm behind the wrist (ancestors of the
    palm reaching more than :data:`ARM_BEHIND_WRIST_M` behind it); a note names the dropped links."""
    if m.representation_links:
        return
    desc, meshes, Ts = ctx.desc, ctx.meshes, ctx.Ts
    wrist = ctx.world(m.keypoints["wrist"]["link"], m.keypoints["wrist"]["xyz"])
    mids = np.array(
        [ctx.world(m.keypoints[f"{fn}_base"]["link"], m.keypoints[f"{fn}_base"]["xyz"]) for fn in m.fingers]
    )
    axis = mids.mean(0) - wrist
    axis = axis / (np.linalg.norm(axis) or 1.0)
    ancestors = set(chain_links(desc, ctx.palm)[:-1])
    keep, dropped = [], []
    for ln in desc.dfs_links():
        if ln not in meshes:
            continue
        if ln in ancestors:
            v = _link_vertices(meshes, ln, Ts[ln])
            if len(v) and float(((v - wrist) @ axis).min()) < -ARM_BEHIND_WRIST_M:
                dropped.append(ln)
                continue
        keep.append(ln)
    m.representation_links = keep
    if dropped:
        m.notes.append(
            f"links {dropped} extend more than 6 cm behind the wrist (an arm); excluded from the representation "
            f"and penetration metrics (edit representation_links to change this)"
        )


# ---------------------------------------------------------------------------------------------------
# contact candidates
# ---------------------------------------------------------------------------------------------------
def _template_transforms(m: HandManifest, desc: RobotDescription) -> dict[str, np.ndarray]:
    """link -> (4, 4) pose at ``template_q`` in the base-link frame."""
    Tt_root = link_transforms_np(desc, dict(m.template_q))
    binv = np.linalg.inv(Tt_root[m.base_link])
    return {k: binv @ v for k, v in Tt_root.items()}


def _closing_direction(ctx, Tt, ln, flex_ancestor, tipw, n_palm) -> np.ndarray:
    """(3,) base-frame direction in which closing the nearest flexion joint above ``ln`` moves it."""
    if flex_ancestor is None:
        return n_palm
    fj, fl = flex_ancestor
    a = Tt[fl][:3, :3] @ fj.axis
    p = Tt[fl][:3, 3]
    centroid = Tt[ln][:3, :3] @ merge(ctx.meshes[ln]).vertices.mean(0) + Tt[ln][:3, 3]
    lever = centroid - p if np.linalg.norm(centroid - p) > 5e-3 else tipw - p
    v = np.cross(a, lever)
    s = joint_closing_sign(*ctx.limits[fj.name])
    return s * v / (np.linalg.norm(v) or 1.0) if s != 0 else n_palm


def _palmar_samples(ctx: DerivationContext, ln: str, R: np.ndarray, close: np.ndarray) -> np.ndarray | None:
    """:data:`CANDIDATES_PER_LINK` farthest-point samples of ``ln``'s surface facing ``close`` (link frame)."""
    _, _, _, pts, nrm = sample_surface(ctx.meshes[ln], 2000, seed=ctx.seed + zlib.crc32(ln.encode()) % 1000)
    ok = (nrm @ (R.T @ close)) > 0.5
    if ok.sum() < CANDIDATES_PER_LINK:
        ok = (nrm @ (R.T @ close)) > 0.0
    cand = pts[ok]
    if len(cand) == 0:
        return None
    return cand[farthest_point_sampling(cand, CANDIDATES_PER_LINK)]


def derive_contact_candidates(m: HandManifest, ctx: DerivationContext) -> None:
    """``contact_candidates``: per finger link of the representation, points of its surface that face the
    direction its nearest flexion joint closes in, at the template pose."""
    if m.contact_candidates:
        return
    desc, limits, meshes = ctx.desc, ctx.limits, ctx.meshes
    n_palm = np.asarray(m.palm_normal, dtype=float)
    Tt = _template_transforms(m, desc)
    for f in m.fingers.values():
        tipw = Tt[f.tip_link][:3, :3] @ np.asarray(f.tip_xyz) + Tt[f.tip_link][:3, 3]
        flex_ancestor = None
        for ln in [*f.links, f.tip_link]:
            j = desc.parent_joint(ln)
            if j is not None and j.name in limits and ctx.is_flexion(j.name, ln, n_palm):
                flex_ancestor = (j, ln)
            if ln not in meshes or ln not in m.representation_links:
                continue
            close = _closing_direction(ctx, Tt, ln, flex_ancestor, tipw, n_palm)
            sel = _palmar_samples(ctx, ln, Tt[ln][:3, :3], close)
            if sel is None:
                continue
            m.contact_candidates[ln] = [[round(float(x), 6) for x in p] for p in sel]


# ---------------------------------------------------------------------------------------------------
# collision proxies
# ---------------------------------------------------------------------------------------------------
def _fit_spheres(mesh, seed: int, max_spheres: int = 12) -> list[tuple[np.ndarray, float]]:
    """Cover a link with spheres: radius = half the thinnest extent, centres on a grid in the mid-plane."""
    _, _, _, pts, _ = sample_surface([mesh], 1500, seed)
    c = pts.mean(0)
    U = np.linalg.svd(pts - c, full_matrices=False)[2]  # rows: principal axes, longest first
    loc = (pts - c) @ U.T
    lo, hi = loc.min(0), loc.max(0)
    ext = hi - lo
    r = max(float(ext[2]) / 2, 0.003)
    r = min(r, float(ext[1]) / 2 if ext[1] > 0 else r)
    r = max(r, 0.003)
    centre = (lo + hi) / 2
    n1 = max(1, int(round((ext[0] - 2 * r) / (1.5 * r))) + 1) if ext[0] > 2 * r else 1
    n2 = max(1, int(round((ext[1] - 2 * r) / (1.5 * r))) + 1) if ext[1] > 2 * r else 1
    while n1 * n2 > max_spheres:
        if n2 > 1:
            n2 -= 1
        else:
            n1 -= 1
    a1 = np.linspace(lo[0] + r, hi[0] - r, n1) if n1 > 1 else np.array([centre[0]])
    a2 = np.linspace(lo[1] + r, hi[1] - r, n2) if n2 > 1 else np.array([centre[1]])
    out = []
    for x in a1:
        for y in a2:
            p_loc = np.array([x, y, centre[2]])
            out.append((c + p_loc @ U, r))
    return out


def derive_collision_proxies(m: HandManifest, ctx: DerivationContext) -> None:
    """``collision_proxies``: spheres fitted to each representation link (:func:`_fit_spheres`)."""
    if m.collision_proxies:
        return
    for ln in m.representation_links:
        for c, r in _fit_spheres(merge(ctx.meshes[ln]), ctx.seed):
            m.collision_proxies.append(
                {"link": ln, "xyz": [round(float(x), 6) for x in c], "radius": round(float(r), 6)}
            )


# ---------------------------------------------------------------------------------------------------
# the pipeline
# ---------------------------------------------------------------------------------------------------
#: the geometric steps, in dependency order (each may read the fields the earlier ones filled)
STEPS: tuple[Callable[[HandManifest, DerivationContext], None], ...] = (
    derive_fingers,
    derive_palm_normal,
    derive_template_pose,
    derive_keypoints,
    derive_representation_links,
    derive_contact_candidates,
    derive_collision_proxies,
)


def derive_surface(m: HandManifest, desc: RobotDescription) -> None:
    """``surface``: which geometry is the hand's surface, for a manifest that leaves it empty.

    The visual surface is kept (``surface: visual``). The simulator touches with the collision elements, so
    where the visual surfaces lie more than :data:`SURFACE_GAP_M` from the collision geometry (median over
    the links that have both kinds, :func:`~.geometry.surface_gap`), a note gives the gap and the way to make
    the collision geometry the surface (``--surface collision``): the representation, contact candidates,
    self-collision spheres and penetration then describe the hand that is simulated. It is not the default:
    on the one hand measured so far (the Shadow URDF of ``shadowhand_sr_grasp``, 12 mm gap) the synthesizer
    accepted 14 of 48 candidates with the collision surface and 19 of 48 with the visual one (docs/adapt.md).

    Only ``intermash hand add`` and ``hand check`` run this step: a manifest read from disk without the
    field keeps the visual surface (:func:`fill_manifest` does not change it).
    """
    if m.surface is not None:
        return
    m.surface = "visual"
    if m.collides == "visual":  # the simulator collides with the surface itself: no gap
        return
    gap = surface_gap(desc)
    med = float(np.median(list(gap.values()))) if gap else 0.0
    if med <= SURFACE_GAP_M:
        return
    worst = sorted(gap.items(), key=lambda kv: -kv[1])[:3]
    m.notes.append(
        f"the collision geometry differs from the visual surface (median gap {med * 1000:.1f} mm over {len(gap)} "
        f"links; largest {', '.join(f'{k} {v * 1000:.1f} mm' for k, v in worst)}); the simulator touches with "
        "the collision geometry and the hand's surface is the visual one (add again with --collides visual, or "
        "set collides: visual, to simulate the visual meshes; or with --surface collision, or surface: "
        "collision, to make the collision geometry the surface)"
    )


def fill_manifest(m: HandManifest, desc: RobotDescription, seed: int = 0) -> HandManifest:
    """Fill every field the manifest leaves empty with the derived value (in place; returns ``m``)."""
    virtual = virtual_root_joints(desc)
    derive_base_link(m, desc, virtual)
    derive_joint_order(m, desc, virtual)
    derive_mimic(m, desc)
    ctx = DerivationContext.at_zero_pose(m, desc, virtual, seed)
    for step in STEPS:
        step(m, ctx)
    return m


def derive_manifest(desc: RobotDescription, name: str, model: str, folder, seed: int = 0) -> HandManifest:
    """A complete manifest for a description, every field derived."""
    m = HandManifest(name=name, model=model, folder=Path(folder), format=desc.format)
    if desc.format == "mjcf":
        m.mjcf_root_body = desc.root
    derive_surface(m, desc)
    fill_manifest(m, desc, seed=seed)
    return m
