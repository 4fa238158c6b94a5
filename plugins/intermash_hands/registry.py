"""Where hands are found: built-in hands, installed plugin hand folders, user folders (config or env)."""

from __future__ import annotations

import dataclasses
import importlib.util
import os
from pathlib import Path

import yaml

from intermash_core.errors import ConfigError, HandAssetError
from intermash_core.files import atomic_write_text

from .manifest import MANIFEST_NAME

__all__ = [
    "builtin_hands_dir",
    "user_hands_dir",
    "user_config_path",
    "configured_hand_dirs",
    "add_hand_dir",
    "scan",
    "HandConfig",
]


@dataclasses.dataclass
class HandConfig:
    """Options of every hand component."""

    device: str = "cpu"  # "cpu", "cuda", "cuda:1", ...
    dtype: str = "float32"  # "float32" or "float64"


def builtin_hands_dir() -> Path:
    """The installed ``hands/`` data folder (the ``intermash_builtin_hands`` data package)."""
    spec = importlib.util.find_spec("intermash_builtin_hands")
    if spec is None or not spec.submodule_search_locations:
        raise HandAssetError(
            "the built-in hands data package 'intermash_builtin_hands' is not installed; reinstall intermash"
        )
    for loc in spec.submodule_search_locations:
        if Path(loc).is_dir():
            return Path(loc)
    raise HandAssetError("the built-in hands folder could not be located; reinstall intermash")


def _home() -> Path:
    return Path(os.environ.get("INTERMASH_HOME", Path.home() / ".local" / "share" / "intermash")).expanduser()


def user_hands_dir() -> Path:
    """Default folder ``intermash hand add`` writes to: ``$INTERMASH_HOME/hands``."""
    return _home() / "hands"


def user_config_path() -> Path:
    """The user config (``$INTERMASH_CONFIG`` or ``$INTERMASH_HOME/config.yaml``), which may list ``hand_dirs``."""
    env = os.environ.get("INTERMASH_CONFIG")
    return Path(env).expanduser() if env else _home() / "config.yaml"


def configured_hand_dirs() -> list[Path]:
    p = user_config_path()
    if not p.is_file():
        return []
    try:
        d = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    dirs = d.get("hand_dirs", []) if isinstance(d, dict) else None
    if not isinstance(dirs, list):
        raise ConfigError(f"{p}: 'hand_dirs' must be a list of folders")
    return [Path(x).expanduser() for x in dirs]


def add_hand_dir(folder: Path) -> bool:
    """Add ``folder`` to the user config's ``hand_dirs`` (atomically); returns False if already there."""
    p = user_config_path()
    d = {}
    if p.is_file():
        d = yaml.safe_load(p.read_text()) or {}
    dirs = [str(x) for x in d.get("hand_dirs", [])]
    folder = folder.resolve()
    if str(folder) in dirs or folder == user_hands_dir().resolve():
        return False
    dirs.append(str(folder))
    d["hand_dirs"] = dirs
    atomic_write_text(p, yaml.safe_dump(d, sort_keys=False))
    return True


def scan(folder: Path) -> list[tuple[str, Path, str]]:
    """``[(name, manifest path, description)]`` for each hand folder directly under ``folder``."""
    out = []
    if not folder.is_dir():
        return out
    for sub in sorted(folder.iterdir()):
        mp = sub / MANIFEST_NAME
        if not mp.is_file():
            continue
        try:
            d = yaml.safe_load(mp.read_text()) or {}
        except yaml.YAMLError as exc:
            raise HandAssetError(f"{mp}: not valid YAML: {exc}") from None
        name = d.get("name") if isinstance(d, dict) else None
        if not isinstance(name, str) or not name:
            raise HandAssetError(f"{mp}: required field 'name' is missing")
        out.append((name, mp, str(d.get("description", ""))))
    return out
