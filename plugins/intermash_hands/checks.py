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

__all__ = ["Report", "inspect"]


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
