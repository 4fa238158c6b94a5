"""A MANO-topology human right hand sized from hand anthropometry (Buchholz et al. 1992)."""

from __future__ import annotations

from .builder import Hand
from .shapes import capsule, hull_of_spheres

HL = 0.185
#: phalanx lengths as fractions of hand length (Buchholz et al. 1992): proximal, middle, distal
PHALANX = {
    "index": (0.245, 0.143, 0.097),
    "middle": (0.266, 0.170, 0.108),
    "ring": (0.244, 0.165, 0.107),
    "pinky": (0.204, 0.117, 0.093),
    "thumb": (0.251, 0.196, 0.158),
}
#: MCP joint positions in the wrist frame (x toward the thumb, y out of the back of the hand, z along the
#: middle finger); the palm faces -y. Thumb: CMC position.
MCP = {
    "index": (0.0255, 0.0, 0.0880),
    "middle": (0.0045, 0.0, 0.0905),
    "ring": (-0.0150, 0.0, 0.0850),
    "pinky": (-0.0320, 0.0, 0.0770),
    "thumb": (0.0210, -0.0110, 0.0240),
}
#: finger radii (proximal, middle, distal), metres
RADIUS = {
    "index": (0.0095, 0.0085, 0.0078),
    "middle": (0.0098, 0.0088, 0.0080),
    "ring": (0.0092, 0.0083, 0.0076),
    "pinky": (0.0082, 0.0075, 0.0070),
    "thumb": (0.0125, 0.0105, 0.0092),
}
#: small splay of each finger's rest direction about the palm normal (rad, + toward the thumb)
SPLAY = {"index": 0.10, "middle": 0.0, "ring": -0.08, "pinky": -0.18}
#: finger joint limits (rad): spread, MCP, PIP and DIP flexion
HUMAN_LIMITS = {"abd": (-0.35, 0.35), "mcp": (-0.30, 1.57), "pip": (0.0, 1.75), "dip": (0.0, 1.40)}


def _human_palm(h: Hand) -> None:
    """The palm: a smooth slab through the MCP row and the wrist."""
    palm_c = [MCP[f] for f in ("index", "middle", "ring", "pinky")]
    centres = [[c[0], 0.0, c[2] - 0.008] for c in palm_c] + [
        [0.026, 0, 0.012],
        [-0.028, 0, 0.012],
        [0.0, 0, 0.002],
    ]
    radii = [0.0105, 0.011, 0.0105, 0.0095, 0.013, 0.013, 0.013]
    h.link("wrist", hull_of_spheres(centres, radii, n=160))


def _human_finger(h: Hand, f: str) -> None:
    L = [HL * s for s in PHALANX[f]]
    R = RADIUS[f]
    limits = HUMAN_LIMITS
    h.link(f"{f}1_abd")
    h.link(f"{f}1", capsule([0, 0, 0], [0, 0, L[0]], R[0]))
    h.link(f"{f}2", capsule([0, 0, 0], [0, 0, L[1]], R[1]))
    h.link(f"{f}3", capsule([0, 0, 0], [0, 0, L[2] - R[2]], R[2]))
    h.link(f"{f}_tip")
    h.joint(f"{f}1_abd", "revolute", "wrist", f"{f}1_abd", MCP[f], (0, SPLAY[f], 0), (0, 1, 0), limits["abd"])
    h.joint(f"{f}1_flex", "revolute", f"{f}1_abd", f"{f}1", (0, 0, 0), (0, 0, 0), (1, 0, 0), limits["mcp"])
    h.joint(f"{f}2", "revolute", f"{f}1", f"{f}2", (0, 0, L[0]), (0, 0, 0), (1, 0, 0), limits["pip"])
    h.joint(f"{f}3", "revolute", f"{f}2", f"{f}3", (0, 0, L[1]), (0, 0, 0), (1, 0, 0), limits["dip"])
    h.joint(f"{f}_tip", "fixed", f"{f}3", f"{f}_tip", (0, 0, L[2]))


def _human_thumb(h: Hand) -> None:
    """CMC with two axes, MCP and IP flexion; the metacarpal points 45 deg toward the thumb side and is turned
    60 deg about its own axis so its flexion closes across the palm."""
    L = [HL * s for s in PHALANX["thumb"]]
    R = RADIUS["thumb"]
    h.link("thumb1_abd")
    h.link("thumb1", capsule([0, 0, 0], [0, 0, L[0]], R[0]))
    h.link("thumb2", capsule([0, 0, 0], [0, 0, L[1]], R[1]))
    h.link("thumb3", capsule([0, 0, 0], [0, 0, L[2] - R[2]], R[2]))
    h.link("thumb_tip")
    h.joint(
        "thumb1_abd",
        "revolute",
        "wrist",
        "thumb1_abd",
        MCP["thumb"],
        (0.0, 0.80, 0.0),
        (0, 1, 0),
        (-0.35, 0.60),
    )
    h.joint(
        "thumb1_flex", "revolute", "thumb1_abd", "thumb1", (0, 0, 0), (0, 0, -1.05), (1, 0, 0), (-0.30, 1.00)
    )
    h.joint("thumb2", "revolute", "thumb1", "thumb2", (0, 0, L[0]), (0, 0, 0), (1, 0, 0), (-0.20, 1.00))
    h.joint("thumb3", "revolute", "thumb2", "thumb3", (0, 0, L[1]), (0, 0, 0), (1, 0, 0), (-0.30, 1.40))
    h.joint("thumb_tip", "fixed", "thumb3", "thumb_tip", (0, 0, L[2]))


def human() -> Hand:
    h = Hand("human", "human_hand_right", default_effort=2.0)
    _human_palm(h)
    for f in ("index", "middle", "pinky", "ring"):  # MANO joint order: index, middle, pinky, ring, thumb
        _human_finger(h, f)
    _human_thumb(h)
    return h


# ------------------------------------------------------------------------------------------------
# writing hands/
# ------------------------------------------------------------------------------------------------
