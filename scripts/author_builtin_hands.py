#!/usr/bin/env python
"""Author the built-in hands in ``hands/``: our own URDFs with simple convex geometry.

Kinematics (joint names, order, origins, axes, limits, mimic relations) are the published facts of the
standard models, so public datasets apply unchanged:

* ``allegro``  - Allegro Hand v4 right, as in dex-urdf ``allegro_hand_right.urdf`` (16 joints).
* ``shadow``   - Shadow Dexterous Hand E3M5 right, as in dex-urdf ``shadow_hand_right.urdf`` (24 joints;
  root ``world`` with the 90 deg yaw of that file).
* ``barrett``  - Barrett BH8-282, as in GenDexGrasp / D(R,O) ``model.urdf`` (8 joints, 4 mimic relations).
* ``human``    - a MANO-topology human right hand (wrist + 15 joints, 21 keypoints) sized from the hand
  anthropometry of Buchholz, Armstrong & Goldstein (1992, segment lengths as fractions of hand length) for a
  hand length of 18.5 cm.

Geometry is ours: every link is one or a few convex meshes (capsules, rounded boxes, convex hulls of
spheres) generated here and written as OBJ files, used for both ``<visual>`` and ``<collision>`` (convex
parts are exact for physics). ``allegro_left`` is the mirror image of ``allegro`` (data only: ``mirror: y``).

Run ``python scripts/author_builtin_hands.py`` (with intermash installed) to regenerate; the URDFs are written
by the hands plugin's URDF writer and the manifests are derived with the same code ``intermash hand add``
uses. ``--out FOLDER`` writes somewhere else (``tests/hands/test_authoring.py`` checks that the result is
byte-identical to ``hands/``).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from intermash_hands.derive import fill_manifest
from intermash_hands.description import RobotDescription, load_description
from intermash_hands.manifest import HandManifest, save_manifest
from intermash_hands.urdf_write import UrdfJointSpec, UrdfLinkSpec, write_urdf

ROOT = Path(__file__).resolve().parents[1]
HANDS = ROOT / "hands"


# ------------------------------------------------------------------------------------------------
# convex shape primitives
# ------------------------------------------------------------------------------------------------
def _sphere_pts(c, r, n=96):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    d = np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)
    return np.asarray(c, dtype=float) + r * d


def hull_of_spheres(centres, radii, n=96) -> trimesh.Trimesh:
    """Convex hull of spheres (a capsule for two equal spheres; a rounded slab for four or more)."""
    if np.isscalar(radii):
        radii = [radii] * len(centres)
    pts = np.concatenate([_sphere_pts(c, r, n) for c, r in zip(centres, radii)])
    return trimesh.convex.convex_hull(pts)


def capsule(a, b, r) -> trimesh.Trimesh:
    return hull_of_spheres([a, b], r)


def rounded_box(lo, hi, r) -> trimesh.Trimesh:
    """Box [lo, hi] with edges rounded by radius r (the box's outer bounds stay [lo, hi])."""
    lo, hi = np.asarray(lo, float) + r, np.asarray(hi, float) - r
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    return hull_of_spheres(corners, r, n=48)


def cylinder(r, z0, z1, sections=40) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=z1 - z0, sections=sections)
    m.apply_translation([0, 0, (z0 + z1) / 2])
    return m


# ------------------------------------------------------------------------------------------------
# a hand being authored: links with meshes, joints as written
# ------------------------------------------------------------------------------------------------
class Hand:
    """Links (name, convex meshes) and joints of one hand, in file order; :meth:`write` makes the folder."""

    def __init__(self, name, robot_name, default_effort=10.0, effort=None):
        self.name, self.robot_name = name, robot_name
        #: joint torque limits (N m), the published values of the reference models
        self.default_effort, self.effort = default_effort, dict(effort or {})
        self.links: list[tuple[str, list[trimesh.Trimesh]]] = []
        self.joints: list[UrdfJointSpec] = []

    def link(self, name, *meshes):
        self.links.append((name, list(meshes)))

    def joint(
        self, name, jtype, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limit=None, mimic=None
    ):
        """``limit``: (lower, upper); ``mimic``: (source joint, multiplier), offset 0."""
        effort = float(self.effort.get(name, self.default_effort)) if limit is not None else None
        self.joints.append(
            UrdfJointSpec(
                name,
                jtype,
                parent,
                child,
                xyz=xyz,
                rpy=rpy,
                axis=axis,
                limit=limit,
                effort=effort,
                mimic=(mimic[0], float(mimic[1]), 0.0) if mimic is not None else None,
            )
        )

    def _export_meshes(self, folder: Path) -> list[UrdfLinkSpec]:
        """Write each link's meshes as ``meshes/<link>[_k].obj``; returns the links as written."""
        specs = []
        for lname, meshes in self.links:
            files = []
            for k, m in enumerate(meshes):
                fn = f"meshes/{lname}{'' if len(meshes) == 1 else f'_{k}'}.obj"
                m.export(folder / fn)
                files.append(fn)
            specs.append(UrdfLinkSpec(lname, tuple(files)))
        return specs

    def write(self, folder: Path, header: str) -> Path:
        """Replace ``folder`` with the hand's meshes and ``<name>.urdf``; returns the URDF path."""
        if folder.exists():
            shutil.rmtree(folder)
        (folder / "meshes").mkdir(parents=True)
        links = self._export_meshes(folder)
        return write_urdf(
            folder / f"{self.name}.urdf", self.robot_name, links, self.joints, header, velocity=3
        )


# ------------------------------------------------------------------------------------------------
# Allegro (right)
# ------------------------------------------------------------------------------------------------
#: the three non-thumb fingers: first joint index, base position and rotation on the palm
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
SOURCES = {
    "allegro": "Allegro Hand v4 (right): kinematics of dex-urdf allegro_hand_right.urdf; intermash geometry",
    "shadow": "Shadow Dexterous Hand E3M5 (right): kinematics of dex-urdf shadow_hand_right.urdf; intermash geometry",
    "barrett": "Barrett BH8-282: kinematics of the GenDexGrasp/D(R,O) model.urdf (4 mimic relations); intermash geometry",
    "human": "Human right hand, MANO topology (wrist + 15 joints, 21 keypoints); anthropometric sizes, intermash geometry",
}
#: explicit manifest fields (everything else is derived exactly as `intermash hand add` derives it)
EXPLICIT = {
    "human": {
        "fingers_map": {
            "thumb": "thumb",
            "index": "index",
            "middle": "middle",
            "ring": "ring",
            "little": "pinky",
        }
    },
}
BUILDERS: tuple[Callable[[], Hand], ...] = (allegro, shadow, barrett, human)
ALLEGRO_LEFT_MANIFEST = (
    "# intermash hand manifest (see docs/adding-a-hand.md)\n"
    "# A left Allegro is the mirror image of the right one: data, not code. Everything else is derived.\n"
    "schema_version: 1\nname: allegro_left\n"
    "description: 'Allegro Hand v4 (left): mirror image of the built-in right hand across y = 0'\n"
    "model: ../allegro/allegro.urdf\nformat: urdf\nmirror: y\n"
)


def author_hand(hand: Hand, hands_dir: Path) -> tuple[Path, RobotDescription, HandManifest]:
    """Write one hand's meshes and URDF into ``hands_dir/<name>`` and derive its manifest there."""
    folder = hands_dir / hand.name
    urdf = hand.write(folder, SOURCES[hand.name] + ". Generated by scripts/author_builtin_hands.py")
    desc = load_description(urdf)
    m = HandManifest(
        name=hand.name, model=urdf.name, folder=folder, format="urdf", description=SOURCES[hand.name]
    )
    fill_manifest(m, desc)
    save_manifest(m, folder)
    return folder, desc, m


def write_allegro_left(hands_dir: Path) -> Path:
    """``allegro_left``: a manifest only (the mirror of ``allegro``)."""
    left = hands_dir / "allegro_left"
    left.mkdir(exist_ok=True)
    (left / "hand.yaml").write_text(ALLEGRO_LEFT_MANIFEST)
    return left


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument(
        "--out", type=Path, default=HANDS, help="folder to write the hands into (default: hands/)"
    )
    hands_dir = ap.parse_args(argv).out
    for build in BUILDERS:
        folder, desc, m = author_hand(build(), hands_dir)
        print(
            f"wrote {folder}: {len(desc.links)} links, {len(m.joint_names)} joints, fingers {list(m.fingers)}"
        )
    write_allegro_left(hands_dir)
    print(f"wrote {hands_dir / 'allegro_left'} (mirror of allegro)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
