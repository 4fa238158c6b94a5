"""Structural rules on a description's tree, used to derive a manifest: virtual root joints, the base link,
finger chains and the palm link, the anatomical joints along a finger, joint limits and closing directions.
"""

from __future__ import annotations

import math

import numpy as np

from intermash_core.errors import HandAssetError

from .robot_model import RobotDescription

__all__ = [
    "SAME_JOINT_M",
    "virtual_root_joints",
    "base_link_after",
    "chain_links",
    "lowest_common_ancestor",
    "finger_leaves",
    "distinct_joints",
    "joint_limits",
    "joint_closing_sign",
]

#: consecutive joint positions closer than this are one anatomical joint (e.g. Shadow J4/J3)
SAME_JOINT_M = 0.003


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


def base_link_after(desc: RobotDescription, virtual: list[str]) -> str:
    """The link after the virtual root joints (the root when there are none), skipping fixed virtual links."""
    if not virtual:
        return desc.root
    last = desc.joint(virtual[-1])
    link = last.child
    while True:
        kids = desc.children(link)
        if len(kids) == 1 and kids[0].type == "fixed" and "virtual" in link.lower():
            link = kids[0].child
        else:
            return link


def chain_links(desc: RobotDescription, leaf: str) -> list[str]:
    """Links from the root down to ``leaf`` (root first)."""
    links = [leaf]
    cur = leaf
    while True:
        j = desc.parent_joint(cur)
        if j is None:
            return links[::-1]
        links.append(j.parent)
        cur = j.parent


def lowest_common_ancestor(paths: list[list[str]]) -> str:
    """The last link shared by every root-first path."""
    common = paths[0]
    for p in paths[1:]:
        n = 0
        while n < min(len(common), len(p)) and common[n] == p[n]:
            n += 1
        common = common[:n]
    return common[-1]


def finger_leaves(desc: RobotDescription, virtual: set[str]) -> tuple[str, list[str]]:
    """``(palm link, finger leaf links)``: leaves below a movable (non-virtual) joint, and the lowest link
    they share such that each still has a movable joint below it."""
    leaves = [n for n in desc.links if not desc.children(n)]

    def movable_between(top: str, leaf: str) -> int:
        path = chain_links(desc, leaf)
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
        palm = lowest_common_ancestor([chain_links(desc, lf) for lf in cands])
        kept = [lf for lf in cands if movable_between(palm, lf) > 0]
        if len(kept) == len(cands) or not kept:
            return palm, cands
        cands = kept


def distinct_joints(desc: RobotDescription, links, Ts, vset) -> list[tuple[str, np.ndarray]]:
    """(link, (3,) position) of the anatomical joints along a finger: movable joints, coincident ones merged
    (the distal link is kept). ``Ts``: link -> (4, 4) pose."""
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


def joint_limits(desc: RobotDescription, name: str) -> tuple[float, float]:
    """``(lower, upper)`` of a joint; continuous joints are ``[-pi, pi]``; missing/inverted limits raise."""
    j = desc.joint(name)
    if j.type == "continuous":
        return -math.pi, math.pi
    if j.lower is None or j.upper is None:
        raise HandAssetError(f"{desc.path}: joint {name!r} has no limits; add <limit lower=... upper=...>")
    if j.lower > j.upper:
        raise HandAssetError(f"{desc.path}: joint {name!r} has lower limit {j.lower} > upper {j.upper}")
    return float(j.lower), float(j.upper)


def joint_closing_sign(lower: float, upper: float, q0: float = 0.0) -> float:
    """+1 if a joint has more range above ``q0`` than below (flexion closes toward +), else -1 (0 if even)."""
    q0 = min(max(q0, lower), upper)
    up, down = upper - q0, q0 - lower
    if abs(up - down) < 1e-6:
        return 0.0
    return 1.0 if up > down else -1.0
