"""Evaluation specs: versioned YAML files holding every constant of a protocol; hashed into every result."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import yaml

from intermash_core.errors import ConfigError

__all__ = ["SPEC_DIR", "PROTOCOLS", "load_spec", "spec_hash"]

SPEC_DIR = Path(__file__).parent / "specs"
PROTOCOLS = ("dro", "dexgraspnet")
SUPPORTED_SPEC_VERSION = 1


def load_spec(protocol_or_path: str) -> dict:
    """The spec of a built-in protocol (``dro``, ``dexgraspnet``) or of a YAML file."""
    p = Path(protocol_or_path)
    if protocol_or_path in PROTOCOLS:
        p = SPEC_DIR / f"{protocol_or_path}.yaml"
    elif not p.is_file():
        raise ConfigError(
            f"protocol {protocol_or_path!r} is neither a built-in protocol {PROTOCOLS} nor a spec file"
        )
    try:
        spec = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(spec, dict) or spec.get("protocol") not in PROTOCOLS:
        raise ConfigError(f"{p}: field 'protocol' must be one of {PROTOCOLS}")
    if spec.get("spec_version") != SUPPORTED_SPEC_VERSION:
        raise ConfigError(
            f"{p}: spec_version {spec.get('spec_version')!r} is not supported (expected {SUPPORTED_SPEC_VERSION})"
        )
    spec["_file"] = str(p)
    return spec


def spec_hash(spec: dict) -> str:
    """Hash of the spec's constants (the file path is not part of it)."""
    body = {k: v for k, v in spec.items() if not k.startswith("_")}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]
