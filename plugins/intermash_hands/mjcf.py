"""MJCF (MuJoCo) hands: cleaning old-format files in memory and reading the compiled model.

The file on disk is never edited. MuJoCo compiles the cleaned text; the kinematic tree below the chosen
root body becomes the neutral :class:`~.robot_model.RobotDescription`, and its ``model_text`` is an equivalent
kinematics-only URDF (pytorch-kinematics' MJCF reader predates MuJoCo 4).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from intermash_core.errors import HandAssetError, MissingDependencyError
from intermash_core.interfaces.kinematics import LinkInertial

from .frames import make_pose, quat_wxyz_to_matrix
from .robot_model import Geometry, Joint, Link, RobotDescription, assemble_description
from .urdf_write import to_urdf_text
from .xml_source import element_lines, parse_xml, source_line_map

__all__ = ["MJCF_DROPPED", "mjcf_actuator_efforts", "clean_mjcf", "parse_mjcf"]

#: MJCF elements dropped at load time: old MuJoCo 2.x options MuJoCo 3/4 reject, and elements that do not
#: affect kinematics or geometry (actuators, tendons, sensors, contact pairs, keyframes).
MJCF_DROPPED = ("option", "size", "tendon", "actuator", "sensor", "contact", "equality", "keyframe")


# ---------------------------------------------------------------------------------------------------
# text level: efforts and cleaning
# ---------------------------------------------------------------------------------------------------
def mjcf_actuator_efforts(text: str, path: Path) -> dict[str, float]:
    """joint -> force limit from the MJCF actuators (``forcerange``; the larger magnitude of its ends)."""
    root = parse_xml(text, path)
    out: dict[str, float] = {}
    act = root.find("actuator")
    if act is None:
        return out
    for a in act:
        j, fr = a.get("joint"), a.get("forcerange")
        if j and fr:
            try:
                lo, hi = (float(x) for x in fr.split())
            except ValueError:
                raise HandAssetError(
                    f"{path}: actuator for joint {j!r} has forcerange={fr!r}; expected two numbers"
                ) from None
            out[j] = max(abs(lo), abs(hi))
    return out


def _drop_unused_elements(root: ET.Element, notes: list[str]) -> None:
    for tag in MJCF_DROPPED:
        for el in root.findall(tag):
            root.remove(el)
            notes.append(
                f"dropped <{tag}> (not used for kinematics/geometry; MuJoCo 4 rejects old-format options)"
            )


def _mesh_file_candidates(path: Path, meshdir: str, f: str) -> list[Path]:
    """Where an ``<asset><mesh file>`` may be: under ``meshdir`` relative to the file or its parents."""
    cands = []
    for base in [path.parent, *path.parents][:4]:
        cands.append(base / meshdir / f)
    cands.append(path.parent / Path(meshdir).name / f)
    cands.append(path.parent / f)
    return cands


def _inline_assets(
    asset_el: ET.Element, path: Path, meshdir: str, referenced: set, notes: list[str]
) -> dict[str, bytes]:
    """Drop textures, read the referenced meshes into memory and point their ``file`` at the asset keys."""
    assets: dict[str, bytes] = {}
    for tex in list(asset_el.findall("texture")) + list(asset_el.findall("hfield")):
        if tex.get("file"):
            asset_el.remove(tex)
    for mat in asset_el.findall("material"):
        mat.attrib.pop("texture", None)
    for m in list(asset_el.findall("mesh")):
        f = m.get("file")
        if not f:
            continue
        name = m.get("name") or Path(f).stem
        cands = _mesh_file_candidates(path, meshdir, f)
        found = next((c for c in cands if c.is_file()), None)
        if found is None:
            if name not in referenced:
                asset_el.remove(m)
                notes.append(f"dropped unused mesh asset {name!r} ({f} not found)")
                continue
            raise HandAssetError(
                f"{path}: <mesh name={name!r} file={f!r}> not found (meshdir={meshdir!r}; looked in "
                f"{', '.join(str(c) for c in cands[:3])})"
            )
        if name not in referenced:
            asset_el.remove(m)  # unused mesh: skip loading it
            continue
        key = f"mesh_{len(assets)}_{Path(f).name}"
        assets[key] = found.read_bytes()
        m.set("file", key)
    return assets


def clean_mjcf(text: str, path: Path) -> tuple[str, dict[str, bytes], list[str], dict[int, int]]:
    """Return MJCF text MuJoCo 4 accepts, its mesh assets, notes on what was changed, and a map from each line
    of the cleaned text to the line of the user's file it came from (so errors cite the user's file).

    The file on disk is never edited. ``meshdir`` is resolved relative to the file, its parent folders, or
    the folder holding the mesh files; meshes are passed to MuJoCo as in-memory assets.
    """
    root = parse_xml(text, path)
    source_lines = {id(el): line for el, line in zip(root.iter(), element_lines(text))}
    if root.tag != "mujoco":
        raise HandAssetError(f"{path}: the top element is <{root.tag}>, expected <mujoco> (MJCF)")
    notes: list[str] = []
    _drop_unused_elements(root, notes)
    if root.find(".//include") is not None:
        raise HandAssetError(f"{path}: <include> is not supported; inline the included file")
    comp = root.find("compiler")
    meshdir = comp.get("meshdir", "") if comp is not None else ""
    referenced_meshes = {g.get("mesh") for g in root.iter("geom") if g.get("mesh")}
    assets: dict[str, bytes] = {}
    asset_el = root.find("asset")
    if asset_el is not None:
        assets = _inline_assets(asset_el, path, meshdir, referenced_meshes, notes)
    if comp is not None:
        comp.attrib.pop("meshdir", None)
        comp.attrib.pop("texturedir", None)
    ET.indent(root)  # one element per line: MuJoCo's "line N" then names one element
    cleaned = ET.tostring(root, encoding="unicode")
    return cleaned, assets, notes, source_line_map(root, source_lines, cleaned)


def _cite_user_lines(message: str, line_map: dict[int, int], path: Path) -> str:
    """MuJoCo's message with each "line N" of the cleaned copy replaced by the user's file and line."""
    return re.sub(
        r"\bline (\d+)",
        lambda m: f"line {line_map[int(m[1])]} of {path.name}" if int(m[1]) in line_map else m[0],
        message,
    )


# ---------------------------------------------------------------------------------------------------
# compiled model -> description
# ---------------------------------------------------------------------------------------------------
def _import_mujoco(path: Path):
    try:
        import mujoco  # optional dependency: only MJCF hands need it
    except ImportError:
        raise MissingDependencyError(
            f"{path}: MJCF hands need MuJoCo: pip install 'intermash[mjcf]' (or mujoco)"
        ) from None
    return mujoco


def _body_name(m, i: int) -> str:
    return m.body(i).name or f"body{i}"


def _root_body_id(m, root_body: str | None, path: Path) -> int:
    """The given root body, or the single child of the world body."""
    if root_body is None:
        kids = [i for i in range(1, m.nbody) if m.body_parentid[i] == 0]
        if len(kids) != 1:
            raise HandAssetError(
                f"{path}: the world body has {len(kids)} children ({', '.join(_body_name(m, i) for i in kids[:5])}); "
                f"set 'mjcf_root_body' in the manifest"
            )
        return kids[0]
    ids = [i for i in range(m.nbody) if _body_name(m, i) == root_body]
    if not ids:
        raise HandAssetError(f"{path}: MJCF root body {root_body!r} not found")
    return ids[0]


def _subtree(m, root_id: int) -> set[int]:
    """Body ids of ``root_id`` and everything below it."""
    sub = {root_id}
    for i in range(m.nbody):
        p = i
        while p not in (0, root_id) and p not in sub:
            p = m.body_parentid[p]
        if p in sub and i not in sub:
            # walk again to add the whole path
            q = i
            while q not in sub:
                sub.add(q)
                q = m.body_parentid[q]
    return sub


def _geom(m, g: int, gtype) -> Geometry | None:
    """One compiled geom in its body frame (``None`` for unsupported types)."""
    T = make_pose(m.geom_pos[g], quat_wxyz_to_matrix(m.geom_quat[g]))
    t, s = int(m.geom_type[g]), m.geom_size[g]
    if t == int(gtype.mjGEOM_BOX):
        return Geometry("box", T, size=tuple(2 * float(v) for v in s))
    if t == int(gtype.mjGEOM_SPHERE):
        return Geometry("sphere", T, radius=float(s[0]))
    if t == int(gtype.mjGEOM_CAPSULE):
        return Geometry("capsule", T, radius=float(s[0]), length=2 * float(s[1]))
    if t == int(gtype.mjGEOM_CYLINDER):
        return Geometry("cylinder", T, radius=float(s[0]), length=2 * float(s[1]))
    if t == int(gtype.mjGEOM_ELLIPSOID):
        return Geometry("ellipsoid", T, size=tuple(float(v) for v in s))
    if t == int(gtype.mjGEOM_MESH):
        mid = m.geom_dataid[g]
        va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        return Geometry(
            "mesh",
            T,
            vertices=np.array(m.mesh_vert[va : va + vn], dtype=np.float64),
            faces=np.array(m.mesh_face[fa : fa + fn], dtype=np.int64),
            source=m.mesh(mid).name,
        )
    return None


def _body_link(m, i: int, gtype, notes: list[str]) -> Link:
    """The link of body ``i`` with its geoms, split into visual-only and colliding ones."""
    name = _body_name(m, i)
    link = Link(name)
    for g in range(m.ngeom):
        if m.geom_bodyid[g] != i:
            continue
        geom = _geom(m, g, gtype)
        if geom is None:
            notes.append(f"body {name!r}: geom type {int(m.geom_type[g])} ignored")
            continue
        # MuJoCo convention: contype/conaffinity 0 and group 1-2 are visual-only; everything else collides
        visual_only = m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_group[g] in (1, 2)
        (link.visuals if visual_only else link.collisions).append(geom)
    # mass properties as MuJoCo compiled them (the body's <inertial>, or inferred from its geoms)
    if float(m.body_mass[i]) > 0:
        frame = make_pose(m.body_ipos[i], quat_wxyz_to_matrix(m.body_iquat[i]))
        link.inertial = LinkInertial(
            float(m.body_mass[i]), frame, np.array(m.body_inertia[i], dtype=np.float64)
        )
    return link


def _body_joint(m, i: int, mujoco, efforts: dict[str, float], path: Path) -> Joint:
    """The joint from body ``i``'s parent to it: fixed when the body has no joint, else its hinge/slide."""
    name = _body_name(m, i)
    parent = _body_name(m, m.body_parentid[i])
    body_T = make_pose(m.body_pos[i], quat_wxyz_to_matrix(m.body_quat[i]))
    nj = m.body_jntnum[i]
    if nj > 1:
        raise HandAssetError(f"{path}: body {name!r} has {nj} joints; give each joint its own body")
    if nj == 0:
        return Joint(f"{name}_fixed", "fixed", parent, name, body_T, np.array([1.0, 0, 0]))
    jid = m.body_jntadr[i]
    jt = int(m.jnt_type[jid])
    HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    jname = m.joint(jid).name or f"{name}_joint"
    if jt not in (HINGE, SLIDE):
        raise HandAssetError(
            f"{path}: joint {jname!r} is a ball/free joint; hands support hinge and slide joints"
        )
    if np.linalg.norm(m.jnt_pos[jid]) > 1e-9:
        raise HandAssetError(
            f"{path}: joint {jname!r} has pos != 0 inside its body; move the body origin to the joint"
        )
    lo, hi = (float(m.jnt_range[jid][0]), float(m.jnt_range[jid][1])) if m.jnt_limited[jid] else (None, None)
    return Joint(
        jname,
        "revolute" if jt == HINGE else "prismatic",
        parent,
        name,
        body_T,
        np.array(m.jnt_axis[jid], dtype=np.float64),
        lo,
        hi,
        effort=efforts.get(jname),
    )


def parse_mjcf(path: Path, text: str, root_body: str | None) -> RobotDescription:
    """The description of an MJCF file below ``root_body`` (default: the world body's single child).

    Raises
    ------
    MissingDependencyError
        Without MuJoCo.
    HandAssetError
        Naming ``path`` and the body/joint, when MuJoCo rejects the cleaned model or the tree is not a hand.
    """
    mujoco = _import_mujoco(path)
    efforts = mjcf_actuator_efforts(text, path)
    cleaned, assets, notes, line_map = clean_mjcf(text, path)
    try:
        m = mujoco.MjModel.from_xml_string(cleaned, assets=assets)
    except Exception as exc:
        msg = _cite_user_lines(str(exc).strip(), line_map, path)
        raise HandAssetError(f"{path}: MuJoCo rejects the model: {msg}") from None
    root_id = _root_body_id(m, root_body, path)
    links: dict[str, Link] = {}
    joints: list[Joint] = []
    for i in sorted(_subtree(m, root_id)):
        link = _body_link(m, i, mujoco.mjtGeom, notes)
        links[link.name] = link
        if i != root_id:
            joints.append(_body_joint(m, i, mujoco, efforts, path))
    tendons = re.findall(r"<fixed\s+name=\"([^\"]+)\"", text)
    if tendons:
        notes.append(
            f"fixed tendons {', '.join(tendons)} couple joints in MuJoCo; they are ignored (independent joints), "
            f"as pytorch-kinematics and Isaac do"
        )
    desc = assemble_description(
        path, "mjcf", m.body(root_id).name or path.stem, links, joints, cleaned, notes, assets
    )
    desc.notes.insert(0, f"MJCF root body {desc.root!r}")
    desc.model_text = to_urdf_text(desc)
    return desc
