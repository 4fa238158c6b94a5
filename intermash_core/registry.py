"""Registries of named components, filled from the ``register_*`` hooks.

A component is a factory plus its typed config dataclass, attributed to the plugin (and distribution)
that registered it. Looking up an unknown name raises
:class:`~intermash_core.errors.UnknownComponentError` with the known names; registering a name twice raises
:class:`~intermash_core.errors.DuplicateComponentError` with both sources.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import plugins
from .errors import DuplicateComponentError, PluginError, UnknownComponentError

__all__ = ["KINDS", "SINGULAR", "Component", "Registry", "get_registry", "reset_registry"]

#: kind (as used in configs and ``intermash plugins``) -> hook name
KINDS: dict[str, str] = {
    "hands": "register_hands",
    "representations": "register_representations",
    "generators": "register_generators",
    "evaluators": "register_evaluators",
    "object_sets": "register_object_sets",
    "grasp_formats": "register_grasp_formats",
    "ik_solvers": "register_ik_solvers",
}

#: kind -> its singular name in messages ("hand", "object set", ...): the one table every message uses
SINGULAR = {
    "hands": "hand",
    "representations": "representation",
    "generators": "generator",
    "evaluators": "evaluator",
    "object_sets": "object set",
    "grasp_formats": "grasp format",
    "ik_solvers": "IK solver",
}


@dataclasses.dataclass(frozen=True)
class Component:
    """One registered component.

    Attributes
    ----------
    kind, name : str
        Where it is registered (``"hands"``, ``"allegro"``).
    factory : callable
        ``factory(config) -> instance``.
    config : type or None
        The component's config dataclass (an omegaconf structured config); ``None`` means no options.
    plugin, distribution : str
        Who registered it.
    description : str
        One line for ``intermash plugins``.
    """

    kind: str
    name: str
    factory: Callable[[Any], Any]
    config: type | None
    plugin: str
    distribution: str
    description: str = ""

    def default_config(self) -> Any:
        """Return a fresh default config instance (or ``None``)."""
        return self.config() if self.config is not None else None


class Registry:
    """All components of all kinds, plus the registered hand directories."""

    def __init__(self, pm):
        self._pm = pm
        self._kinds: dict[str, dict[str, Component]] = {}
        self._hand_dirs: list[tuple[Path, str]] | None = None

    # -- building ------------------------------------------------------------------------------------
    def _collect(self, kind: str) -> dict[str, Component]:
        hook = getattr(self._pm.hook, KINDS[kind])
        found: dict[str, Component] = {}
        trace = plugins.component_trace("register")
        # Call each implementation with a register callback bound to that plugin, so every component
        # is attributed to the plugin that registered it.
        for impl in reversed(hook.get_hookimpls()):
            plugin_name = self._pm.get_name(impl.plugin) or repr(impl.plugin)
            dist, _ = plugins.plugin_sources(plugin_name)

            def register(name, factory, config=None, description="", _p=plugin_name, _d=dist):
                if not isinstance(name, str) or not name:
                    raise PluginError(
                        f"plugin {_p!r} registered a {SINGULAR[kind]} with an invalid name {name!r}"
                    )
                if config is not None and not dataclasses.is_dataclass(config):
                    raise PluginError(
                        f"plugin {_p!r}: config for {SINGULAR[kind]} {name!r} must be a dataclass type"
                    )
                if name in found:
                    prev = found[name]
                    raise DuplicateComponentError(
                        SINGULAR[kind],
                        name,
                        f"plugin {prev.plugin!r} ({prev.distribution})",
                        f"plugin {_p!r} ({_d})",
                    )
                found[name] = Component(kind, name, factory, config, _p, _d, description)
                trace.root.indent += 1  # under the plugin's register_* hook call
                trace(SINGULAR[kind], name, {"plugin": _p, "config": getattr(config, "__name__", None)})
                trace.root.indent -= 1

            _call_impl(self._pm, KINDS[kind], impl, register=register)
        return found

    def components(self, kind: str) -> dict[str, Component]:
        """Return ``{name: Component}`` for one kind (built on first use)."""
        if kind not in KINDS:
            raise UnknownComponentError("component kind", kind, list(KINDS))
        if kind not in self._kinds:
            self._kinds[kind] = self._collect(kind)
        return self._kinds[kind]

    def get(self, kind: str, name: str) -> Component:
        """Return one component; an unknown name raises with the list of known names."""
        comps = self.components(kind)
        if name not in comps:
            raise UnknownComponentError(SINGULAR[kind], name, list(comps))
        return comps[name]

    def names(self, kind: str) -> list[str]:
        return sorted(self.components(kind))

    def hand_dirs(self) -> list[tuple[Path, str]]:
        """Return ``[(directory, plugin)]`` from ``register_hand_dirs`` plus ``INTERMASH_HAND_DIRS``.

        ``INTERMASH_HAND_DIRS`` is a ``os.pathsep``-separated list of directories holding user hands.
        """
        import os

        if self._hand_dirs is None:
            dirs: list[tuple[Path, str]] = []
            for impl in reversed(self._pm.hook.register_hand_dirs.get_hookimpls()):
                plugin_name = self._pm.get_name(impl.plugin) or repr(impl.plugin)
                _call_impl(
                    self._pm,
                    "register_hand_dirs",
                    impl,
                    register=lambda p, _n=plugin_name: dirs.append((Path(p), _n)),
                )
            for p in os.environ.get("INTERMASH_HAND_DIRS", "").split(os.pathsep):
                if p.strip():
                    dirs.append((Path(p).expanduser(), "INTERMASH_HAND_DIRS"))
            seen, unique = set(), []
            for d, n in dirs:
                key = d.resolve() if d.exists() else d
                if key not in seen:
                    seen.add(key)
                    unique.append((d, n))
            self._hand_dirs = unique
        return self._hand_dirs


def _call_impl(pm, hook_name: str, impl, **kwargs) -> None:
    """Call one plugin's implementation of ``hook_name`` through pluggy's hook call path.

    The registry calls each plugin's implementation on its own (with a ``register`` callback bound to that
    plugin); going through :meth:`pluggy.PluginManager.subset_hook_caller`, not ``impl.function``, keeps the
    call visible to pluggy's hook-call monitoring, so ``INTERMASH_TRACE_PLUGINS=1`` traces it.
    """
    others = [p for p in pm.get_plugins() if p is not impl.plugin]
    pm.subset_hook_caller(hook_name, remove_plugins=others)(**kwargs)


_lock = threading.Lock()
_registry: Registry | None = None


def get_registry() -> Registry:
    """Return the process-wide registry (loads plugins on first use)."""
    global _registry
    with _lock:
        if _registry is None:
            _registry = Registry(plugins.get_plugin_manager())
        return _registry


def reset_registry() -> None:
    """Forget all collected components (they are collected again on next use)."""
    global _registry
    with _lock:
        _registry = None


plugins.on_reset(reset_registry)  # a new plugin manager means new components
