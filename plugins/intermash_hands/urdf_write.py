"""The one URDF writer: kinematic trees (and mesh-only link geometry) to URDF text.

Two callers: MJCF and mirrored descriptions carry an equivalent kinematics-only URDF
(:func:`to_urdf_text`), and ``scripts/author_builtin_hands.py`` writes the built-in hands
(:func:`write_urdf`, meshes used for both ``<visual>`` and ``<collision>``). Numbers are written with
``repr(float(v))``, so they read back bit-exactly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from .frames import matrix_to_rpy
from .robot_model import RobotDescription

__all__ = ["UrdfLinkSpec", "UrdfJointSpec", "urdf_text", "write_urdf", "to_urdf_text"]


@dataclasses.dataclass(frozen=True)
class UrdfLinkSpec:
    """A link as written: its name and mesh files (relative to the URDF), each a visual and a collision."""

    name: str
    meshes: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class UrdfJointSpec:
    """A joint as written: origin as ``xyz`` + ``rpy`` (URDF fixed-axis roll-pitch-yaw).

    ``axis`` is omitted when ``None`` (fixed joints); ``effort`` is written inside ``<limit>`` when set and
    non-zero; ``mimic`` is ``(source joint, multiplier, offset)``.
    """

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] | None = None
    limit: tuple[float, float] | None = None
    effort: float | None = None
    mimic: tuple[str, float, float] | None = None


def _num(v) -> str:
    return repr(float(v))


def _link_lines(link: UrdfLinkSpec) -> list[str]:
    if not link.meshes:
        return [f'  <link name="{link.name}">', "  </link>"]
    out = [f'  <link name="{link.name}">']
    for fn in link.meshes:
        for tag in ("visual", "collision"):
            out.append(f'    <{tag}><geometry><mesh filename="{fn}"/></geometry></{tag}>')
    out.append("  </link>")
    return out


def _joint_lines(j: UrdfJointSpec, velocity: float) -> list[str]:
    out = [
        f'  <joint name="{j.name}" type="{j.type}">',
        f'    <parent link="{j.parent}"/>',
        f'    <child link="{j.child}"/>',
        '    <origin xyz="{} {} {}" rpy="{} {} {}"/>'.format(*[_num(v) for v in (*j.xyz, *j.rpy)]),
    ]
    if j.axis is not None:
        out.append('    <axis xyz="{} {} {}"/>'.format(*[_num(v) for v in j.axis]))
    if j.limit is not None:
        lo, hi = j.limit
        eff = f' effort="{_num(j.effort)}"' if j.effort else ""
        out.append(f'    <limit lower="{_num(lo)}" upper="{_num(hi)}"{eff} velocity="{velocity:g}"/>')
    if j.mimic is not None:
        src, mult, off = j.mimic
        # a zero offset (the URDF default) is written as 0
        off_s = "0" if float(off) == 0.0 else _num(off)
        out.append(f'    <mimic joint="{src}" multiplier="{_num(mult)}" offset="{off_s}"/>')
    out.append("  </joint>")
    return out


def urdf_text(
    robot_name: str,
    links: Sequence[UrdfLinkSpec],
    joints: Sequence[UrdfJointSpec],
    header: str | None = None,
    velocity: float = 1.0,
) -> str:
    """URDF text of a robot (no trailing newline).

    Parameters
    ----------
    robot_name
        The ``<robot name>``.
    links, joints
        In the order they are written (pytorch-kinematics orders children by file order).
    header
        When given, an XML declaration and this comment open the document.
    velocity
        The ``velocity`` attribute of every ``<limit>`` (intermash does not use it).
    """
    out = ['<?xml version="1.0"?>', f"<!-- {header} -->"] if header is not None else []
    out.append(f'<robot name="{robot_name}">')
    for link in links:
        out.extend(_link_lines(link))
    for j in joints:
        out.extend(_joint_lines(j, velocity))
    out.append("</robot>")
    return "\n".join(out)


def write_urdf(
    path: Path,
    robot_name: str,
    links: Sequence[UrdfLinkSpec],
    joints: Sequence[UrdfJointSpec],
    header: str | None = None,
    velocity: float = 1.0,
) -> Path:
    """Write :func:`urdf_text` (plus a final newline) to ``path``; returns ``path``."""
    path.write_text(urdf_text(robot_name, links, joints, header, velocity) + "\n")
    return path


def to_urdf_text(desc: RobotDescription) -> str:
    """Kinematics-only URDF text of a description (links without geometry; what pytorch-kinematics needs)."""
    links = [UrdfLinkSpec(n) for n in desc.links]
    joints = []
    for j in desc.joints:
        joints.append(
            UrdfJointSpec(
                j.name,
                j.type,
                j.parent,
                j.child,
                xyz=tuple(float(v) for v in j.origin[:3, 3]),
                rpy=tuple(float(v) for v in matrix_to_rpy(j.origin[:3, :3])),
                axis=None if j.type == "fixed" else tuple(float(v) for v in j.axis),
                limit=(j.lower, j.upper) if j.lower is not None and j.upper is not None else None,
                effort=j.effort,
                mimic=j.mimic,
            )
        )
    return urdf_text(desc.name, links, joints)
