"""Derive a hand's annotations from its robot description alone (no per-hand tables).

Everything ``intermash hand add`` writes into a manifest comes from here: the base link and joint order,
the semantic fingers (which chain is the thumb, index, ...), homologous keypoints, the palm normal, the
template pose, contact candidates on the palmar side of the finger links, self-collision spheres, and the
links the representation uses. Each rule is documented where it is computed; a manifest may override any
result by hand.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from intermash_core.errors import HandAssetError
from intermash_core.geometry.sampling import farthest_point_sampling

from .description import RobotDescription
from .geometry import link_meshes, merge, sample_surface
from .kinematics_np import link_transforms_np
from .manifest import FINGERS, Finger, HandManifest

__all__ = ["derive_manifest", "virtual_root_joints", "joint_closing_sign", "fill_manifest"]

#: a joint axis this aligned with the palm normal is an ab/adduction (spread) joint, not a flexion joint
SPREAD_ALIGNMENT = 0.7
#: consecutive joint positions closer than this are one anatomical joint (e.g. Shadow J4/J3)
SAME_JOINT_M = 0.003
#: contact candidates per finger link (DexGraspNet uses 10)
CANDIDATES_PER_LINK = 10


def virtual_root_joints(desc: RobotDescription) -> list[str]:
    """Joints at the root that only move the whole hand: prismatic or named ``virtual*``, on a single chain."""
    out: list[str] = []
    link = desc.root
    while True:
        kids = desc.children(link)
        if len(kids) != 1:
            return out
        j = kids[0]
        if j.movable:
            if j.type == "prismatic" or "virtual" in j.name.lower():
                out.append(j.name)
            else:
                return out
        link = j.child


def _base_link(desc: RobotDescription, virtual: list[str]) -> str:
    if not virtual:
        return desc.root
    last = desc.joint(virtual[-1])
    link = last.child
    # skip fixed links that still belong to the virtual chain
    while True:
        kids = desc.children(link)
        if len(kids) == 1 and kids[0].type == "fixed" and "virtual" in link.lower():
            link = kids[0].child
        else:
            return link


def _chain_links(desc: RobotDescription, leaf: str) -> list[str]:
    links = [leaf]
    cur = leaf
    while True:
        j = desc.parent_joint(cur)
        if j is None:
            return links[::-1]
        links.append(j.parent)
        cur = j.parent


def _lca(paths: list[list[str]]) -> str:
    common = paths[0]
    for p in paths[1:]:
        n = 0
        while n < min(len(common), len(p)) and common[n] == p[n]:
            n += 1
        common = common[:n]
    return common[-1]


def _finger_leaves(desc: RobotDescription, virtual: set[str]) -> tuple[str, list[str]]:
    leaves = [n for n in desc.links if not desc.children(n)]

    def movable_between(top: str, leaf: str) -> int:
        path = _chain_links(desc, leaf)
        below = path[path.index(top) + 1 :] if top in path else path
        return sum(
            1
            for ln in below
            if (j := desc.parent_joint(ln)) is not None and j.movable and j.name not in virtual
        )

    cands = [lf for lf in leaves if movable_between(desc.root, lf) > 0]
    if not cands:
        raise HandAssetError(f"{desc.path}: no chain with a movable joint was found; a hand needs fingers")
    while True:
        palm = _lca([_chain_links(desc, lf) for lf in cands])
        kept = [lf for lf in cands if movable_between(palm, lf) > 0]
        if len(kept) == len(cands) or not kept:
            return palm, cands
        cands = kept


def _link_vertices(meshes, link, T) -> np.ndarray:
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


def _distinct_joints(desc, links, Ts, vset) -> list[tuple[str, np.ndarray]]:
    """(link, position) of the anatomical joints along a finger: movable joints, coincident ones merged
    (the distal link is kept)."""
    pts: list[tuple[str, np.ndarray]] = []
    for ln in links:
        j = desc.parent_joint(ln)
        if j is None or not j.movable or j.name in vset:
            continue
        p = Ts[ln][:3, 3]
        if pts and np.linalg.norm(pts[-1][1] - p) < SAME_JOINT_M:
            pts[-1] = (ln, p)
        else:
            pts.append((ln, p))
    return pts


def joint_closing_sign(lower: float, upper: float, q0: float = 0.0) -> float:
    """+1 if a joint has more range above ``q0`` than below (flexion closes toward +), else -1 (0 if even)."""
    q0 = min(max(q0, lower), upper)
    up, down = upper - q0, q0 - lower
    if abs(up - down) < 1e-6:
        return 0.0
    return 1.0 if up > down else -1.0


def _limits(desc, name) -> tuple[float, float]:
    j = desc.joint(name)
    if j.type == "continuous":
        return -math.pi, math.pi
    if j.lower is None or j.upper is None:
        raise HandAssetError(f"{desc.path}: joint {name!r} has no limits; add <limit lower=... upper=...>")
    if j.lower > j.upper:
        raise HandAssetError(f"{desc.path}: joint {name!r} has lower limit {j.lower} > upper {j.upper}")
    return float(j.lower), float(j.upper)


def fill_manifest(m: HandManifest, desc: RobotDescription, seed: int = 0) -> HandManifest:
    """Fill every field the manifest leaves empty with the derived value (in place; returns ``m``)."""
    virtual = virtual_root_joints(desc)
    vset = set(virtual)
    if m.base_link is None:
        m.base_link = _base_link(desc, virtual)
    if m.base_link not in desc.links:
        raise HandAssetError(
            f"{m.manifest_path}: base_link {m.base_link!r} is not a link of {desc.path.name}"
        )
    movable = [n for n in desc.dfs_joint_order() if n not in vset]
    if not m.joint_names:
        m.joint_names = movable
    else:
        unknown = [n for n in m.joint_names if n not in {j.name for j in desc.joints}]
        if unknown:
            raise HandAssetError(
                f"{m.manifest_path}: joint_names lists {unknown}, not joints of {desc.path.name}"
            )
        missing = [n for n in movable if n not in m.joint_names]
        if missing:
            raise HandAssetError(f"{m.manifest_path}: joint_names misses movable joints {missing}")
    for j in desc.joints:
        if j.mimic is not None and j.name not in m.mimic and j.name in m.joint_names:
            m.mimic[j.name] = {"source": j.mimic[0], "multiplier": j.mimic[1], "offset": j.mimic[2]}
    for jn, md in m.mimic.items():
        if jn not in m.joint_names or md.get("source") not in m.joint_names:
            raise HandAssetError(f"{m.manifest_path}: mimic.{jn} refers to joints not in joint_names")
    limits = {n: _limits(desc, n) for n in m.joint_names}
    q_zero = {n: min(max(0.0, lo), hi) for n, (lo, hi) in limits.items()}
    # zero pose of the hand, in the base-link frame
    Ts_root = link_transforms_np(desc, q_zero)
    base_inv = np.linalg.inv(Ts_root[m.base_link])
    Ts = {k: base_inv @ v for k, v in Ts_root.items()}
    meshes = link_meshes(desc, "surface")

    palm, leaves = _finger_leaves(desc, vset)
    chains = {}
    for lf in leaves:
        path = _chain_links(desc, lf)
        chains[lf] = path[path.index(palm) + 1 :]

    # ---- semantic fingers --------------------------------------------------------------------------------
    if not m.fingers:
        tips = {
            lf: Ts[lf][:3, :3] @ np.array(_tip_point(desc, meshes, lf, Ts)) + Ts[lf][:3, 3] for lf in leaves
        }
        order = list(leaves)
        if len(order) > 5:
            raise HandAssetError(
                f"{desc.path}: {len(order)} finger chains found ({', '.join(order)}); set 'fingers' in the manifest"
            )
        if len(order) >= 2:
            # thumb: the finger whose tip is farthest from the others' mean tip at the zero pose
            def far(lf):
                others = [tips[o] for o in order if o != lf]
                return float(np.linalg.norm(tips[lf] - np.mean(others, axis=0)))

            thumb = max(order, key=far) if len(order) >= 3 else order[0]
            rest = [lf for lf in order if lf != thumb]
            thumb_base = Ts[chains[thumb][0]][:3, 3]
            if len(rest) >= 2:
                # the other fingers form a row across the palm (their base links); index is the end of the row
                # on the thumb's side
                bases = {lf: _distinct_joints(desc, chains[lf], Ts, vset)[-3:][0][1] for lf in rest}
                P = np.array([bases[lf] for lf in rest])
                c = P.mean(0)
                u = np.linalg.svd(P - c)[2][0]
                proj = {lf: float((bases[lf] - c) @ u) for lf in rest}
                rest.sort(key=lambda lf: proj[lf])
                side = float((thumb_base - c) @ u)
                if side > 1e-6:
                    rest = rest[::-1]
            sem = ["thumb", *FINGERS[1 : 1 + len(rest)]]
            assign = dict(zip(sem, [thumb, *rest]))
        else:
            assign = {"index": order[0]}
        for fname, lf in assign.items():
            m.fingers[fname] = Finger(list(chains[lf]), lf, _tip_point(desc, meshes, lf, Ts))
    for fname, f in m.fingers.items():
        for ln in [*f.links, f.tip_link]:
            if ln not in desc.links:
                raise HandAssetError(
                    f"{m.manifest_path}: fingers.{fname} names link {ln!r}, not in {desc.path.name}"
                )

    def world(link, xyz):
        return Ts[link][:3, :3] @ np.asarray(xyz, dtype=float) + Ts[link][:3, 3]

    tip_world = {fn: world(f.tip_link, f.tip_xyz) for fn, f in m.fingers.items()}

    # ---- palm normal (base frame): the side the fingers close toward ------------------------------------
    if m.palm_normal is None:

        def closing_sum(exclude_aligned_with=None):
            acc = np.zeros(3)
            for fn, f in m.fingers.items():
                if fn == "thumb" and len(m.fingers) > 1:
                    continue
                for k, ln in enumerate(f.links):
                    j = desc.parent_joint(ln)
                    if j is None or j.name not in limits or j.type == "prismatic":
                        continue
                    a = Ts[ln][:3, :3] @ j.axis
                    if (
                        exclude_aligned_with is not None
                        and abs(float(a @ exclude_aligned_with)) >= SPREAD_ALIGNMENT
                    ):
                        continue  # a spread joint: it moves the finger sideways, not toward the palm side
                    s = joint_closing_sign(*limits[j.name])
                    p0 = Ts[ln][:3, 3]
                    # lever: the segment to the next joint down the finger (or to the tip)
                    nxt = [
                        Ts[x][:3, 3]
                        for x in f.links[k + 1 :]
                        if np.linalg.norm(Ts[x][:3, 3] - p0) > SAME_JOINT_M
                    ]
                    lever = (nxt[0] if nxt else tip_world[fn]) - p0
                    v = np.cross(a, lever)
                    if np.linalg.norm(v) > 1e-9:
                        acc += s * v / np.linalg.norm(v)
            return acc

        acc = closing_sum()
        if np.linalg.norm(acc) < 1e-9:
            raise HandAssetError(
                f"{desc.path}: cannot tell the palm side (no finger joint closes); set palm_normal"
            )
        acc2 = closing_sum(acc / np.linalg.norm(acc))  # second pass without the spread joints
        acc = acc2 if np.linalg.norm(acc2) > 1e-9 else acc
        acc = acc / np.linalg.norm(acc)

        # The palm plane holds the non-thumb finger joints at the zero pose; its normal, signed toward where
        # the fingers close, is the palm normal. (Fall back to the closing direction if they are collinear.)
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
    n_palm = np.asarray(m.palm_normal, dtype=float)

    def is_flexion(jname, link):
        j = desc.joint(jname)
        a = Ts[link][:3, :3] @ j.axis
        return j.type != "prismatic" and abs(float(a @ n_palm)) < SPREAD_ALIGNMENT

    # ---- template pose: zero pose, flexion joints 15 % of the way toward closing -------------------------
    if not m.template_q:
        for f in m.fingers.values():
            for ln in f.links:
                j = desc.parent_joint(ln)
                if j is None or j.name not in limits:
                    continue
                lo, hi = limits[j.name]
                q0 = q_zero[j.name]
                if is_flexion(j.name, ln):
                    s = joint_closing_sign(lo, hi, q0)
                    target = hi if s > 0 else lo
                    q0 = q0 + 0.15 * (target - q0)
                m.template_q[j.name] = float(q0)
        for n in m.joint_names:
            m.template_q.setdefault(n, q_zero[n])
        for jn, md in m.mimic.items():
            m.template_q[jn] = float(md["multiplier"] * m.template_q[md["source"]] + md.get("offset", 0.0))

    # ---- keypoints: wrist + per finger base / knuckle / joint / tip --------------------------------------
    if not m.keypoints:
        for fn, f in m.fingers.items():
            pts = _distinct_joints(desc, f.links, Ts, vset)
            tip = (f.tip_link, np.asarray(f.tip_xyz, dtype=float))
            kp = [(ln, np.zeros(3)) for ln, _ in pts[-3:]]
            if len(kp) == 2:
                # no third joint: put the middle keypoint halfway along the first segment
                a, b = world(kp[0][0], [0, 0, 0]), world(kp[1][0], [0, 0, 0])
                mid = np.linalg.inv(Ts[kp[0][0]]) @ np.r_[(a + b) / 2, 1.0]
                kp = [kp[0], (kp[0][0], mid[:3]), kp[1]]
            elif len(kp) == 1:
                a, t = world(kp[0][0], [0, 0, 0]), world(*tip)
                inv = np.linalg.inv(Ts[kp[0][0]])
                kp = [
                    kp[0],
                    (kp[0][0], (inv @ np.r_[a + (t - a) / 3, 1])[:3]),
                    (kp[0][0], (inv @ np.r_[a + 2 * (t - a) / 3, 1])[:3]),
                ]
            for name, (ln, xyz) in zip(("base", "knuckle", "joint"), kp):
                m.keypoints[f"{fn}_{name}"] = {"link": ln, "xyz": [float(x) for x in xyz]}
            m.keypoints[f"{fn}_tip"] = {"link": tip[0], "xyz": [float(x) for x in tip[1]]}
        # wrist: on the palm link, at the palm geometry's end opposite the fingers
        bases = np.array(
            [world(m.keypoints[f"{fn}_base"]["link"], m.keypoints[f"{fn}_base"]["xyz"]) for fn in m.fingers]
        )
        tipsa = np.array([tip_world[fn] for fn in m.fingers])
        axis = tipsa.mean(0) - bases.mean(0)
        axis = axis - (axis @ n_palm) * n_palm
        axis = axis / (np.linalg.norm(axis) or 1.0)
        pv = _link_vertices(meshes, palm, Ts[palm])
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

    # ---- representation links: all links with geometry, minus the arm behind the wrist ------------------
    if not m.representation_links:
        wrist = world(m.keypoints["wrist"]["link"], m.keypoints["wrist"]["xyz"])
        mids = np.array(
            [world(m.keypoints[f"{fn}_base"]["link"], m.keypoints[f"{fn}_base"]["xyz"]) for fn in m.fingers]
        )
        axis = mids.mean(0) - wrist
        axis = axis / (np.linalg.norm(axis) or 1.0)
        ancestors = set(_chain_links(desc, palm)[:-1])
        keep, dropped = [], []
        for ln in desc.dfs_links():
            if ln not in meshes:
                continue
            if ln in ancestors:
                v = _link_vertices(meshes, ln, Ts[ln])
                if len(v) and float(((v - wrist) @ axis).min()) < -0.06:
                    dropped.append(ln)
                    continue
            keep.append(ln)
        m.representation_links = keep
        if dropped:
            m.notes.append(
                f"links {dropped} extend more than 6 cm behind the wrist (an arm); excluded from the representation "
                f"and penetration metrics (edit representation_links to change this)"
            )

    # ---- contact candidates on the palmar side of finger links -------------------------------------------
    if not m.contact_candidates:
        q_t = dict(m.template_q)
        Tt_root = link_transforms_np(desc, q_t)
        binv = np.linalg.inv(Tt_root[m.base_link])
        Tt = {k: binv @ v for k, v in Tt_root.items()}
        for f in m.fingers.values():
            tipw = Tt[f.tip_link][:3, :3] @ np.asarray(f.tip_xyz) + Tt[f.tip_link][:3, 3]
            flex_ancestor = None
            for ln in [*f.links, f.tip_link]:
                j = desc.parent_joint(ln)
                if j is not None and j.name in limits and is_flexion(j.name, ln):
                    flex_ancestor = (j, ln)
                if ln not in meshes or ln not in m.representation_links:
                    continue
                if flex_ancestor is None:
                    close = n_palm
                else:
                    fj, fl = flex_ancestor
                    a = Tt[fl][:3, :3] @ fj.axis
                    p = Tt[fl][:3, 3]
                    centroid = Tt[ln][:3, :3] @ merge(meshes[ln]).vertices.mean(0) + Tt[ln][:3, 3]
                    lever = centroid - p if np.linalg.norm(centroid - p) > 5e-3 else tipw - p
                    v = np.cross(a, lever)
                    s = joint_closing_sign(*limits[fj.name])
                    close = s * v / (np.linalg.norm(v) or 1.0) if s != 0 else n_palm
                mi, fi, _, pts, nrm = sample_surface(
                    meshes[ln], 2000, seed=seed + zlib.crc32(ln.encode()) % 1000
                )
                R = Tt[ln][:3, :3]
                ok = (nrm @ (R.T @ close)) > 0.5
                if ok.sum() < CANDIDATES_PER_LINK:
                    ok = (nrm @ (R.T @ close)) > 0.0
                cand = pts[ok]
                if len(cand) == 0:
                    continue
                sel = farthest_point_sampling(cand, CANDIDATES_PER_LINK)
                m.contact_candidates[ln] = [[round(float(x), 6) for x in p] for p in cand[sel]]

    # ---- self-collision proxies: spheres fitted to each representation link ------------------------------
    if not m.collision_proxies:
        for ln in m.representation_links:
            for c, r in _fit_spheres(merge(meshes[ln]), seed):
                m.collision_proxies.append(
                    {"link": ln, "xyz": [round(float(x), 6) for x in c], "radius": round(float(r), 6)}
                )
    return m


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


def derive_manifest(desc: RobotDescription, name: str, model: str, folder, seed: int = 0) -> HandManifest:
    """A complete manifest for a description, every field derived."""
    from pathlib import Path

    m = HandManifest(name=name, model=model, folder=Path(folder), format=desc.format)
    if desc.format == "mjcf":
        m.mjcf_root_body = desc.root
    fill_manifest(m, desc, seed=seed)
    return m
