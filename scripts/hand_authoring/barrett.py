"""Barrett BH8-282 (4 mimic relations): published kinematics, our geometry."""

from __future__ import annotations

import trimesh

from .builder import Hand
from .shapes import capsule, cylinder, hull_of_spheres, rounded_box

BARRETT_LINK_ORDER = [
    "bh_base_link",
    "bh_finger_31_link",
    "bh_finger_32_link",
    "bh_finger_33_link",
    "bh_finger_11_link",
    "bh_finger_12_link",
    "bh_finger_13_link",
    "bh_finger_21_link",
    "bh_finger_22_link",
    "bh_finger_23_link",
]


def _barrett_proximal() -> trimesh.Trimesh:
    return capsule([-0.0700, 0.0010, 0.0], [0.0, 0.0010, 0.0], 0.0112)


def _barrett_distal() -> trimesh.Trimesh:
    return hull_of_spheres([[0, 0, 0], [-0.0330, 0.0080, 0], [-0.0385, 0.0300, 0]], [0.0095, 0.0100, 0.0090])


def _barrett_links(h: Hand) -> None:
    h.link("bh_base_link", cylinder(0.0445, 0.0, 0.0600, sections=48))
    h.link("bh_finger_31_link", rounded_box([-0.0612, -0.0120, 0.0], [-0.0352, 0.0120, 0.0430], 0.006))
    h.joint(
        "bh_j31_joint", "fixed", "bh_base_link", "bh_finger_31_link", (0, 0, 0.0252), (0, 0, -1.570796327)
    )
    for f in ("1", "2"):
        h.link(
            f"bh_finger_{f}1_link", rounded_box([-0.0650, -0.0123, -0.0050], [0.0123, 0.0123, 0.0489], 0.008)
        )
    for f in ("3", "1", "2"):
        h.link(f"bh_finger_{f}2_link", _barrett_proximal())
        h.link(f"bh_finger_{f}3_link", _barrett_distal())


def _barrett_joints(h: Hand) -> None:
    """Joint order follows the reference file: j32, j33, j11, j12, j13, j21, j22, j23."""
    h.joint(
        "bh_j32_joint",
        "revolute",
        "bh_finger_31_link",
        "bh_finger_32_link",
        (-0.05, 0, 0.0339),
        (1.5708, 0, 0),
        (0, 0, -1),
        (0, 2.44),
    )
    h.joint(
        "bh_j33_joint",
        "revolute",
        "bh_finger_32_link",
        "bh_finger_33_link",
        (-0.069936, 0.003, 0),
        (0, 0, 0),
        (0, 0, -1),
        (0, 0.84),
        mimic=("bh_j32_joint", 0.344262295082),
    )
    h.joint(
        "bh_j11_joint",
        "revolute",
        "bh_base_link",
        "bh_finger_11_link",
        (-0.025, 0, 0.0252),
        (0, 0, 1.5708),
        (0, 0, -1),
        (0, 3.1416),
    )
    h.joint(
        "bh_j12_joint",
        "revolute",
        "bh_finger_11_link",
        "bh_finger_12_link",
        (-0.05, 0, 0.0339),
        (1.5708, 0, 0),
        (0, 0, -1),
        (0, 2.44),
    )
    h.joint(
        "bh_j13_joint",
        "revolute",
        "bh_finger_12_link",
        "bh_finger_13_link",
        (-0.069936, 0.003, 0),
        (0, 0, 0),
        (0, 0, -1),
        (0, 0.84),
        mimic=("bh_j12_joint", 0.344262295082),
    )
    h.joint(
        "bh_j21_joint",
        "revolute",
        "bh_base_link",
        "bh_finger_21_link",
        (0.025, 0, 0.0252),
        (0, 0, 1.5708),
        (0, 0, 1),
        (0, 3.1416),
        mimic=("bh_j11_joint", 1.0),
    )
    h.joint(
        "bh_j22_joint",
        "revolute",
        "bh_finger_21_link",
        "bh_finger_22_link",
        (-0.05, 0, 0.0339),
        (1.5708, 0, 0),
        (0, 0, -1),
        (0, 2.44),
    )
    h.joint(
        "bh_j23_joint",
        "revolute",
        "bh_finger_22_link",
        "bh_finger_23_link",
        (-0.069936, 0.003, 0),
        (0, 0, 0),
        (0, 0, -1),
        (0, 0.84),
        mimic=("bh_j22_joint", 0.344262295082),
    )


def barrett() -> Hand:
    h = Hand("barrett", "bhand", default_effort=30.0)
    _barrett_links(h)
    _barrett_joints(h)
    h.links.sort(key=lambda lk: BARRETT_LINK_ORDER.index(lk[0]))
    return h


# ------------------------------------------------------------------------------------------------
# Human hand, MANO topology (right)
# ------------------------------------------------------------------------------------------------
#: hand length (wrist crease to middle fingertip), metres
