"""The neutral robot description every reader produces: links with geometry, joints, one root.

Nothing here knows a file format or a hand by name. :func:`assemble_description` is the one place a
description is put together, so the tree checks (one parent per link, one root, no cycles, mimic sources
that exist) are the same for URDF, MJCF and mirrored descriptions.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from intermash_core.errors import HandAssetError
from intermash_core.interfaces.kinematics import LinkInertial

__all__ = ["Geometry", "Link", "Joint", "RobotDescription", "assemble_description", "principal_inertial"]


@dataclasses.dataclass
class Geometry:
    """One visual or collision element of a link, in the link frame.

    ``kind`` is ``box`` (``size`` = full extents), ``cylinder`` (``radius``, ``length``, along z), ``sphere``
    (``radius``), ``capsule`` (``radius``, ``length`` of the straight part, along z), ``ellipsoid`` (``size``
    = semi-axes), or ``mesh`` (``path`` and ``scale``, or inline ``vertices``/``faces``).
    """

    kind: str
    origin: np.ndarray  # (4, 4)
    size: tuple[float, ...] = ()
    radius: float = 0.0
    length: float = 0.0
    path: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    source: str = ""  # e.g. 'package://foo/bar.stl' as written in the file


def principal_inertial(mass: float, origin: np.ndarray, tensor: np.ndarray) -> LinkInertial:
    """The :class:`LinkInertial` of a mass ``mass`` whose (3, 3) inertia ``tensor`` is given about the centre of
    mass in the frame ``origin`` (4, 4, link frame): the tensor's eigenvectors (a right-handed frame) become
    the principal axes. Moments within round-off of zero are clamped to zero."""
    tensor = 0.5 * (np.asarray(tensor, dtype=np.float64) + np.asarray(tensor, dtype=np.float64).T)
    w, V = np.linalg.eigh(tensor)  # tensor = V diag(w) V^T
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    frame = np.asarray(origin, dtype=np.float64).copy()
    frame[:3, :3] = frame[:3, :3] @ V
    return LinkInertial(float(mass), frame, np.clip(w, 0.0, None))


@dataclasses.dataclass
class Link:
    """A link, its geometry (link frame) and, where the file declares them, its mass properties."""

    name: str
    visuals: list[Geometry] = dataclasses.field(default_factory=list)
    collisions: list[Geometry] = dataclasses.field(default_factory=list)
    inertial: LinkInertial | None = None


@dataclasses.dataclass
class Joint:
    """A joint between two links; ``origin`` is the parent link -> joint frame transform."""

    name: str
    type: str  # revolute, continuous, prismatic, fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link -> joint frame
    axis: np.ndarray  # (3,) in the joint frame
    lower: float | None = None
    upper: float | None = None
    mimic: tuple[str, float, float] | None = None  # (source joint, multiplier, offset)
    effort: float | None = None  # force/torque limit (URDF <limit effort>, MJCF actuator forcerange)

    @property
    def movable(self) -> bool:
        return self.type in ("revolute", "continuous", "prismatic")


@dataclasses.dataclass
class RobotDescription:
    """A parsed robot: links, joints (file order), root, plus the text pytorch-kinematics builds from."""

    path: Path
    format: str  # "urdf" or "mjcf"
    name: str
    links: dict[str, Link]
    joints: list[Joint]
    root: str
    model_text: (
        str  # URDF text of the kinematics (for MJCF and mirrored hands: an equivalent kinematics-only URDF)
    )
    mjcf_assets: dict[str, bytes] = dataclasses.field(default_factory=dict)
    notes: list[str] = dataclasses.field(default_factory=list)

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints:
            if j.child == link:
                return j
        return None

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints if j.parent == link]

    def movable_joints(self) -> list[Joint]:
        return [j for j in self.joints if j.movable]

    def dfs_joint_order(self) -> list[str]:
        """Movable joints in depth-first order from the root, children in file order (pytorch-kinematics)."""
        out: list[str] = []

        def rec(link: str) -> None:
            for j in self.children(link):
                if j.movable:
                    out.append(j.name)
                rec(j.child)

        rec(self.root)
        return out

    def dfs_links(self) -> list[str]:
        """Links in depth-first order from the root, children in file order."""
        out = [self.root]

        def rec(link: str) -> None:
            for j in self.children(link):
                out.append(j.child)
                rec(j.child)

        rec(self.root)
        return out

    def chain_to(self, link: str) -> list[Joint]:
        """Joints from the root down to ``link`` (root first)."""
        chain = []
        cur = link
        while True:
            j = self.parent_joint(cur)
            if j is None:
                return chain[::-1]
            chain.append(j)
            cur = j.parent


def assemble_description(
    path: Path,
    fmt: str,
    name: str,
    links: dict[str, Link],
    joints: list[Joint],
    text: str,
    notes: list[str],
    assets: dict[str, bytes] | None = None,
) -> RobotDescription:
    """Check that links and joints form one tree and return the description.

    Raises
    ------
    HandAssetError
        Naming ``path`` and the offending links/joints: a link with two parents, a cycle, several roots, a
        disconnected part, or a mimic joint whose source is not a joint.
    """
    parent_of = _parent_joint_of(path, joints)
    roots = [n for n in links if n not in parent_of]
    parent_link = {j.child: j.parent for j in joints}

    def cycle_error(start: str) -> HandAssetError:
        cyc = _cycle_from(start, parent_link)
        names = [parent_of[ln] for ln in cyc]
        return HandAssetError(
            f"{path}: the joints {names} form a cycle through links {cyc} (starting at link {cyc[0]!r}); a hand is a tree"
        )

    if not roots:
        raise cycle_error(next(iter(links)))
    # every link must be reachable from one root; otherwise there is a cycle or a disconnected part
    by_parent: dict[str, list[Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    reach: set[str] = set()
    stack = [roots[0]]
    while stack:
        cur = stack.pop()
        if cur in reach:
            raise cycle_error(cur)
        reach.add(cur)
        stack.extend(j.child for j in by_parent.get(cur, []))
    if len(roots) > 1:
        raise HandAssetError(
            f"{path}: the description has {len(roots)} root links ({', '.join(roots[:6])}); connect them with "
            f"fixed joints so there is exactly one root"
        )
    unreached = set(links) - reach
    if unreached:
        raise cycle_error(sorted(unreached)[0])
    _check_mimic_sources(path, joints)
    return RobotDescription(path, fmt, name, links, joints, roots[0], text, assets or {}, notes)


def _parent_joint_of(path: Path, joints: list[Joint]) -> dict[str, str]:
    """child link -> name of the joint leading to it (a link with two parents is an error)."""
    parent_of: dict[str, str] = {}
    for j in joints:
        if j.child in parent_of:
            raise HandAssetError(
                f"{path}: link {j.child!r} has two parents ({parent_of[j.child]!r} and joint {j.name!r}); a hand is a tree"
            )
        parent_of[j.child] = j.name
    return parent_of


def _cycle_from(start: str, parent_link: dict[str, str]) -> list[str]:
    """The links of the cycle reached by walking parents up from ``start`` (empty if there is none)."""
    seen, cur = [], start
    while cur in parent_link and cur not in seen:
        seen.append(cur)
        cur = parent_link[cur]
    return seen[seen.index(cur) :] if cur in seen else []


def _check_mimic_sources(path: Path, joints: list[Joint]) -> None:
    jn = {j.name for j in joints}
    for j in joints:
        if j.mimic is not None and j.mimic[0] not in jn:
            raise HandAssetError(
                f"{path}: joint {j.name!r} mimics {j.mimic[0]!r}, which is not a joint of this model"
            )
