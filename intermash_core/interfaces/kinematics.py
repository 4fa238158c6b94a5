"""The kinematic-tree view of a hand: what a simulator needs to build the hand as an articulation.

A hand offers it as the capability ``kinematic_tree`` (see
:data:`~intermash_core.interfaces.embodiment.HAND_CAPABILITIES`); a simulator asks for it with
``require(hand, "kinematic_tree", "the SAPIEN evaluator")`` and so gets a usage error naming the missing
capability from a hand without one (a skinned MANO hand has no links to simulate). Arrays are NumPy, in metres
and radians; nothing here imports NumPy itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

__all__ = ["TreeJoint", "LinkInertial", "KinematicTree"]


@dataclasses.dataclass(frozen=True)
class TreeJoint:
    """The joint that leads from a parent link to a child link.

    Attributes
    ----------
    name : str
        The joint's name (a name of ``HandEmbodiment.joint_names`` when it is part of the joint vector;
        other joints, e.g. virtual root joints, are welded by a simulator).
    type : str
        ``"revolute"``, ``"continuous"``, ``"prismatic"`` or ``"fixed"``.
    parent, child : str
        Link names.
    origin : ndarray
        (4, 4) the joint frame in the parent link's frame (the child link's frame at joint value 0).
    axis : ndarray
        (3,) unit rotation axis (sliding direction for prismatic joints) in the joint frame.
    lower, upper : float or None
        Joint limits (``None`` for continuous and fixed joints).
    effort : float or None
        The force/torque limit of the joint's drive, ``None`` where the hand gives none.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: Any
    axis: Any
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None


@dataclasses.dataclass(frozen=True)
class LinkInertial:
    """A link's mass properties as its hand description declares them (URDF ``<inertial>``, MJCF ``<inertial>``
    or what MuJoCo compiles from the body's geoms).

    Attributes
    ----------
    mass : float
        kg, > 0.
    frame : ndarray
        (4, 4) the principal-axes frame at the centre of mass, in the link frame.
    principal : ndarray
        (3,) the principal moments of inertia about ``frame``'s axes, kg m^2, each >= 0.
    """

    mass: float
    frame: Any
    principal: Any


@dataclasses.dataclass(frozen=True)
class KinematicTree:
    """A hand as a tree of rigid links with collision geometry, plus which links make up each finger.

    Attributes
    ----------
    root : str
        The root link of the tree (a simulator fixes it; it need not be ``HandEmbodiment.base_link``, but it is
        one of ``HandEmbodiment.link_names``).
    links : tuple of str
        Every link, root first, each parent before its children.
    joints : mapping of str to TreeJoint
        child link -> the joint leading to it (every link but the root).
    collision_meshes : mapping of str to list
        link -> collision meshes (trimesh, in the link frame); links without geometry are absent.
    fingers : mapping of str to tuple of str
        finger name (:data:`~intermash_core.interfaces.embodiment.FINGER_NAMES`) -> its links, proximal to
        distal, the fingertip link last.
    mimic : mapping of str to tuple
        mimic joint -> ``(source joint, multiplier, offset)``.
    inertials : mapping of str to LinkInertial
        link -> its declared mass properties; links the description gives none (or a zero mass) are absent, and
        a simulator computes theirs from the collision geometry.
    """

    root: str
    links: tuple[str, ...]
    joints: Mapping[str, TreeJoint]
    collision_meshes: Mapping[str, list]
    fingers: Mapping[str, tuple[str, ...]]
    mimic: Mapping[str, tuple[str, float, float]] = dataclasses.field(default_factory=dict)
    inertials: Mapping[str, LinkInertial] = dataclasses.field(default_factory=dict)

    def parent_joint(self, link: str) -> TreeJoint | None:
        """The joint leading to ``link`` (``None`` for the root)."""
        return self.joints.get(link)

    def joint(self, name: str) -> TreeJoint:
        """The joint named ``name`` (a ``KeyError`` naming it when the tree has none)."""
        for j in self.joints.values():
            if j.name == name:
                return j
        raise KeyError(f"kinematic tree has no joint {name!r}")
