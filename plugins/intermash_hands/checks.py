"""``intermash hand check``: load a description and report problems and facts instead of raising."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import trimesh

from intermash_core.errors import HandAssetError

from .description import load_description
from .geometry import link_meshes
from .kinematics_np import link_transforms_np
from .robot_model import RobotDescription

__all__ = ["Report", "inspect", "geometry_problems", "manifest_problems"]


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
    _check_joints(desc, rep)
    _check_link_geometry(desc, rep)
    rep.errors.extend(geometry_problems(desc))
    try:
        _check_scale(desc, rep)
    except Exception as exc:
        rep.errors.append(f"geometry could not be built: {exc}")
    return desc, rep


def _check_joints(desc: RobotDescription, rep: Report) -> None:
    """Limits of the movable joints, mimic relations, and virtual root joints."""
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


def _check_link_geometry(desc: RobotDescription, rep: Report) -> None:
    """Resolved ``package://`` references and links without collision geometry."""
    for ln, link in desc.links.items():
        for g in link.visuals + link.collisions:
            if g.source.startswith("package://"):
                rep.info.append(f"link {ln!r}: {g.source} resolved to {g.path}")
                break
        if link.visuals and not link.collisions:
            rep.warnings.append(
                f"link {ln!r} has no collision geometry; its visual geometry is used for collision"
            )


def _check_scale(desc: RobotDescription, rep: Report) -> None:
    """Unit / scale sanity: a hand is 5-40 cm (millimetre meshes are the usual mistake)."""
    meshes = link_meshes(desc, "surface")
    all_m = [m for ms in meshes.values() for m in ms]
    if not all_m:
        rep.errors.append("no link has visual or collision geometry; there is no hand surface")
        return
    Ts = link_transforms_np(desc, {})
    pts = np.concatenate(
        [trimesh.transform_points(m.vertices, Ts[ln]) for ln, ms in meshes.items() for m in ms if ln in Ts]
    )
    ext = float(np.max(pts.max(0) - pts.min(0)))
    rep.info.append(f"extent at zero pose {ext * 100:.1f} cm")
    if ext > 2.0:
        rep.errors.append(
            f"hand extent {ext:.2f} m: the meshes look like millimetres; set <mesh scale='0.001 0.001 0.001'>"
        )
    elif ext < 0.02:
        rep.errors.append(f"hand extent {ext:.4f} m is implausibly small; check mesh scales")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def geometry_problems(desc: RobotDescription) -> list[str]:
    """Degenerate link geometry, one message per element (naming the file, link and element): a mesh scale
    with a zero or non-finite factor, boxes, spheres, cylinders and capsules of zero or negative size."""
    out = []
    for ln, link in desc.links.items():
        for kind, geoms in (("visual", link.visuals), ("collision", link.collisions)):
            for k, g in enumerate(geoms):
                what = f"{desc.path}: link {ln!r} {kind} {k} ({g.kind}{' ' + g.source if g.source else ''})"
                if g.kind == "mesh":
                    sc = [float(x) for x in g.scale]
                    if len(sc) != 3 or not all(np.isfinite(sc)) or any(x == 0 for x in sc):
                        out.append(
                            f"{what}: mesh scale {' '.join(f'{x:g}' for x in sc)} flattens or breaks the mesh; "
                            f"every factor must be a finite non-zero number (e.g. scale='1 1 1', or '0.001 0.001 "
                            f"0.001' for millimetres)"
                        )
                elif g.kind in ("box", "ellipsoid"):
                    if not g.size or not all(_finite(float(x)) and float(x) > 0 for x in g.size):
                        out.append(f"{what}: size {list(g.size)} must be positive numbers")
                elif g.kind in ("sphere", "cylinder", "capsule"):
                    if not (_finite(float(g.radius)) and g.radius > 0):
                        out.append(f"{what}: radius {g.radius} must be a positive number")
                    if g.kind != "sphere" and not (_finite(float(g.length)) and g.length >= 0):
                        out.append(f"{what}: length {g.length} must be a number >= 0")
    return out


def manifest_problems(m, where: str) -> list[str]:
    """Fields of a manifest (``hand.yaml``) that would break or silently corrupt the hand: ``palm_normal`` not
    three finite numbers of non-zero length, non-finite ``template_q`` values or fingertip points."""
    out = []
    pn = m.palm_normal
    if pn is not None:
        if not isinstance(pn, (list, tuple)) or len(pn) != 3 or not all(_finite(v) for v in pn):
            out.append(
                f"{where}: field 'palm_normal' is {pn!r}; it must be three finite numbers (a base-frame direction "
                f"out of the palm, e.g. [0, 0, 1]); delete the field to have it derived"
            )
        elif float(np.linalg.norm(np.asarray(pn, dtype=float))) < 1e-9:
            out.append(f"{where}: field 'palm_normal' is {list(pn)}, a zero vector; give a direction")
    for k, v in m.template_q.items():
        if not _finite(v):
            out.append(f"{where}: field 'template_q.{k}' is {v!r}; it must be a finite number")
    for fname, f in m.fingers.items():
        if len(f.tip_xyz) != 3 or not all(_finite(v) for v in f.tip_xyz):
            out.append(
                f"{where}: field 'fingers.{fname}.tip_xyz' is {f.tip_xyz!r}; it must be three finite numbers"
            )
    return out
