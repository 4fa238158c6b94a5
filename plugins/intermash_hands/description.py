"""Robot descriptions (URDF, MJCF) parsed into one neutral structure, with precise errors.

Nothing here knows a hand by name. Parsing is strict: a problem raises
:class:`~intermash_core.errors.HandAssetError` naming the file and the element; :func:`inspect` collects the
same problems (and softer warnings) into a report instead, for ``intermash hand check``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from intermash_core.errors import HandAssetError

__all__ = [
    "Geometry",
    "Link",
    "Joint",
    "RobotDescription",
    "Report",
    "load_description",
    "inspect",
    "rpy_to_matrix",
    "mirror_description",
]


@dataclasses.dataclass
class Geometry:
    """One visual or collision element of a link, in the link frame.

    ``kind`` is ``box`` (``size`` = full extents), ``cylinder`` (``radius``, ``length``, along z), ``sphere``
    (``radius``), ``capsule`` (``radius``, ``length`` of the straight part, along z), ``ellipsoid`` (``size``
    = semi-axes), or ``mesh`` (``path`` and ``scale``, or inline ``vertices``/``faces``).
    """

    kind: str
    origin: np.ndarray  # (4, 4)
    size: tuple[float, ...] = ()
    radius: float = 0.0
    length: float = 0.0
    path: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    source: str = ""  # e.g. 'package://foo/bar.stl' as written in the file


@dataclasses.dataclass
class Link:
    name: str
    visuals: list[Geometry] = dataclasses.field(default_factory=list)
    collisions: list[Geometry] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Joint:
    name: str
    type: str  # revolute, continuous, prismatic, fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link -> joint frame
    axis: np.ndarray  # (3,) in the joint frame
    lower: float | None = None
    upper: float | None = None
    mimic: tuple[str, float, float] | None = None  # (source joint, multiplier, offset)
    effort: float | None = None  # force/torque limit (URDF <limit effort>, MJCF actuator forcerange)

    @property
    def movable(self) -> bool:
        return self.type in ("revolute", "continuous", "prismatic")


@dataclasses.dataclass
class RobotDescription:
    """A parsed robot: links, joints (file order), root, plus the text pytorch-kinematics builds from."""

    path: Path
    format: str  # "urdf" or "mjcf"
    name: str
    links: dict[str, Link]
    joints: list[Joint]
    root: str
    model_text: str  # URDF text pytorch-kinematics builds from (for MJCF: an equivalent kinematics-only URDF)
    mjcf_assets: dict[str, bytes] = dataclasses.field(default_factory=dict)
    notes: list[str] = dataclasses.field(default_factory=list)

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints:
            if j.child == link:
                return j
        return None

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints if j.parent == link]

    def movable_joints(self) -> list[Joint]:
        return [j for j in self.joints if j.movable]

    def dfs_joint_order(self) -> list[str]:
        """Movable joints in depth-first order from the root, children in file order (pytorch-kinematics)."""
        out: list[str] = []

        def rec(link: str) -> None:
            for j in self.children(link):
                if j.movable:
                    out.append(j.name)
                rec(j.child)

        rec(self.root)
        return out

    def dfs_links(self) -> list[str]:
        out = [self.root]

        def rec(link: str) -> None:
            for j in self.children(link):
                out.append(j.child)
                rec(j.child)

        rec(self.root)
        return out

    def chain_to(self, link: str) -> list[Joint]:
        """Joints from the root down to ``link`` (root first)."""
        chain = []
        cur = link
        while True:
            j = self.parent_joint(cur)
            if j is None:
                return chain[::-1]
            chain.append(j)
            cur = j.parent


@dataclasses.dataclass
class Report:
    """Problems and facts found while inspecting a description (``intermash hand check``)."""

    path: str
    errors: list[str] = dataclasses.field(default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)
    info: list[str] = dataclasses.field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def to_json(self) -> dict:
        return dataclasses.asdict(self) | {"ok": self.ok}


# ---------------------------------------------------------------------------------------------------
# small maths
# ---------------------------------------------------------------------------------------------------
def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw -> (3, 3) rotation ``Rz(y) Ry(p) Rx(r)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    sp = -R[2, 0]
    sp = max(-1.0, min(1.0, sp))
    p = math.asin(sp)
    if abs(math.cos(p)) > 1e-9:
        r = math.atan2(R[2, 1], R[2, 2])
        y = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock
        r = math.atan2(-R[1, 2], R[1, 1])
        y = 0.0
    return r, p, y


def _quat_wxyz_to_matrix(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(xyz=(0, 0, 0), R=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(xyz, dtype=np.float64)
    if R is not None:
        T[:3, :3] = R
    return T


# ---------------------------------------------------------------------------------------------------
# URDF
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
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{what} <origin xyz>", file)
    rpy = _floats(el.get("rpy"), 3, f"{what} <origin rpy>", file)
    return _pose(xyz, rpy_to_matrix(rpy))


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


def _resolve_mesh(filename: str, model_path: Path) -> Path | None:
    for c in package_candidates(filename, model_path):
        if c.is_file():
            return c
    return None


def _geometry(el: ET.Element, what: str, file: Path, problems: list[str]) -> Geometry | None:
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
        fn = shape.get("filename")
        if not fn:
            raise HandAssetError(f"{file}: {what} <mesh> has no filename")
        scale = (
            _floats(shape.get("scale"), 3, f"{what} <mesh scale>", file)
            if shape.get("scale")
            else (1.0, 1.0, 1.0)
        )
        path = _resolve_mesh(fn, file)
        if path is None:
            raise HandAssetError(
                f"{file}: {what} references mesh {fn!r}, which was not found (looked in: "
                f"{', '.join(str(c) for c in package_candidates(fn, file)[:4])}). Fix the path or copy the mesh there."
            )
        return Geometry("mesh", origin, path=path, scale=scale, source=fn)
    raise HandAssetError(f"{file}: {what} has unsupported geometry <{tag}>")


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise HandAssetError(f"hand description {str(path)!r} does not exist")
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.strip():
        raise HandAssetError(f"{path}: the file is empty; expected a URDF <robot> or MJCF <mujoco> document")
    return text


def _parse_xml(text: str, path: Path) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise HandAssetError(f"{path}: not well-formed XML ({exc})") from None


def _load_urdf(path: Path, text: str, root_el: ET.Element) -> RobotDescription:
    if root_el.tag != "robot":
        raise HandAssetError(f"{path}: the top element is <{root_el.tag}>, expected <robot> (URDF)")
    links: dict[str, Link] = {}
    notes: list[str] = []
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
        links[name] = link
    if not links:
        raise HandAssetError(f"{path}: the <robot> has no <link> elements")
    joints: list[Joint] = []
    names = set()
    for el in root_el.findall("joint"):
        name = el.get("name")
        if not name:
            raise HandAssetError(f"{path}: a <joint> has no name attribute")
        if name in names:
            raise HandAssetError(f"{path}: joint {name!r} is defined twice")
        names.add(name)
        jtype = el.get("type", "")
        if jtype not in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
            raise HandAssetError(f"{path}: joint {name!r} has unknown type {jtype!r}")
        if jtype in ("floating", "planar"):
            raise HandAssetError(
                f"{path}: joint {name!r} has type {jtype!r}, which hands do not support; use fixed/revolute"
            )
        pe, ce = el.find("parent"), el.find("child")
        parent = pe.get("link") if pe is not None else None
        child = ce.get("link") if ce is not None else None
        if not parent or not child:
            raise HandAssetError(f"{path}: joint {name!r} needs <parent link=...> and <child link=...>")
        for role, ln in (("parent", parent), ("child", child)):
            if ln not in links:
                raise HandAssetError(f"{path}: joint {name!r} names {role} link {ln!r}, which is not defined")
        axis_el = el.find("axis")
        axis = np.array(
            _floats(
                axis_el.get("xyz") if axis_el is not None else "1 0 0", 3, f"joint {name!r} <axis xyz>", path
            )
        )
        if jtype != "fixed":
            n = np.linalg.norm(axis)
            if n < 1e-9:
                raise HandAssetError(f"{path}: joint {name!r} has a zero <axis>")
            axis = axis / n
        lower = upper = effort = None
        lim = el.find("limit")
        if lim is not None:
            lower = _float_attr(lim, "lower", f"joint {name!r} <limit>", path, 0.0)
            upper = _float_attr(lim, "upper", f"joint {name!r} <limit>", path, 0.0)
            effort = _float_attr(lim, "effort", f"joint {name!r} <limit>", path, None)
        mimic = None
        me = el.find("mimic")
        if me is not None:
            src = me.get("joint")
            if not src:
                raise HandAssetError(f"{path}: joint {name!r} <mimic> has no joint attribute")
            mult = _float_attr(me, "multiplier", f"joint {name!r} <mimic>", path, 1.0)
            off = _float_attr(me, "offset", f"joint {name!r} <mimic>", path, 0.0)
            mimic = (src, float(mult), float(off))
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
    desc = _finish(path, "urdf", root_el.get("name", path.stem), links, joints, text, notes)
    return desc


def _finish(path, fmt, name, links, joints, text, notes, assets=None) -> RobotDescription:
    parent_of: dict[str, str] = {}
    for j in joints:
        if j.child in parent_of:
            raise HandAssetError(
                f"{path}: link {j.child!r} has two parents ({parent_of[j.child]!r} and joint {j.name!r}); a hand is a tree"
            )
        parent_of[j.child] = j.name
    roots = [n for n in links if n not in parent_of]
    parent_link = {j.child: j.parent for j in joints}

    def cycle_from(start: str) -> list[str]:
        seen, cur = [], start
        while cur in parent_link and cur not in seen:
            seen.append(cur)
            cur = parent_link[cur]
        return seen[seen.index(cur) :] if cur in seen else []

    def cycle_error(start: str) -> HandAssetError:
        cyc = cycle_from(start)
        names = [parent_of[ln] for ln in cyc]
        return HandAssetError(
            f"{path}: the joints {names} form a cycle through links {cyc} (starting at link {cyc[0]!r}); a hand is a tree"
        )

    if not roots:
        raise cycle_error(next(iter(links)))
    # every link must be reachable from one root; otherwise there is a cycle or a disconnected part
    by_parent: dict[str, list[Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    reach: set[str] = set()
    stack = [roots[0]]
    while stack:
        cur = stack.pop()
        if cur in reach:
            raise cycle_error(cur)
        reach.add(cur)
        stack.extend(j.child for j in by_parent.get(cur, []))
    if len(roots) > 1:
        raise HandAssetError(
            f"{path}: the description has {len(roots)} root links ({', '.join(roots[:6])}); connect them with "
            f"fixed joints so there is exactly one root"
        )
    unreached = set(links) - reach
    if unreached:
        raise cycle_error(sorted(unreached)[0])
    jn = {j.name for j in joints}
    for j in joints:
        if j.mimic is not None and j.mimic[0] not in jn:
            raise HandAssetError(
                f"{path}: joint {j.name!r} mimics {j.mimic[0]!r}, which is not a joint of this model"
            )
    return RobotDescription(path, fmt, name, links, joints, roots[0], text, assets or {}, notes)


# ---------------------------------------------------------------------------------------------------
# MJCF
# ---------------------------------------------------------------------------------------------------
#: MJCF elements dropped at load time: old MuJoCo 2.x options MuJoCo 3/4 reject, and elements that do not
#: affect kinematics or geometry (actuators, tendons, sensors, contact pairs, keyframes).
MJCF_DROPPED = ("option", "size", "tendon", "actuator", "sensor", "contact", "equality", "keyframe")


def mjcf_actuator_efforts(text: str, path: Path) -> dict[str, float]:
    """joint -> force limit from the MJCF actuators (``forcerange``; the larger magnitude of its ends)."""
    root = _parse_xml(text, path)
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


def clean_mjcf(text: str, path: Path) -> tuple[str, dict[str, bytes], list[str]]:
    """Return MJCF text MuJoCo 4 accepts, its mesh assets, and notes on what was changed.

    The file on disk is never edited. ``meshdir`` is resolved relative to the file, its parent folders, or
    the folder holding the mesh files; meshes are passed to MuJoCo as in-memory assets.
    """
    root = _parse_xml(text, path)
    if root.tag != "mujoco":
        raise HandAssetError(f"{path}: the top element is <{root.tag}>, expected <mujoco> (MJCF)")
    notes: list[str] = []
    for tag in MJCF_DROPPED:
        for el in root.findall(tag):
            root.remove(el)
            notes.append(
                f"dropped <{tag}> (not used for kinematics/geometry; MuJoCo 4 rejects old-format options)"
            )
    if root.find(".//include") is not None:
        raise HandAssetError(f"{path}: <include> is not supported; inline the included file")
    comp = root.find("compiler")
    meshdir = comp.get("meshdir", "") if comp is not None else ""
    referenced_meshes = {g.get("mesh") for g in root.iter("geom") if g.get("mesh")}
    assets: dict[str, bytes] = {}
    asset_el = root.find("asset")
    if asset_el is not None:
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
            cands = []
            for base in [path.parent, *path.parents][:4]:
                cands.append(base / meshdir / f)
            cands.append(path.parent / Path(meshdir).name / f)
            cands.append(path.parent / f)
            found = next((c for c in cands if c.is_file()), None)
            if found is None:
                if name not in referenced_meshes:
                    asset_el.remove(m)
                    notes.append(f"dropped unused mesh asset {name!r} ({f} not found)")
                    continue
                raise HandAssetError(
                    f"{path}: <mesh name={name!r} file={f!r}> not found (meshdir={meshdir!r}; looked in "
                    f"{', '.join(str(c) for c in cands[:3])})"
                )
            if name not in referenced_meshes:
                asset_el.remove(m)  # unused mesh: skip loading it
                continue
            key = f"mesh_{len(assets)}_{Path(f).name}"
            assets[key] = found.read_bytes()
            m.set("file", key)
    if comp is not None:
        comp.attrib.pop("meshdir", None)
        comp.attrib.pop("texturedir", None)
    cleaned = ET.tostring(root, encoding="unicode")
    return cleaned, assets, notes


def _load_mjcf(path: Path, text: str, root_body: str | None) -> RobotDescription:
    try:
        import mujoco
    except ImportError:
        from intermash_core.errors import MissingDependencyError

        raise MissingDependencyError(
            f"{path}: MJCF hands need MuJoCo: pip install 'intermash[mjcf]' (or mujoco)"
        ) from None
    efforts = mjcf_actuator_efforts(text, path)
    cleaned, assets, notes = clean_mjcf(text, path)
    try:
        m = mujoco.MjModel.from_xml_string(cleaned, assets=assets)
    except Exception as exc:
        raise HandAssetError(f"{path}: MuJoCo rejects the model after cleaning: {exc}") from None

    # pick the root body: the given one, or the single child of the world body
    def bname(i):
        return m.body(i).name or f"body{i}"

    if root_body is None:
        kids = [i for i in range(1, m.nbody) if m.body_parentid[i] == 0]
        if len(kids) != 1:
            raise HandAssetError(
                f"{path}: the world body has {len(kids)} children ({', '.join(bname(i) for i in kids[:5])}); "
                f"set 'mjcf_root_body' in the manifest"
            )
        root_id = kids[0]
    else:
        ids = [i for i in range(m.nbody) if bname(i) == root_body]
        if not ids:
            raise HandAssetError(f"{path}: MJCF root body {root_body!r} not found")
        root_id = ids[0]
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
    links: dict[str, Link] = {}
    joints: list[Joint] = []
    gtype = mujoco.mjtGeom
    for i in sorted(sub):
        name = bname(i)
        link = Link(name)
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != i:
                continue
            T = _pose(m.geom_pos[g], _quat_wxyz_to_matrix(m.geom_quat[g]))
            t, s = int(m.geom_type[g]), m.geom_size[g]
            if t == int(gtype.mjGEOM_BOX):
                geom = Geometry("box", T, size=tuple(2 * float(v) for v in s))
            elif t == int(gtype.mjGEOM_SPHERE):
                geom = Geometry("sphere", T, radius=float(s[0]))
            elif t == int(gtype.mjGEOM_CAPSULE):
                geom = Geometry("capsule", T, radius=float(s[0]), length=2 * float(s[1]))
            elif t == int(gtype.mjGEOM_CYLINDER):
                geom = Geometry("cylinder", T, radius=float(s[0]), length=2 * float(s[1]))
            elif t == int(gtype.mjGEOM_ELLIPSOID):
                geom = Geometry("ellipsoid", T, size=tuple(float(v) for v in s))
            elif t == int(gtype.mjGEOM_MESH):
                mid = m.geom_dataid[g]
                va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
                fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
                geom = Geometry(
                    "mesh",
                    T,
                    vertices=np.array(m.mesh_vert[va : va + vn], dtype=np.float64),
                    faces=np.array(m.mesh_face[fa : fa + fn], dtype=np.int64),
                    source=m.mesh(mid).name,
                )
            else:
                notes.append(f"body {name!r}: geom type {int(t)} ignored")
                continue
            # MuJoCo convention: contype/conaffinity 0 and group 1-2 are visual-only; everything else collides
            visual_only = m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_group[g] in (1, 2)
            (link.visuals if visual_only else link.collisions).append(geom)
        links[name] = link
        if i == root_id:
            continue
        parent = bname(m.body_parentid[i])
        body_T = _pose(m.body_pos[i], _quat_wxyz_to_matrix(m.body_quat[i]))
        nj = m.body_jntnum[i]
        if nj > 1:
            raise HandAssetError(f"{path}: body {name!r} has {nj} joints; give each joint its own body")
        if nj == 0:
            joints.append(Joint(f"{name}_fixed", "fixed", parent, name, body_T, np.array([1.0, 0, 0])))
            continue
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
        lo, hi = (
            (float(m.jnt_range[jid][0]), float(m.jnt_range[jid][1])) if m.jnt_limited[jid] else (None, None)
        )
        joints.append(
            Joint(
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
        )
    tendons = re.findall(r"<fixed\s+name=\"([^\"]+)\"", text)
    if tendons:
        notes.append(
            f"fixed tendons {', '.join(tendons)} couple joints in MuJoCo; they are ignored (independent joints), "
            f"as pytorch-kinematics and Isaac do"
        )
    desc = _finish(path, "mjcf", m.body(root_id).name or path.stem, links, joints, cleaned, notes, assets)
    desc.notes.insert(0, f"MJCF root body {desc.root!r}")
    # pytorch-kinematics builds from an equivalent kinematics-only URDF (its MJCF reader predates MuJoCo 4)
    desc.model_text = to_urdf_text(desc)
    return desc


def load_description(
    path: str | Path, format: str | None = None, mjcf_root_body: str | None = None
) -> RobotDescription:
    """Parse a URDF or MJCF file. Raises :class:`HandAssetError` naming the file and element on any problem."""
    path = Path(path)
    text = _read_text(path)
    fmt = format or ("mjcf" if path.suffix.lower() in (".xml", ".mjcf") else "urdf")
    if fmt == "mjcf":
        return _load_mjcf(path, text, mjcf_root_body)
    root = _parse_xml(text, path)
    if root.tag == "mujoco":
        return _load_mjcf(path, text, mjcf_root_body)
    return _load_urdf(path, text, root)


def inspect(path: str | Path, mjcf_root_body: str | None = None) -> tuple[RobotDescription | None, Report]:
    """Load a description and report everything ``intermash hand check`` lists (never raises on bad input)."""
    rep = Report(str(path))
    try:
        desc = load_description(path, mjcf_root_body=mjcf_root_body)
    except HandAssetError as exc:
        rep.errors.append(str(exc))
        return None, rep
    except Exception as exc:  # unexpected: still a report, not a traceback
        rep.errors.append(f"{path}: could not be read: {exc}")
        return None, rep
    rep.info.append(
        f"format {desc.format}, {len(desc.links)} links, {len(desc.joints)} joints, root link {desc.root!r}"
    )
    rep.info.extend(desc.notes)
    movable = desc.movable_joints()
    rep.info.append(f"{len(movable)} movable joints: {', '.join(j.name for j in movable)}")
    for j in movable:
        if j.type == "continuous":
            rep.warnings.append(
                f"joint {j.name!r} is continuous (no limits); intermash treats it as [-pi, pi]"
            )
        elif j.lower is None or j.upper is None:
            rep.errors.append(f"joint {j.name!r} ({j.type}) has no <limit lower upper>; add limits")
        elif j.lower > j.upper:
            rep.errors.append(f"joint {j.name!r} has lower limit {j.lower} > upper limit {j.upper}")
        elif j.lower == j.upper:
            rep.warnings.append(f"joint {j.name!r} has equal limits ({j.lower}); it cannot move")
        if j.mimic:
            rep.info.append(f"mimic joint {j.name!r} = {j.mimic[1]} * {j.mimic[0]!r} + {j.mimic[2]}")
    virtual = [j.name for j in movable if "virtual" in j.name.lower() or j.type == "prismatic"]
    if virtual:
        rep.warnings.append(
            f"virtual root joints {virtual}: they move the whole hand; the manifest's base_link should be the link "
            f"after them (the root pose replaces them)"
        )
    for ln, link in desc.links.items():
        for g in link.visuals + link.collisions:
            if g.source.startswith("package://"):
                rep.info.append(f"link {ln!r}: {g.source} resolved to {g.path}")
                break
        if link.visuals and not link.collisions:
            rep.warnings.append(
                f"link {ln!r} has no collision geometry; its visual geometry is used for collision"
            )
    # unit / scale sanity: a hand is 5-40 cm
    try:
        from .geometry import link_meshes

        meshes = link_meshes(desc, "surface")
        import trimesh

        all_m = [m for ms in meshes.values() for m in ms]
        if not all_m:
            rep.errors.append("no link has visual or collision geometry; there is no hand surface")
        else:
            from .kinematics_np import link_transforms_np

            Ts = link_transforms_np(desc, {})
            pts = np.concatenate(
                [
                    trimesh.transform_points(m.vertices, Ts[ln])
                    for ln, ms in meshes.items()
                    for m in ms
                    if ln in Ts
                ]
            )
            ext = float(np.max(pts.max(0) - pts.min(0)))
            rep.info.append(f"extent at zero pose {ext * 100:.1f} cm")
            if ext > 2.0:
                rep.errors.append(
                    f"hand extent {ext:.2f} m: the meshes look like millimetres; set <mesh scale='0.001 0.001 0.001'>"
                )
            elif ext < 0.02:
                rep.errors.append(f"hand extent {ext:.4f} m is implausibly small; check mesh scales")
    except Exception as exc:
        rep.errors.append(f"geometry could not be built: {exc}")
    return desc, rep


# ---------------------------------------------------------------------------------------------------
# mirroring (left-hand variants are data: ``mirror: y`` in a manifest)
# ---------------------------------------------------------------------------------------------------
def mirror_description(desc: RobotDescription, axis: str = "y") -> RobotDescription:
    """Mirror a description across the plane normal to ``axis`` through the root origin.

    Every transform T becomes S T S (S = diag with -1 on ``axis``); rotation axes (pseudo-vectors) become
    -S a so positive joint angles still mean the mirrored motion; meshes are reflected and their faces flipped.
    Returns a new description whose ``model_text`` is a URDF with the mirrored kinematics.
    """
    idx = "xyz".index(axis)
    S = np.eye(4)
    S[idx, idx] = -1.0
    S3 = S[:3, :3]

    def mt(T):
        return S @ T @ S

    def mg(g: Geometry) -> Geometry:
        g2 = dataclasses.replace(g, origin=mt(g.origin))
        if g.kind == "mesh":
            g2.scale = tuple(-s if i == idx else s for i, s in enumerate(g.scale))
        return g2

    links = {
        n: Link(n, [mg(g) for g in lk.visuals], [mg(g) for g in lk.collisions])
        for n, lk in desc.links.items()
    }
    # a rotation axis is a pseudo-vector (-S a keeps the joint angle's meaning); a sliding axis is a vector (S a)
    joints = [
        dataclasses.replace(
            j, origin=mt(j.origin), axis=(S3 @ j.axis) if j.type == "prismatic" else -(S3 @ j.axis)
        )
        for j in desc.joints
    ]
    out = RobotDescription(
        desc.path, "urdf", desc.name + "_mirrored", links, joints, desc.root, "", {}, list(desc.notes)
    )
    out.model_text = to_urdf_text(out)
    out.notes.append(f"mirrored across the {axis}=0 plane")
    return out


def to_urdf_text(desc: RobotDescription) -> str:
    """Kinematics-only URDF text of a description (what pytorch-kinematics needs)."""
    lines = [f'<robot name="{desc.name}">']
    for n in desc.links:
        lines.append(f'  <link name="{n}"/>')
    for j in desc.joints:
        r, p, y = (float(v) for v in _matrix_to_rpy(j.origin[:3, :3]))
        x = [float(v) for v in j.origin[:3, 3]]
        lines.append(f'  <joint name="{j.name}" type="{j.type}">')
        lines.append(f'    <parent link="{j.parent}"/><child link="{j.child}"/>')
        lines.append(f'    <origin xyz="{x[0]!r} {x[1]!r} {x[2]!r}" rpy="{r!r} {p!r} {y!r}"/>')
        if j.type != "fixed":
            a = [float(v) for v in j.axis]
            lines.append(f'    <axis xyz="{a[0]!r} {a[1]!r} {a[2]!r}"/>')
        if j.lower is not None and j.upper is not None:
            eff = f' effort="{float(j.effort)!r}"' if j.effort else ""
            lines.append(
                f'    <limit lower="{float(j.lower)!r}" upper="{float(j.upper)!r}"{eff} velocity="1"/>'
            )
        if j.mimic:
            lines.append(
                f'    <mimic joint="{j.mimic[0]}" multiplier="{float(j.mimic[1])!r}" offset="{float(j.mimic[2])!r}"/>'
            )
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines)
