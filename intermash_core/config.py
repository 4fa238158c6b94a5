"""Typed configuration: omegaconf structured dataclasses, YAML files and ``key=value`` overrides.

Every component registers one config dataclass. A run config is a dataclass too; component choices inside it
are sections ``{name: <registered name>, <option>: <value>, ...}`` whose options are checked against the
named component's dataclass. Configs name plugins, never import paths.

Errors name the key and where it came from (file or command line) and list what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from .errors import ConfigError
from .registry import SINGULAR, get_registry

__all__ = [
    "create",
    "Choice",
    "load_config",
    "component_config",
    "resolve_section",
    "to_yaml",
    "save_resolved",
    "ConfigSources",
    "check_choices",
    "check_fields",
    "typed_replace",
]

T = TypeVar("T")


@dataclasses.dataclass
class Choice:
    """A resolved component section: the registered name and its typed config (``None``: no options)."""

    name: str
    config: Any


class ConfigSources:
    """Remembers which file or override set which key, to name it in errors."""

    def __init__(self) -> None:
        self._sources: list[tuple[str, Any]] = []

    def add(self, name: str, cfg: Any) -> None:
        self._sources.append((name, cfg))

    def origin(self, dotted_key: str) -> str:
        from omegaconf import OmegaConf

        for name, cfg in reversed(self._sources):
            try:
                if OmegaConf.select(cfg, dotted_key, throw_on_missing=False, default=_MISS) is not _MISS:
                    return name
            except Exception:
                continue
        return "defaults"


_MISS = object()


def _omega_error(
    exc: Exception, source: str, schema_name: str, valid: Sequence[str] | None = None
) -> ConfigError:
    key = getattr(exc, "full_key", None) or getattr(exc, "key", None) or "?"
    msg = (getattr(exc, "msg", None) or str(exc)).splitlines()[0]
    kind = type(exc).__name__
    if (
        "ConfigKeyError" in kind
        or "not in struct" in str(exc)
        or "Key '" in str(exc)
        and "is not in" in str(exc)
    ):
        extra = f"; valid keys: {', '.join(sorted(valid))}" if valid else ""
        return ConfigError(f"{source}: unknown key {key!r} for {schema_name}{extra}")
    return ConfigError(f"{source}: bad value for key {key!r} in {schema_name}: {msg}")


def _fields(schema: type) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)]


def _choices(hint: Any) -> tuple | None:
    """The allowed values of a ``Literal[...]`` hint (also inside ``Optional``), else ``None``."""
    if get_origin(hint) is Literal:
        return get_args(hint)
    if get_origin(hint) in (Union, types.UnionType):
        inner = [a for a in get_args(hint) if a is not type(None)]
        if len(inner) == 1 and get_origin(inner[0]) is Literal:
            return (*get_args(inner[0]), None)
    return None


def check_choices(cfg: T, where: str = "config") -> T:
    """Check every ``Literal[...]``-typed field of a config dataclass, and of the dataclasses inside it.

    The one check of string options with a fixed set of values: :func:`load_config` and
    :func:`component_config` run it on every config they build, including a dataclass instance passed in
    directly, which omegaconf never sees.

    Parameters
    ----------
    cfg : dataclass instance
    where : str
        Where the config came from, for the message (a file, ``command line``, a component).

    Returns
    -------
    The same ``cfg``.

    Raises
    ------
    ConfigError
        Naming the field (``Type.field``, dotted below nested configs), the bad value and the allowed values.
    """
    _check_choices(cfg, where, f"{type(cfg).__name__}.")
    return cfg


def typed_replace(cfg: T, overrides: Mapping[str, Any], where: str) -> T:
    """A copy of dataclass ``cfg`` with ``overrides`` merged by omegaconf, so values get the fields' types
    (``"5"`` becomes 5 for an ``int``; ``"two"`` is refused). Raises :class:`ConfigError` ``"{where}.{key}: ..."``
    naming the field, with omegaconf's first message line."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cfg), dict(overrides)))
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or getattr(exc, "key", None) or "?"
        msg = (getattr(exc, "msg", None) or str(exc)).splitlines()[0]
        raise ConfigError(f"{where}.{key}: {msg}") from None


def check_fields(cfg: Any, where: str, checks: list[tuple[str, bool, str]]) -> None:
    """Raise :class:`ConfigError` for the first ``(key, ok, why)`` of ``checks`` that is not ``ok``:
    ``"{where}: {key} {why}, got {value!r}"`` (``key`` may be dotted, e.g. ``synthesis.n_contact``)."""
    for key, ok, why in checks:
        if not ok:
            value = cfg
            for part in key.split("."):
                value = getattr(value, part)
            raise ConfigError(f"{where}: {key} {why}, got {value!r}")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """The field types of a dataclass; where one annotation cannot be resolved (a name imported only for type
    checking), the ``Literal`` ones alone, each on its own."""
    try:
        return get_type_hints(cls)
    except Exception:
        scope = dict(vars(sys.modules[cls.__module__])) if cls.__module__ in sys.modules else {}
        scope.setdefault("Literal", Literal)
        out = {}
        for f in dataclasses.fields(cls):
            if isinstance(f.type, str) and "Literal" in f.type:
                try:
                    out[f.name] = eval(f.type, scope)  # noqa: S307 - the class's own annotation
                except Exception:
                    continue
        return out


def _check_choices(cfg: Any, where: str, path: str) -> None:
    """Check ``cfg``'s fields; ``path`` is its dotted place under the root config (``Root.field.``)."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        return
    hints = _hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        allowed = _choices(hints.get(f.name))
        if allowed is not None and value not in allowed:
            raise ConfigError(
                f"{where}: {path}{f.name} = {value!r} is not one of {', '.join(repr(a) for a in allowed)}"
            )
        _check_choices(value, where, f"{path}{f.name}.")


def load_config(
    schema: type[T],
    files: Sequence[str | Path] = (),
    overrides: Sequence[str] = (),
    sections: Mapping[str, str] | None = None,
) -> tuple[T, Any]:
    """Build a config of type ``schema`` from defaults, YAML files (in order) and dotlist overrides.

    Parameters
    ----------
    schema : dataclass type
        The run config.
    files : sequence of paths
        YAML files merged in order; a later file wins.
    overrides : sequence of str
        ``key=value`` strings (omegaconf dotlist), applied last.
    sections : mapping, optional
        ``{field: kind}`` for fields that hold component sections (``{name: ..., <options>}``); each is
        checked against the named component's config dataclass.

    Returns
    -------
    (config, resolved) : (schema instance, DictConfig)
        The typed config, and the resolved DictConfig to save next to the outputs.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    srcs = ConfigSources()
    base = OmegaConf.structured(schema)  # dataclass nodes reject unknown keys; dict-typed sections stay open
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise ConfigError(f"config file {str(p)!r} does not exist")
        try:
            y = OmegaConf.load(p)
        except Exception as exc:
            raise ConfigError(f"{p}: not valid YAML: {exc}") from exc
        if not isinstance(y, Mapping) and y is not None and not OmegaConf.is_dict(y):
            raise ConfigError(f"{p}: the top level must be a mapping of keys to values")
        srcs.add(str(p), y)
        try:
            base = OmegaConf.merge(base, y)
        except OmegaConfBaseException as exc:
            raise _omega_error(exc, str(p), schema.__name__, _fields(schema)) from exc
    if overrides:
        for o in overrides:
            if "=" not in o:
                raise ConfigError(f"command line: override {o!r} must look like key=value")
        try:
            dot = OmegaConf.from_dotlist(list(overrides))
        except OmegaConfBaseException as exc:
            raise ConfigError(f"command line: cannot parse overrides {list(overrides)}: {exc}") from exc
        srcs.add("command line", dot)
        try:
            base = OmegaConf.merge(base, dot)
        except OmegaConfBaseException as exc:
            raise _omega_error(exc, "command line", schema.__name__, _fields(schema)) from exc
    try:
        obj = OmegaConf.to_object(base)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", "?")
        raise ConfigError(f"{srcs.origin(str(key))}: {exc}") from exc
    check_choices(obj, ", ".join([*map(str, files), *(["command line"] if overrides else [])]) or "defaults")
    for field, kind in (sections or {}).items():
        section = getattr(obj, field)
        resolved = resolve_section(kind, section, where=lambda k, f=field: srcs.origin(f"{f}.{k}"))
        setattr(obj, field, resolved)
        options = dataclasses.asdict(resolved.config) if resolved.config is not None else {}
        from omegaconf import open_dict

        with open_dict(base):
            base[field] = {"name": resolved.name, **options}
    return obj, base


def resolve_section(kind: str, section: Any, where=lambda key: "config") -> dict:
    """Check a component section ``{name: ..., <options>}`` against the named component.

    Returns
    -------
    Choice
        The component name and its config dataclass instance (or ``None``).
    """

    if isinstance(section, str):
        section = {"name": section}
    if not isinstance(section, Mapping) or "name" not in section:
        raise ConfigError(
            f"{where('name')}: a {kind} section needs a 'name' key naming a registered component"
        )
    opts = {k: v for k, v in section.items() if k != "name"}
    try:
        comp = get_registry().get(kind, str(section["name"]))
    except ConfigError:
        raise
    except Exception as exc:
        from .errors import UnknownComponentError

        if isinstance(exc, UnknownComponentError):
            raise ConfigError(f"{where('name')}: {exc}") from exc
        raise
    cfg = component_config(comp, opts, where=where)
    return Choice(comp.name, cfg)


def component_config(comp, options: Any = None, where=lambda key: "config") -> Any:
    """Return the component's config dataclass instance with ``options`` (a mapping or instance) applied."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if comp.config is None:
        if options:
            keys = list(options) if isinstance(options, Mapping) else [type(options).__name__]
            raise ConfigError(
                f"{where(keys[0])}: {SINGULAR[comp.kind]} {comp.name!r} takes no options (got {keys})"
            )
        return None
    who = f"{SINGULAR[comp.kind]} {comp.name!r}"
    if options is None:
        return check_choices(comp.config(), who)
    if isinstance(options, comp.config):
        return check_choices(options, who)  # built in code: omegaconf has not seen it
    base = OmegaConf.structured(comp.config)
    OmegaConf.set_struct(base, True)
    if not isinstance(options, Mapping) and not OmegaConf.is_dict(options):
        raise ConfigError(
            f"{where('?')}: options for {comp.name!r} must be a mapping, got {type(options).__name__}"
        )
    valid = _fields(comp.config)
    for k in options:
        if k not in valid:
            raise ConfigError(
                f"{where(k)}: unknown key {k!r} for {SINGULAR[comp.kind]} {comp.name!r}; valid keys: {', '.join(valid)}"
            )
    try:
        merged = OmegaConf.to_object(OmegaConf.merge(base, options))
    except OmegaConfBaseException as exc:
        key = str(getattr(exc, "full_key", "?"))
        raise _omega_error(exc, where(key), who, valid) from exc
    return check_choices(merged, who)


def to_yaml(cfg: Any) -> str:
    """Render a dataclass instance/type or DictConfig as YAML."""
    from omegaconf import OmegaConf

    if isinstance(cfg, type) and dataclasses.is_dataclass(cfg):
        cfg = OmegaConf.structured(cfg)
    elif dataclasses.is_dataclass(cfg):
        cfg = OmegaConf.structured(cfg)
    return OmegaConf.to_yaml(cfg)


def save_resolved(cfg: Any, out_dir: str | Path, name: str = "config.yaml") -> Path:
    """Write the resolved config next to a run's outputs (atomically)."""
    from .files import atomic_write_text

    return atomic_write_text(Path(out_dir) / name, to_yaml(cfg))


def create(kind: str, name: str, config: Any = None) -> Any:
    """Build a component by name with its default config, or with ``config`` (a dataclass or mapping)."""
    from .plugins import component_trace

    comp = get_registry().get(kind, name)
    cfg = component_config(comp, config)
    trace = component_trace("create")  # INTERMASH_TRACE_PLUGINS=1: which factory built what
    trace.root.indent += 1
    try:
        trace(SINGULAR[comp.kind], comp.name, {"plugin": comp.plugin, "config": cfg})
        made = comp.factory(cfg)
        trace("finish", SINGULAR[comp.kind], comp.name, "-->", type(made).__name__)
    finally:
        trace.root.indent -= 1
    return made
