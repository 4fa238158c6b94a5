"""Evaluation specs: versioned YAML files holding every constant of a protocol; hashed into every result.

A spec is loaded into typed configs (:class:`DroSpec`, :class:`DexGraspNetSpec`, :class:`DgaSpec`: one dataclass
per section) and
checked before anything runs: an unknown key, a value of the wrong type or out of its range is a
:class:`~intermash_core.errors.ConfigError` naming the file and the key. The protocol code reads the plain dict
form (:func:`load_spec`), converted back from the typed config: exactly the keys and values of the file, so the
built-in specs' hashes do not change. Optional keys (``physics.gravity``, ``physics.hand_inertia``, ``grasp.closing_rule`` and the
alignment of the other rule) are left out of the dict when the file leaves them out.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import yaml

from intermash_core.errors import ConfigError

__all__ = [
    "SPEC_DIR",
    "PROTOCOLS",
    "load_spec",
    "load_spec_config",
    "spec_hash",
    "DroSpec",
    "DexGraspNetSpec",
    "DgaSpec",
]

SPEC_DIR = Path(__file__).parent / "specs"
PROTOCOLS = ("dro", "dexgraspnet", "dga")
SUPPORTED_SPEC_VERSION = 1

_NUM = (int, float)


def _f(lo=None, hi=None, lo_open=False, kind=_NUM, choices=None, optional=False, default=dataclasses.MISSING):
    """A spec field: its accepted types, range (``lo_open``: strictly above ``lo``) or choices."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "kind": kind, "choices": choices}
    if optional:
        return dataclasses.field(default=None, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


_VEC3 = "vec3"
_VEC3_LIST = "vec3_list"


@dataclasses.dataclass
class _Physics:
    """The physics constants every protocol names (PhysX's step, solver, contact and material settings)."""

    timestep: float = _f(0.0, 0.1, lo_open=True)  # s
    solver_position_iterations: int = _f(1, 255, kind=int)
    solver_velocity_iterations: int = _f(0, 255, kind=int)
    contact_offset: float = _f(0.0, 1.0, lo_open=True)  # m
    rest_offset: float = _f(0.0, 1.0)
    friction: float = _f(0.0, 100.0)
    object_density: float = _f(0.0, 1e5, lo_open=True)  # kg/m^3
    hand_density: float = _f(0.0, 1e5, lo_open=True)


def _hand_inertia():
    """The hand links' mass properties: ``density`` (``hand_density`` over the collision hulls; the default when
    unset) or ``description`` (the URDF/MJCF's declared inertials where a link has one, ``hand_density``
    elsewhere)."""
    return _f(kind=str, choices=("density", "description"), optional=True)


@dataclasses.dataclass
class DroPhysics(_Physics):
    gravity: list | None = _f(kind=_VEC3, optional=True)  # m/s^2, world frame
    hand_inertia: str | None = _hand_inertia()


@dataclasses.dataclass
class DexGraspNetPhysics(_Physics):
    gravity_magnitude: float = _f(0.0, 1000.0)  # m/s^2, on the object only
    hand_inertia: str | None = _hand_inertia()


@dataclasses.dataclass
class DgaPhysics(_Physics):
    gravity: list = _f(kind=_VEC3)  # m/s^2, world frame (DGA: the object's gravity is disabled)
    object_linear_damping: float = _f(0.0, 1e6)  # 1/s
    object_angular_damping: float = _f(0.0, 1e6)
    hand_inertia: str | None = _hand_inertia()


@dataclasses.dataclass
class Drive:
    force_limit: Any = _f(kind="force_limit")  # "effort" (the description's), "none", or a number of N m
    stiffness: float = _f(0.0, 1e9)
    damping: float = _f(0.0, 1e9)
    max_velocity: float | None = _f(0.0, 1e6, lo_open=True, optional=True)  # rad/s (m/s); unset: no limit


@dataclasses.dataclass
class DroGrasp:
    open_fraction: float = _f(0.0, 1.0)
    squeeze_fraction: float = _f(0.0, 1.0)
    duration: float = _f(0.0, 60.0, lo_open=True)  # s
    closing_rule: str | None = _f(
        kind=str, choices=("motion", "palm_axis"), optional=True
    )  # default palm_axis
    motion_alignment: float | None = _f(0.0, 1.0, optional=True)  # needed by closing_rule motion
    spread_alignment: float | None = _f(0.0, 1.0, optional=True)  # needed by closing_rule palm_axis


@dataclasses.dataclass
class Push:
    directions: list = _f(kind=_VEC3_LIST)
    acceleration: float = _f(0.0, 1000.0)  # m/s^2
    duration: float = _f(0.0, 60.0, lo_open=True)  # s per direction


@dataclasses.dataclass
class DroSuccess:
    max_penetration_mm: float = _f(0.0, 1000.0)
    max_displacement: float = _f(0.0, 10.0, lo_open=True)  # m
    per_direction_max_displacement: float = _f(0.0, 10.0, lo_open=True)


@dataclasses.dataclass
class DexGraspNetSuccess:
    max_penetration_mm: float = _f(0.0, 1000.0)
    min_contacts: int = _f(0, 1000, kind=int)
    max_displacement: float = _f(0.0, 10.0, lo_open=True)
    # DexGraspNet's acceptance energy: sum over e_pen_points object samples of their depth inside the hand (m);
    # unset: not computed (the released grasps were filtered by it at synthesis)
    max_e_pen: float | None = _f(0.0, 1e3, lo_open=True, optional=True)
    e_pen_points: int | None = _f(1, 1_000_000, kind=int, optional=True)


@dataclasses.dataclass
class Penetration:
    surface_points: int = _f(1, 1_000_000, kind=int)


@dataclasses.dataclass
class Contacts:
    max_separation: float = _f(0.0, 1.0)  # m


@dataclasses.dataclass
class Presqueeze:
    links_points: int = _f(1, 1_000_000, kind=int)
    contact_threshold: float = _f(0.0, 1.0)  # m
    move: float = _f(0.0, 1.0)  # m
    gradient_factor: float = _f(0.0, 1e9)


@dataclasses.dataclass
class Gravity:
    directions: list = _f(kind=_VEC3_LIST)
    steps: int = _f(1, 1_000_000, kind=int)


@dataclasses.dataclass
class DgaSqueeze:
    object_points: int = _f(
        1, 1_000_000, kind=int
    )  # object surface samples the contact test measures against
    hand_points: int = _f(1, 1_000_000, kind=int)  # hand surface samples (with their outward normals)
    contact_threshold: float = _f(0.0, 1.0)  # m: a hand point this close to an object sample is in contact
    step_size: float = _f(0.0, 10.0)  # m: a contact point's target is this far along its hand normal
    learning_rate: float = _f(
        0.0, 10.0
    )  # the one Adam step on the joints (first step: lr x sign of the gradient)
    adam_eps: float = _f(0.0, 1.0)
    steps: int = _f(0, 1_000_000, kind=int)  # PD steps toward the squeezed joints before the pushes


@dataclasses.dataclass
class DgaPush:
    directions: list = _f(kind=_VEC3_LIST)
    force_per_volume: float = _f(0.0, 1e9)  # N per m^3 of object volume
    volume: str = _f(kind=str, choices=("parts", "mesh"))
    steps: int = _f(1, 1_000_000, kind=int)  # per direction


@dataclasses.dataclass
class DgaSuccess:
    max_penetration_mm: float = _f(0.0, 1000.0)
    max_displacement: float = _f(0.0, 10.0, lo_open=True)  # m, per direction, from that direction's start


@dataclasses.dataclass
class DroSpec:
    """The ``dro`` protocol's spec (D(R,O)), section by section."""

    physics: DroPhysics
    drive: Drive
    grasp: DroGrasp
    push: Push
    success: DroSuccess
    penetration: Penetration
    contacts: Contacts


@dataclasses.dataclass
class DexGraspNetSpec:
    """The ``dexgraspnet`` protocol's spec, section by section."""

    physics: DexGraspNetPhysics
    drive: Drive
    presqueeze: Presqueeze
    gravity: Gravity
    success: DexGraspNetSuccess
    penetration: Penetration
    contacts: Contacts


@dataclasses.dataclass
class DgaSpec:
    """The ``dga`` protocol's spec (the GenDexGrasp / DexGrasp-Anything push test), section by section."""

    physics: DgaPhysics
    drive: Drive
    squeeze: DgaSqueeze
    push: DgaPush
    success: DgaSuccess
    penetration: Penetration
    contacts: Contacts


SPEC_TYPES = {"dro": DroSpec, "dexgraspnet": DexGraspNetSpec, "dga": DgaSpec}


def _type_name(kind) -> str:
    if kind is _NUM:
        return "a number"
    if kind is int:
        return "an integer"
    if kind is str:
        return "a string"
    if kind == _VEC3:
        return "a list of 3 numbers"
    if kind == _VEC3_LIST:
        return "a list of 3-number lists"
    return "'effort', 'none' or a positive number"


def _is_num(v) -> bool:
    return isinstance(v, _NUM) and not isinstance(v, bool) and math.isfinite(v)


def _is_vec3(v) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)


def _check_value(v, meta: dict, where: str) -> None:
    kind = meta["kind"]
    ok = {
        _NUM: _is_num(v),
        int: isinstance(v, int) and not isinstance(v, bool),
        str: isinstance(v, str),
        _VEC3: _is_vec3(v),
        _VEC3_LIST: isinstance(v, list) and len(v) > 0 and all(_is_vec3(x) for x in v),
        "force_limit": v in ("effort", "none") or (_is_num(v) and v > 0),
    }[kind]
    if not ok:
        raise ConfigError(f"{where} must be {_type_name(kind)}, got {v!r} ({type(v).__name__})")
    if kind == _VEC3_LIST and any(all(x == 0 for x in d) for d in v):
        raise ConfigError(f"{where}: every direction must be non-zero, got {v!r}")
    if meta["choices"] is not None and v not in meta["choices"]:
        raise ConfigError(f"{where} must be one of {', '.join(meta['choices'])}, got {v!r}")
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and (v <= lo if meta["lo_open"] else v < lo):
        raise ConfigError(f"{where} must be {'>' if meta['lo_open'] else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise ConfigError(f"{where} must be <= {hi}, got {v!r}")


def _section(cls, d, name: str, where: str):
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: section '{name}' must be a mapping of keys, got {type(d).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        import difflib

        hints = [difflib.get_close_matches(k, list(fields), n=1) for k in unknown]
        hint = "; ".join(f"did you mean '{name}.{h[0]}'?" for h in hints if h)
        raise ConfigError(
            f"{where}: unknown key '{name}.{unknown[0]}'{' (' + hint + ')' if hint else ''}; "
            f"keys of '{name}': {', '.join(fields)}"
        )
    values = {}
    for k, f in fields.items():
        optional = f.default is None
        if k not in d or (optional and d[k] is None):
            if not optional:
                raise ConfigError(f"{where}: key '{name}.{k}' is missing")
            continue
        _check_value(d[k], f.metadata, f"{where}: '{name}.{k}'")
        values[k] = d[k]
    return cls(**values)


def load_spec_config(protocol_or_path: str) -> tuple[DroSpec | DexGraspNetSpec | DgaSpec, str]:
    """The typed spec of a built-in protocol (``dro``, ``dexgraspnet``, ``dga``) or of a YAML file, and the
    file's path.

    Raises
    ------
    ConfigError
        Naming the file and the key: not YAML, an unknown key, a missing key, a wrong type, an out-of-range value.
    """
    p = Path(protocol_or_path)
    if protocol_or_path in PROTOCOLS:
        p = SPEC_DIR / f"{protocol_or_path}.yaml"
    elif not p.is_file():
        raise ConfigError(
            f"protocol {protocol_or_path!r} is neither a built-in protocol {PROTOCOLS} nor a spec file"
        )
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(d, dict) or d.get("protocol") not in PROTOCOLS:
        raise ConfigError(f"{p}: field 'protocol' must be one of {PROTOCOLS}")
    if d.get("spec_version") != SUPPORTED_SPEC_VERSION:
        raise ConfigError(
            f"{p}: spec_version {d.get('spec_version')!r} is not supported (expected {SUPPORTED_SPEC_VERSION})"
        )
    cls = SPEC_TYPES[d["protocol"]]
    sections = {f.name: f.type for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(sections) - {"protocol", "spec_version"})
    if unknown:
        raise ConfigError(
            f"{p}: unknown section {unknown[0]!r} for protocol {d['protocol']!r}; sections: {', '.join(sections)}"
        )
    types = {
        f.name: globals()[f.type] if isinstance(f.type, str) else f.type for f in dataclasses.fields(cls)
    }
    parsed = {}
    for name, t in types.items():
        if name not in d:
            raise ConfigError(f"{p}: section {name!r} is missing")
        parsed[name] = _section(t, d[name], name, str(p))
    spec = cls(**parsed)
    _check_consistency(spec, p)
    return spec, str(p)


def _check_consistency(spec, p: Path) -> None:
    ph = spec.physics
    if ph.rest_offset >= ph.contact_offset:
        raise ConfigError(
            f"{p}: 'physics.rest_offset' ({ph.rest_offset}) must be below 'physics.contact_offset' "
            f"({ph.contact_offset})"
        )
    if isinstance(spec, DexGraspNetSpec) and (spec.success.max_e_pen is None) != (
        spec.success.e_pen_points is None
    ):
        raise ConfigError(
            f"{p}: 'success.max_e_pen' and 'success.e_pen_points' go together: set both or neither"
        )
    if isinstance(spec, DroSpec):
        g = spec.grasp
        rule = g.closing_rule or "palm_axis"
        need = "motion_alignment" if rule == "motion" else "spread_alignment"
        if getattr(g, need) is None:
            raise ConfigError(f"{p}: key 'grasp.{need}' is missing (closing_rule {rule} needs it)")
        for what, dur in (("grasp.duration", g.duration), ("push.duration", spec.push.duration)):
            if round(dur / ph.timestep) < 1:
                raise ConfigError(
                    f"{p}: '{what}' ({dur} s) is shorter than one 'physics.timestep' ({ph.timestep} s)"
                )


def spec_to_dict(spec) -> dict:
    """The plain dict the protocol code reads: every section's keys, optional keys left out when unset."""
    body = {
        "spec_version": SUPPORTED_SPEC_VERSION,
        "protocol": next(k for k, t in SPEC_TYPES.items() if isinstance(spec, t)),
    }
    for f in dataclasses.fields(spec):
        sec = getattr(spec, f.name)
        body[f.name] = {k: v for k, v in dataclasses.asdict(sec).items() if v is not None}
    return body


def load_spec(protocol_or_path: str) -> dict:
    """The spec of a built-in protocol (``dro``, ``dexgraspnet``, ``dga``) or of a YAML file, validated (see
    :func:`load_spec_config`), as the plain dict the protocols read (``_file``: where it came from)."""
    spec, path = load_spec_config(protocol_or_path)
    d = spec_to_dict(spec)
    d["_file"] = path
    return d


def spec_hash(spec: dict) -> str:
    """Hash of the spec's constants (the file path is not part of it)."""
    body = {k: v for k, v in spec.items() if not k.startswith("_")}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]
