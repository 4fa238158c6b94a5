"""Loading a robot description (URDF or MJCF) into one neutral structure, with precise errors.

Nothing here knows a hand by name. Parsing is strict: a problem raises
:class:`~intermash_core.errors.HandAssetError` naming the file and the element; :func:`.checks.inspect`
collects the same problems (and softer warnings) into a report instead, for ``intermash hand check``.

The work is split by concern: :mod:`.robot_model` (the neutral dataclasses and tree checks), :mod:`.urdf`
and :mod:`.mjcf` (the readers), :mod:`.mirror` (left/right variants), :mod:`.urdf_write` (the URDF writer)
and :mod:`.frames` (transform maths). This module chooses the reader and re-exports the names callers use.
"""

from __future__ import annotations

from pathlib import Path

from .frames import rpy_to_matrix
from .mirror import mirror_description
from .mjcf import parse_mjcf
from .robot_model import Geometry, Joint, Link, RobotDescription
from .urdf import parse_urdf
from .xml_source import parse_xml, read_description_text

__all__ = [
    "Geometry",
    "Link",
    "Joint",
    "RobotDescription",
    "load_description",
    "rpy_to_matrix",
    "mirror_description",
]


def load_description(
    path: str | Path, format: str | None = None, mjcf_root_body: str | None = None
) -> RobotDescription:
    """Parse a URDF or MJCF file.

    Parameters
    ----------
    path
        The ``.urdf`` or MJCF (``.xml`` / ``.mjcf``) file.
    format
        ``"urdf"`` or ``"mjcf"``; default: from the suffix, and a ``<mujoco>`` top element is always MJCF.
    mjcf_root_body
        MJCF only: the body to use as the hand root (default: the world body's single child).

    Raises
    ------
    HandAssetError
        Naming the file and element on any problem.
    """
    path = Path(path)
    text = read_description_text(path)
    fmt = format or ("mjcf" if path.suffix.lower() in (".xml", ".mjcf") else "urdf")
    if fmt == "mjcf":
        return parse_mjcf(path, text, mjcf_root_body)
    root = parse_xml(text, path)
    if root.tag == "mujoco":
        return parse_mjcf(path, text, mjcf_root_body)
    return parse_urdf(path, text, root)
