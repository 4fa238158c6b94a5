"""URDF parsing into the neutral :class:`~.robot_model.RobotDescription`, with errors naming file and element.

Also the mesh-reference lookup URDFs need (``package://``, ``file://``, relative paths).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from intermash_core.errors import HandAssetError

from .frames import make_pose, rpy_to_matrix
from .robot_model import Geometry, Joint, Link, RobotDescription, assemble_description, principal_inertial

__all__ = ["parse_urdf", "package_candidates", "resolve_mesh"]

#: joint types a URDF may declare; ``floating`` and ``planar`` are refused with their own message
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


# ---------------------------------------------------------------------------------------------------
# numbers and origins
# ---------------------------------------------------------------------------------------------------
def _floats(text: str | None, n: int, what: str, file: Path) -> tuple[float, ...]:
    if text is None:
        return (0.0,) * n
    parts = text.replace(",", " ").split()
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise HandAssetError(f"{file}: {what} = {text!r} is not a list of {n} numbers") from None
    if len(vals) != n:
        raise HandAssetError(f"{file}: {what} = {text!r} has {len(vals)} numbers, expected {n}")
    if not all(math.isfinite(v) for v in vals):
        raise HandAssetError(f"{file}: {what} = {text!r} contains a non-finite number")
    return vals


def _float_attr(el: ET.Element, attr: str, what: str, file: Path, default=None) -> float | None:
    v = el.get(attr)
    if v is None:
        return default
    try:
        f = float(v)
    except ValueError:
        raise HandAssetError(f"{file}: {what} attribute {attr}={v!r} is not a number") from None
    if not math.isfinite(f):
        raise HandAssetError(f"{file}: {what} attribute {attr}={v!r} is not finite")
    return f


def _origin(el: ET.Element | None, what: str, file: Path) -> np.ndarray:
    """(4, 4) transform of an ``<origin xyz rpy>`` element (identity when absent)."""
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{what} <origin xyz>", file)
    rpy = _floats(el.get("rpy"), 3, f"{what} <origin rpy>", file)
    return make_pose(xyz, rpy_to_matrix(rpy))


# ---------------------------------------------------------------------------------------------------
# mesh references
# ---------------------------------------------------------------------------------------------------
def package_candidates(filename: str, model_path: Path) -> list[Path]:
    """Where a mesh reference may live: ``package://pkg/rest``, ``file://``, absolute or relative paths.

    ``package://pkg/rest`` is looked up in the ancestors of the model file: a folder named ``pkg``, or a folder
    whose ``package.xml`` declares ``<name>pkg</name>``; then ``rest`` relative to the model's ancestors
    (packages are often flattened when hands are copied around).
    """
    base = model_path.parent
    if filename.startswith("file://"):
        return [Path(filename[len("file://") :])]
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        pkg, _, sub = rest.partition("/")
        cands: list[Path] = []
        for anc in [base, *base.parents]:
            if anc.name == pkg:
                cands.append(anc / sub)
            pxml = anc / "package.xml"
            if pxml.is_file():
                try:
                    name = ET.parse(pxml).getroot().findtext("name")
                except ET.ParseError:
                    name = None
                if name and name.strip() == pkg:
                    cands.append(anc / sub)
            if (anc / pkg).is_dir():
                cands.append(anc / pkg / sub)
        for anc in [base, *list(base.parents)[:3]]:
            cands.append(anc / sub)
        return cands
    p = Path(filename)
    return [p] if p.is_absolute() else [base / p]


def resolve_mesh(filename: str, model_path: Path) -> Path | None:
    """The first existing file among :func:`package_candidates` (``None`` if none exists)."""
    for c in package_candidates(filename, model_path):
        if c.is_file():
            return c
    return None


# ---------------------------------------------------------------------------------------------------
# elements
# ---------------------------------------------------------------------------------------------------
def _geometry(el: ET.Element, what: str, file: Path, problems: list[str]) -> Geometry | None:
    """One ``<visual>`` / ``<collision>``; an element without ``<geometry>`` is noted in ``problems``."""
    origin = _origin(el.find("origin"), what, file)
    g = el.find("geometry")
    if g is None or len(g) == 0:
        problems.append(f"{what} has no <geometry>")
        return None
    shape = g[0]
    tag = shape.tag
    if tag == "box":
        size = _floats(shape.get("size"), 3, f"{what} <box size>", file)
        return Geometry("box", origin, size=size)
    if tag == "cylinder":
        r = _float_attr(shape, "radius", f"{what} <cylinder>", file)
        ln = _float_attr(shape, "length", f"{what} <cylinder>", file)
        if r is None or ln is None:
            raise HandAssetError(f"{file}: {what} <cylinder> needs radius and length")
        return Geometry("cylinder", origin, radius=r, length=ln)
    if tag == "capsule":
        r = _float_attr(shape, "radius", f"{what} <capsule>", file)
        ln = _float_attr(shape, "length", f"{what} <capsule>", file)
        if r is None or ln is None:
            raise HandAssetError(f"{file}: {what} <capsule> needs radius and length")
        return Geometry("capsule", origin, radius=r, length=ln)
    if tag == "sphere":
        r = _float_attr(shape, "radius", f"{what} <sphere>", file)
        if r is None:
            raise HandAssetError(f"{file}: {what} <sphere> needs a radius")
        return Geometry("sphere", origin, radius=r)
    if tag == "mesh":
        return _mesh_geometry(shape, origin, what, file)
    raise HandAssetError(f"{file}: {what} has unsupported geometry <{tag}>")


def _mesh_geometry(shape: ET.Element, origin: np.ndarray, what: str, file: Path) -> Geometry:
    fn = shape.get("filename")
    if not fn:
        raise HandAssetError(f"{file}: {what} <mesh> has no filename")
    scale = (
        _floats(shape.get("scale"), 3, f"{what} <mesh scale>", file)
        if shape.get("scale")
        else (1.0, 1.0, 1.0)
    )
    path = resolve_mesh(fn, file)
    if path is None:
        raise HandAssetError(
            f"{file}: {what} references mesh {fn!r}, which was not found (looked in: "
            f"{', '.join(str(c) for c in package_candidates(fn, file)[:4])}). Fix the path or copy the mesh there."
        )
    return Geometry("mesh", origin, path=path, scale=scale, source=fn)


def _inertial(el: ET.Element, name: str, path: Path, notes: list[str]):
    """The ``<inertial>`` of link ``name`` as a :class:`LinkInertial`; ``None`` where it has none or a zero mass, and
    (with a note) where its tensor is not positive semi-definite: a simulator then uses the collision geometry."""
    ie = el.find("inertial")
    if ie is None:
        return None
    what = f"link {name!r} <inertial>"
    m_el = ie.find("mass")
    mass = 0.0 if m_el is None else _float_attr(m_el, "value", f"{what} <mass>", path, 0.0)
    if mass < 0:
        raise HandAssetError(f"{path}: {what} <mass value={mass}> is negative; give a mass >= 0 in kg")
    if mass == 0:
        return None
    i_el = ie.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    v = {k: 0.0 if i_el is None else _float_attr(i_el, k, f"{what} <inertia>", path, 0.0) for k in keys}
    tensor = np.array(
        [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
    )
    if np.linalg.eigvalsh(tensor).min() < -1e-9 * max(1e-15, float(np.abs(tensor).max())):
        notes.append(
            f"link {name!r}: <inertial> tensor is not positive semi-definite; simulators compute this "
            f"link's mass properties from its collision geometry instead"
        )
        return None
    # a zero tensor is a point mass (fingertip frames often declare one): kept as declared
    return principal_inertial(mass, _origin(ie.find("origin"), what, path), tensor)


def _parse_links(path: Path, root_el: ET.Element, notes: list[str]) -> dict[str, Link]:
    links: dict[str, Link] = {}
    for el in root_el.findall("link"):
        name = el.get("name")
        if not name:
            raise HandAssetError(f"{path}: a <link> has no name attribute")
        if name in links:
            raise HandAssetError(f"{path}: link {name!r} is defined twice")
        link = Link(name)
        for kind, store in (("visual", link.visuals), ("collision", link.collisions)):
            for i, g in enumerate(el.findall(kind)):
                probs: list[str] = []
                geom = _geometry(g, f"link {name!r} <{kind}> #{i}", path, probs)
                notes.extend(probs)
                if geom is not None:
                    store.append(geom)
        link.inertial = _inertial(el, name, path, notes)
        links[name] = link
    if not links:
        raise HandAssetError(f"{path}: the <robot> has no <link> elements")
    return links


def _joint_type(path: Path, el: ET.Element, name: str) -> str:
    jtype = el.get("type", "")
    if jtype not in _JOINT_TYPES:
        raise HandAssetError(f"{path}: joint {name!r} has unknown type {jtype!r}")
    if jtype in ("floating", "planar"):
        raise HandAssetError(
            f"{path}: joint {name!r} has type {jtype!r}, which hands do not support; use fixed/revolute"
        )
    return jtype


def _joint_links(path: Path, el: ET.Element, name: str, links: dict[str, Link]) -> tuple[str, str]:
    pe, ce = el.find("parent"), el.find("child")
    parent = pe.get("link") if pe is not None else None
    child = ce.get("link") if ce is not None else None
    if not parent or not child:
        raise HandAssetError(f"{path}: joint {name!r} needs <parent link=...> and <child link=...>")
    for role, ln in (("parent", parent), ("child", child)):
        if ln not in links:
            raise HandAssetError(f"{path}: joint {name!r} names {role} link {ln!r}, which is not defined")
    return parent, child


def _joint_axis(path: Path, el: ET.Element, name: str, jtype: str) -> np.ndarray:
    """(3,) joint axis, normalised for movable joints (default ``1 0 0``)."""
    axis_el = el.find("axis")
    axis = np.array(
        _floats(axis_el.get("xyz") if axis_el is not None else "1 0 0", 3, f"joint {name!r} <axis xyz>", path)
    )
    if jtype != "fixed":
        n = np.linalg.norm(axis)
        if n < 1e-9:
            raise HandAssetError(f"{path}: joint {name!r} has a zero <axis>")
        axis = axis / n
    return axis


def _joint_limits(path: Path, el: ET.Element, name: str):
    """``(lower, upper, effort)`` of ``<limit>`` (all ``None`` without one; missing bounds read as 0)."""
    lower = upper = effort = None
    lim = el.find("limit")
    if lim is not None:
        lower = _float_attr(lim, "lower", f"joint {name!r} <limit>", path, 0.0)
        upper = _float_attr(lim, "upper", f"joint {name!r} <limit>", path, 0.0)
        effort = _float_attr(lim, "effort", f"joint {name!r} <limit>", path, None)
    return lower, upper, effort


def _joint_mimic(path: Path, el: ET.Element, name: str) -> tuple[str, float, float] | None:
    me = el.find("mimic")
    if me is None:
        return None
    src = me.get("joint")
    if not src:
        raise HandAssetError(f"{path}: joint {name!r} <mimic> has no joint attribute")
    mult = _float_attr(me, "multiplier", f"joint {name!r} <mimic>", path, 1.0)
    off = _float_attr(me, "offset", f"joint {name!r} <mimic>", path, 0.0)
    return (src, float(mult), float(off))


def _parse_joints(path: Path, root_el: ET.Element, links: dict[str, Link]) -> list[Joint]:
    joints: list[Joint] = []
    names = set()
    for el in root_el.findall("joint"):
        name = el.get("name")
        if not name:
            raise HandAssetError(f"{path}: a <joint> has no name attribute")
        if name in names:
            raise HandAssetError(f"{path}: joint {name!r} is defined twice")
        names.add(name)
        jtype = _joint_type(path, el, name)
        parent, child = _joint_links(path, el, name, links)
        axis = _joint_axis(path, el, name, jtype)
        lower, upper, effort = _joint_limits(path, el, name)
        mimic = _joint_mimic(path, el, name)
        joints.append(
            Joint(
                name,
                jtype,
                parent,
                child,
                _origin(el.find("origin"), f"joint {name!r}", path),
                axis,
                lower,
                upper,
                mimic,
                effort if effort and effort > 0 else None,
            )
        )
    return joints


def parse_urdf(path: Path, text: str, root_el: ET.Element) -> RobotDescription:
    """The description of a URDF whose text is ``text`` and parsed root element ``root_el``.

    Raises
    ------
    HandAssetError
        Naming ``path`` and the element, for any malformed or unsupported content.
    """
    if root_el.tag != "robot":
        raise HandAssetError(f"{path}: the top element is <{root_el.tag}>, expected <robot> (URDF)")
    notes: list[str] = []
    links = _parse_links(path, root_el, notes)
    joints = _parse_joints(path, root_el, links)
    return assemble_description(path, "urdf", root_el.get("name", path.stem), links, joints, text, notes)
