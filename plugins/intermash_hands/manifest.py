"""The hand manifest (``hand.yaml``): everything intermash needs to know about a hand, as data.

A manifest names the robot description (URDF or MJCF) and adds what the description does not say:
the base link, the semantic fingers, keypoints, contact candidates, self-collision proxies, the template
pose and which links the representation uses. ``intermash hand add`` derives all of it automatically;
every field can be edited by hand.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from intermash_core.errors import HandAssetError, SchemaVersionError
from intermash_core.files import atomic_write_text
from intermash_core.interfaces.embodiment import FINGER_NAMES

__all__ = [
    "MANIFEST_NAME",
    "MANIFEST_VERSION",
    "FINGERS",
    "Finger",
    "HandManifest",
    "load_manifest",
    "save_manifest",
]

MANIFEST_NAME = "hand.yaml"
MANIFEST_VERSION = 1
SURFACES = ("visual", "collision")  # the values of a manifest's ``surface`` field
COLLIDES = ("collision", "visual")  # the values of a manifest's ``collides`` field
FINGERS = FINGER_NAMES  # semantic finger names, thumb first (defined in the core)


@dataclasses.dataclass
class Finger:
    """One finger: its links from proximal to distal and the fingertip point (on ``tip_link``)."""

    links: list[str]
    tip_link: str
    tip_xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class HandManifest:
    """A parsed ``hand.yaml`` (see ``docs/adding-a-hand.md`` for every field)."""

    name: str
    model: str  # path of the URDF/MJCF, relative to the manifest folder or absolute
    folder: Path
    format: str = "urdf"
    description: str = ""
    mjcf_root_body: str | None = None
    mirror: str | None = None  # "x" | "y" | "z": left/right variants are a mirror of another description
    base_link: str | None = None
    joint_names: list[str] = dataclasses.field(default_factory=list)
    mimic: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    fingers: dict[str, Finger] = dataclasses.field(default_factory=dict)
    keypoints: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    representation_links: list[str] = dataclasses.field(default_factory=list)
    template_q: dict[str, float] = dataclasses.field(default_factory=dict)
    contact_candidates: dict[str, list[list[float]]] = dataclasses.field(default_factory=dict)
    collision_proxies: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    palm_normal: list[float] | None = None  # base-frame unit vector pointing out of the palm (derived)
    # which geometry is the hand's surface (representation, contact candidates, self-collision proxies,
    # penetration): "visual" (the default when absent) or "collision" (what the simulator touches with)
    surface: str | None = None
    # which geometry the simulator collides with: "collision" (the default when absent: the description's
    # collision elements, falling back to visual ones) or "visual" (the visual meshes, for a description whose
    # collision elements are a simplified stand-in for its surface)
    collides: str | None = None
    notes: list[str] = dataclasses.field(default_factory=list)

    @property
    def model_path(self) -> Path:
        p = Path(self.model)
        return p if p.is_absolute() else (self.folder / p)

    @property
    def manifest_path(self) -> Path:
        return self.folder / MANIFEST_NAME

    def to_yaml_dict(self) -> dict:
        d: dict[str, Any] = {
            "schema_version": MANIFEST_VERSION,
            "name": self.name,
            "description": self.description,
        }
        d["model"] = self.model
        d["format"] = self.format
        if self.mjcf_root_body:
            d["mjcf_root_body"] = self.mjcf_root_body
        if self.mirror:
            d["mirror"] = self.mirror
        d["base_link"] = self.base_link
        d["joint_names"] = list(self.joint_names)
        if self.mimic:
            d["mimic"] = self.mimic
        d["fingers"] = {k: dataclasses.asdict(v) for k, v in self.fingers.items()}
        d["keypoints"] = self.keypoints
        d["representation_links"] = list(self.representation_links)
        d["template_q"] = {k: float(v) for k, v in self.template_q.items()}
        if self.palm_normal is not None:
            d["palm_normal"] = [float(v) for v in self.palm_normal]
        if self.surface is not None:
            d["surface"] = self.surface
        if self.collides is not None:
            d["collides"] = self.collides
        d["contact_candidates"] = self.contact_candidates
        d["collision_proxies"] = self.collision_proxies
        if self.notes:
            d["notes"] = list(self.notes)
        return d


def _req(d: dict, key: str, types, where: str):
    if key not in d:
        raise HandAssetError(f"{where}: required field {key!r} is missing")
    v = d[key]
    if not isinstance(v, types):
        raise HandAssetError(
            f"{where}: field {key!r} must be {getattr(types, '__name__', types)}, got {type(v).__name__}"
        )
    return v


def _opt(d: dict, key: str, types, where: str, default):
    v = d.get(key, default)
    if v is None:
        return default
    if not isinstance(v, types):
        raise HandAssetError(
            f"{where}: field {key!r} must be {getattr(types, '__name__', types)}, got {type(v).__name__}"
        )
    return v


_KNOWN = {
    "schema_version", "name", "description", "model", "format", "mjcf_root_body", "mirror", "base_link",
    "joint_names", "mimic", "fingers", "keypoints", "representation_links", "template_q",
    "contact_candidates", "collision_proxies", "palm_normal", "surface", "collides", "notes",
}  # fmt: skip


def load_manifest(path: str | Path) -> HandManifest:
    """Read a ``hand.yaml`` (or the folder holding one). Errors name the file and the field."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST_NAME
    if not path.is_file():
        raise HandAssetError(f"hand manifest {str(path)!r} does not exist")
    try:
        d = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise HandAssetError(f"{path}: not valid YAML: {exc}") from None
    where = str(path)
    if not isinstance(d, dict):
        raise HandAssetError(f"{where}: a manifest must be a mapping of fields")
    unknown = set(d) - _KNOWN
    if unknown:
        raise HandAssetError(f"{where}: unknown fields {sorted(unknown)}; known fields: {sorted(_KNOWN)}")
    ver = d.get("schema_version", MANIFEST_VERSION)
    if ver != MANIFEST_VERSION:
        raise SchemaVersionError(
            f"{where}: schema_version {ver!r} is not supported (this intermash reads {MANIFEST_VERSION})"
        )
    name = _req(d, "name", str, where)
    model = _req(d, "model", str, where)
    fingers = {}
    for fname, fd in _opt(d, "fingers", dict, where, {}).items():
        if fname not in FINGERS:
            raise HandAssetError(f"{where}: fingers.{fname}: unknown finger; use one of {FINGERS}")
        if not isinstance(fd, dict) or "links" not in fd or "tip_link" not in fd:
            raise HandAssetError(f"{where}: fingers.{fname} needs 'links' and 'tip_link'")
        fingers[fname] = Finger(
            list(fd["links"]), str(fd["tip_link"]), [float(v) for v in fd.get("tip_xyz", [0, 0, 0])]
        )
    tq = _opt(d, "template_q", dict, where, {})
    for k, v in tq.items():
        if not isinstance(v, (int, float)):
            raise HandAssetError(f"{where}: template_q.{k} = {v!r} is not a number")
    fmt = _opt(d, "format", str, where, "mjcf" if model.lower().endswith(".xml") else "urdf")
    if fmt not in ("urdf", "mjcf"):
        raise HandAssetError(f"{where}: format {fmt!r} must be 'urdf' or 'mjcf'")
    mirror = d.get("mirror")
    if mirror not in (None, "x", "y", "z"):
        raise HandAssetError(f"{where}: mirror {mirror!r} must be one of x, y, z")
    surface = d.get("surface")
    if surface not in (None, *SURFACES):
        raise HandAssetError(
            f"{where}: surface {surface!r} must be one of {', '.join(SURFACES)} (the geometry the hand's surface "
            "is taken from: its visual elements, or the collision elements the simulator touches with)"
        )
    collides = d.get("collides")
    if collides not in (None, *COLLIDES):
        raise HandAssetError(
            f"{where}: collides {collides!r} must be one of {', '.join(COLLIDES)} (the geometry the simulator "
            "collides with: the description's collision elements, or its visual meshes)"
        )
    return HandManifest(
        name=name,
        model=model,
        folder=path.parent,
        format=fmt,
        description=_opt(d, "description", str, where, ""),
        mjcf_root_body=d.get("mjcf_root_body"),
        mirror=mirror,
        base_link=d.get("base_link"),
        joint_names=[str(j) for j in _opt(d, "joint_names", list, where, [])],
        mimic=_opt(d, "mimic", dict, where, {}),
        fingers=fingers,
        keypoints=_opt(d, "keypoints", dict, where, {}),
        representation_links=[str(x) for x in _opt(d, "representation_links", list, where, [])],
        template_q={str(k): float(v) for k, v in tq.items()},
        contact_candidates=_opt(d, "contact_candidates", dict, where, {}),
        collision_proxies=_opt(d, "collision_proxies", list, where, []),
        palm_normal=d.get("palm_normal"),
        surface=surface,
        collides=collides,
        notes=[str(n) for n in _opt(d, "notes", list, where, [])],
    )


class _Dumper(yaml.SafeDumper):
    pass


def _repr_list(dumper, data):
    flow = all(isinstance(x, (int, float)) for x in data) and len(data) <= 4
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _repr_list)


def save_manifest(m: HandManifest, folder: str | Path | None = None) -> Path:
    """Write ``hand.yaml`` atomically into ``folder`` (default: the manifest's folder)."""
    folder = Path(folder) if folder is not None else m.folder
    text = "# intermash hand manifest (see docs/adding-a-hand.md)\n" + yaml.dump(
        m.to_yaml_dict(), Dumper=_Dumper, sort_keys=False, width=120
    )
    return atomic_write_text(folder / MANIFEST_NAME, text)
