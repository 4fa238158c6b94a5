"""Shadow Dexterous Hand E3M5 (right): published kinematics, our geometry."""

from __future__ import annotations

from .builder import Hand
from .shapes import capsule, cylinder, hull_of_spheres, rounded_box

SHADOW_EFFORTS = {"WRJ2": 10.0, "WRJ1": 30.0, "THJ5": 5.0, "THJ4": 3.0, "THJ3": 2.0, "THJ2": 2.0, "THJ1": 1.0}
#: finger joint limits: J3 (MCP flexion), J2/J1 (PIP/DIP), J4 (spread)
SHADOW_J3 = (-0.261799387799, 1.57079632679)
SHADOW_J12 = (0.0, 1.57079632679)
SHADOW_J4 = (-0.349065850399, 0.349065850399)


def _shadow_forearm_and_wrist(h: Hand) -> None:
    h.link("world")
    h.link(
        "forearm",
        cylinder(0.045, 0.0, 0.135),
        rounded_box([-0.035, -0.045, 0.13], [0.035, 0.025, 0.200], 0.01),
    )
    h.link("wrist", rounded_box([-0.0307, -0.0154, -0.0134], [0.0359, 0.0154, 0.0450], 0.010))
    h.link(
        "palm",
        rounded_box([-0.0422, -0.0120, 0.0050], [0.0421, 0.0110, 0.0950], 0.008),
        rounded_box([-0.0300, -0.0180, -0.0150], [0.0300, 0.0120, 0.0200], 0.010),
    )
    h.link("ee_link")
    h.link("imu")
    h.joint("world_joint", "fixed", "world", "forearm", rpy=(0, 0, 1.57079))
    h.joint(
        "WRJ2",
        "revolute",
        "forearm",
        "wrist",
        (0, -0.01, 0.21301),
        (0, 0, 0),
        (0, 1, 0),
        (-0.523598775598, 0.174532925199),
    )
    h.joint("ee_fixed_joint", "fixed", "palm", "ee_link", rpy=(0, 0, -1.57079))
    h.joint(
        "WRJ1",
        "revolute",
        "wrist",
        "palm",
        (0, 0, 0.034),
        (0, 0, 0),
        (1, 0, 0),
        (-0.698131700798, 0.488692190558),
    )
    h.joint("palm_to_imu", "fixed", "palm", "imu", (0.01785, 0.00765, 0.049125), (-1.5707963, 3.141592, 0.0))


def _shadow_finger(h: Hand, prefix: str, parent: str, xyz, j4_axis) -> None:
    P = prefix.upper()
    h.link(f"{prefix}knuckle", hull_of_spheres([[0, 0, 0]], 0.009))
    h.link(f"{prefix}proximal", capsule([0, 0, 0.0], [0, 0, 0.0440], 0.0095))
    h.link(f"{prefix}middle", capsule([0, 0, 0.0], [0, 0, 0.0240], 0.0090))
    h.link(f"{prefix}distal", capsule([0, 0, 0.0085], [0, 0, 0.0240], 0.0085))
    h.link(f"{prefix}tip")
    h.joint(f"{P}J4", "revolute", parent, f"{prefix}knuckle", xyz, (0, 0, 0), j4_axis, SHADOW_J4)
    h.joint(
        f"{P}J3",
        "revolute",
        f"{prefix}knuckle",
        f"{prefix}proximal",
        (0, 0, 0),
        (0, 0, 0),
        (1, 0, 0),
        SHADOW_J3,
    )
    h.joint(
        f"{P}J2",
        "revolute",
        f"{prefix}proximal",
        f"{prefix}middle",
        (0, 0, 0.045),
        (0, 0, 0),
        (1, 0, 0),
        SHADOW_J12,
    )
    h.joint(
        f"{P}J1",
        "revolute",
        f"{prefix}middle",
        f"{prefix}distal",
        (0, 0, 0.025),
        (0, 0, 0),
        (1, 0, 0),
        SHADOW_J12,
    )
    h.joint(f"{P}tip", "fixed", f"{prefix}distal", f"{prefix}tip", (0, 0, 0.026))


def _shadow_little_finger(h: Hand) -> None:
    """The little finger hangs off its metacarpal (LFJ5), written link by link in the reference's order."""
    h.link("lfmetacarpal", capsule([0.006, 0, 0.004], [0.050, 0, 0.035], 0.0105))
    h.joint(
        "LFJ5",
        "revolute",
        "palm",
        "lfmetacarpal",
        (-0.033, 0, 0.02071),
        (0, -0.9599, 0),
        (1, 0, 0),
        (0.0, 0.785398163397),
    )
    P = "LF"
    h.link("lfknuckle", hull_of_spheres([[0, 0, 0]], 0.009))
    h.link("lfproximal", capsule([0, 0, 0.0], [0, 0, 0.0440], 0.0095))
    h.link("lfmiddle", capsule([0, 0, 0.0], [0, 0, 0.0240], 0.0090))
    h.link("lfdistal", capsule([0, 0, 0.0085], [0, 0, 0.0240], 0.0085))
    h.link("lftip")
    h.joint(
        f"{P}J4",
        "revolute",
        "lfmetacarpal",
        "lfknuckle",
        (0.05397275, 0, 0.03779463),
        (0, 0.9599, 0),
        (0, 1, 0),
        SHADOW_J4,
    )
    h.joint(f"{P}J3", "revolute", "lfknuckle", "lfproximal", (0, 0, 0), (0, 0, 0), (1, 0, 0), SHADOW_J3)
    h.joint(f"{P}J2", "revolute", "lfproximal", "lfmiddle", (0, 0, 0.045), (0, 0, 0), (1, 0, 0), SHADOW_J12)
    h.joint(f"{P}J1", "revolute", "lfmiddle", "lfdistal", (0, 0, 0.025), (0, 0, 0), (1, 0, 0), SHADOW_J12)
    h.joint("LFtip", "fixed", "lfdistal", "lftip", (0, 0, 0.026))


def _shadow_thumb(h: Hand) -> None:
    h.link("thbase", hull_of_spheres([[0, 0, 0]], 0.011))
    h.link("thproximal", capsule([0, 0, 0.0], [0, 0, 0.0370], 0.0120))
    h.link("thhub", hull_of_spheres([[0, 0, 0]], 0.010))
    h.link("thmiddle", capsule([0, 0, 0.0], [0, 0, 0.0300], 0.0105))
    h.link("thdistal", capsule([0, 0, 0.0095], [0, 0, 0.0255], 0.0095))
    h.link("thtip")
    h.joint(
        "THJ5",
        "revolute",
        "palm",
        "thbase",
        (0.034, -0.00858, 0.029),
        (-0.785398163397, 0, -1.57079632679),
        (0, 0, -1),
        (-1.0471975512, 1.0471975512),
    )
    h.joint("THJ4", "revolute", "thbase", "thproximal", (0, 0, 0), (0, 0, 0), (0, 1, 0), (0.0, 1.2217304764))
    h.joint(
        "THJ3",
        "revolute",
        "thproximal",
        "thhub",
        (0, 0, 0.038),
        (0, 0, 0),
        (0, 1, 0),
        (-0.209439510239, 0.209439510239),
    )
    h.joint(
        "THJ2",
        "revolute",
        "thhub",
        "thmiddle",
        (0, 0, 0),
        (0, 0, 0),
        (1, 0, 0),
        (-0.698131700798, 0.698131700798),
    )
    h.joint(
        "THJ1",
        "revolute",
        "thmiddle",
        "thdistal",
        (0, 0, 0.032),
        (0, 0, 0),
        (1, 0, 0),
        (-0.261799387799, 1.57079632679),
    )
    h.joint("THtip", "fixed", "thdistal", "thtip", (0, 0, 0.0275))


def shadow() -> Hand:
    h = Hand("shadow", "shadow_hand_right", default_effort=2.0, effort=SHADOW_EFFORTS)
    _shadow_forearm_and_wrist(h)
    _shadow_finger(h, "ff", "palm", (0.033, 0, 0.095), (0, -1, 0))
    _shadow_finger(h, "mf", "palm", (0.011, 0, 0.099), (0, -1, 0))
    _shadow_finger(h, "rf", "palm", (-0.011, 0, 0.095), (0, 1, 0))
    _shadow_little_finger(h)
    _shadow_thumb(h)
    return h


# ------------------------------------------------------------------------------------------------
# Barrett BH8-282
# ------------------------------------------------------------------------------------------------
#: file order of links: the base first for readability
