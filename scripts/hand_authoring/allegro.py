"""Allegro Hand v4 (right): published kinematics, our geometry."""

from __future__ import annotations

import trimesh

from .builder import Hand
from .shapes import capsule, rounded_box

ALLEGRO_FINGERS = [
    (0, (0, 0.0435, -0.001542), (-0.08726646255, 0, 0)),
    (4, (0, 0, 0.0007), (0, 0, 0)),
    (8, (0, -0.0435, -0.001542), (0.08726646255, 0, 0)),
]


def _allegro_tip() -> trimesh.Trimesh:
    return capsule([0, 0, -0.0160], [0, 0, -0.0118], 0.0118)


def _allegro_palm(h: Hand) -> None:
    h.link(
        "base_link",
        rounded_box([-0.0295, -0.0560, -0.046], [0.0113, 0.0560, 0.0015], 0.006),
        rounded_box([-0.0295, -0.0520, -0.095], [0.0113, 0.0300, -0.040], 0.006),
    )
    h.link("palm")
    h.link("wrist")
    h.joint("palm_joint", "fixed", "base_link", "palm", xyz=(0, 0, -0.065))
    h.joint("wrist_joint", "fixed", "palm", "wrist", xyz=(0, 0, -0.03))


def _allegro_finger(h: Hand, base: int, xyz, rpy) -> None:
    n = [f"{base + k}.0" for k in range(4)]
    h.link(f"link_{n[0]}", rounded_box([-0.0098, -0.0134, 0.0], [0.0098, 0.0134, 0.0200], 0.004))
    h.link(f"link_{n[1]}", rounded_box([-0.0098, -0.0134, -0.004], [0.0098, 0.0134, 0.0580], 0.007))
    h.link(f"link_{n[2]}", rounded_box([-0.0098, -0.0134, -0.003], [0.0098, 0.0134, 0.0420], 0.007))
    h.link(f"link_{n[3]}", rounded_box([-0.0098, -0.0134, -0.003], [0.0098, 0.0134, 0.0160], 0.006))
    h.link(f"link_{n[3]}_tip", _allegro_tip())
    h.joint(f"joint_{n[0]}", "revolute", "base_link", f"link_{n[0]}", xyz, rpy, (0, 0, 1), (-0.47, 0.47))
    h.joint(
        f"joint_{n[1]}",
        "revolute",
        f"link_{n[0]}",
        f"link_{n[1]}",
        (0, 0, 0.0164),
        (0, 0, 0),
        (0, 1, 0),
        (-0.196, 1.61),
    )
    h.joint(
        f"joint_{n[2]}",
        "revolute",
        f"link_{n[1]}",
        f"link_{n[2]}",
        (0, 0, 0.054),
        (0, 0, 0),
        (0, 1, 0),
        (-0.174, 1.709),
    )
    h.joint(
        f"joint_{n[3]}",
        "revolute",
        f"link_{n[2]}",
        f"link_{n[3]}",
        (0, 0, 0.0384),
        (0, 0, 0),
        (0, 1, 0),
        (-0.227, 1.618),
    )
    h.joint(f"joint_{n[3]}_tip", "fixed", f"link_{n[3]}", f"link_{n[3]}_tip", (0, 0, 0.0387))


def _allegro_thumb(h: Hand) -> None:
    h.link("link_12.0", rounded_box([-0.0392, -0.0080, -0.0080], [0.0055, 0.0260, 0.0415], 0.008))
    h.link("link_13.0", rounded_box([-0.0098, -0.0134, 0.0], [0.0098, 0.0134, 0.0218], 0.005))
    h.link("link_14.0", rounded_box([-0.0098, -0.0134, -0.004], [0.0098, 0.0134, 0.0540], 0.007))
    h.link("link_15.0", rounded_box([-0.0098, -0.0134, -0.004], [0.0098, 0.0134, 0.0313], 0.007))
    h.link("link_15.0_tip", _allegro_tip())
    h.joint(
        "joint_12.0",
        "revolute",
        "base_link",
        "link_12.0",
        (-0.0182, 0.019333, -0.045987),
        (0, -1.65806278845, -1.5707963259),
        (-1, 0, 0),
        (0.263, 1.396),
    )
    h.joint(
        "joint_13.0",
        "revolute",
        "link_12.0",
        "link_13.0",
        (-0.027, 0.005, 0.0399),
        (0, 0, 0),
        (0, 0, 1),
        (-0.105, 1.163),
    )
    h.joint(
        "joint_14.0",
        "revolute",
        "link_13.0",
        "link_14.0",
        (0, 0, 0.0177),
        (0, 0, 0),
        (0, 1, 0),
        (-0.189, 1.644),
    )
    h.joint(
        "joint_15.0",
        "revolute",
        "link_14.0",
        "link_15.0",
        (0, 0, 0.0514),
        (0, 0, 0),
        (0, 1, 0),
        (-0.162, 1.719),
    )
    h.joint("joint_15.0_tip", "fixed", "link_15.0", "link_15.0_tip", (0, 0, 0.0543))


def allegro() -> Hand:
    h = Hand("allegro", "allegro_hand_right")
    _allegro_palm(h)
    for base, xyz, rpy in ALLEGRO_FINGERS:
        _allegro_finger(h, base, xyz, rpy)
    _allegro_thumb(h)
    return h


# ------------------------------------------------------------------------------------------------
# Shadow Hand E3M5 (right)
# ------------------------------------------------------------------------------------------------
