"""The plugin manager: built lazily, filtered by environment, traceable.

Plugins are found through the ``intermash`` entry-point group; the built-in plugins use the same group
(see ``pyproject.toml``), so they have no shortcut a third-party plugin would lack.

Environment
-----------
``INTERMASH_LOAD_PLUGINS``
    Comma-separated entry-point names or distribution names. When set, only those plugins load
    (an empty string loads none). Unknown names raise :class:`~intermash_core.errors.PluginError`.
``INTERMASH_TRACE_PLUGINS``
    When ``1``, every hook call and its result is printed to stderr (pluggy's hook tracing, tag ``[hook]``):
    the CLI's ``register_commands`` call and the registry's ``register_*`` calls, one per implementing plugin.
    Inside each ``register_*`` call, every component the plugin registers (tag ``[register]``), and every
    component :func:`intermash_core.create` builds from a registered factory, with its plugin and config, and
    what the factory returned (tag ``[create]``, see :func:`component_trace`).
"""

from __future__ import annotations

import os
import sys
import threading
from importlib import metadata

import pluggy

from . import hookspecs
from .errors import PluginError

__all__ = [
    "ENTRY_POINT_GROUP",
    "get_plugin_manager",
    "reset_plugin_manager",
    "plugin_sources",
    "on_reset",
    "component_trace",
]

ENTRY_POINT_GROUP = "intermash"

_lock = threading.Lock()
_pm: pluggy.PluginManager | None = None
# plugin name -> (entry-point name, distribution name, distribution version)
_sources: dict[str, tuple[str, str, str]] = {}


def _entry_points() -> list[metadata.EntryPoint]:
    return sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: ep.name)


def _wanted(env: str | None, eps: list[metadata.EntryPoint]) -> set[str] | None:
    if env is None:
        return None
    names = {n.strip() for n in env.split(",") if n.strip()}
    known = {ep.name for ep in eps} | {ep.dist.name for ep in eps if ep.dist is not None}
    unknown = names - known
    if unknown:
        raise PluginError(
            f"INTERMASH_LOAD_PLUGINS names unknown plugins {sorted(unknown)}; "
            f"installed entry points / distributions: {sorted(known)}"
        )
    return names


def get_plugin_manager() -> pluggy.PluginManager:
    """Return the process-wide plugin manager, loading entry-point plugins on first use."""
    global _pm
    with _lock:
        if _pm is not None:
            return _pm
        pm = pluggy.PluginManager("intermash")
        pm.add_hookspecs(hookspecs)
        eps = _entry_points()
        wanted = _wanted(os.environ.get("INTERMASH_LOAD_PLUGINS"), eps)
        for ep in eps:
            dist = ep.dist.name if ep.dist is not None else "?"
            if wanted is not None and ep.name not in wanted and dist not in wanted:
                continue
            try:
                module = ep.load()
            except Exception as exc:  # a broken plugin must say which one it is
                raise PluginError(
                    f"plugin {ep.name!r} ({ep.value}, distribution {dist}) failed to import: {exc}"
                ) from exc
            if pm.is_registered(module):
                continue
            pm.register(module, name=ep.name)
            version = ep.dist.version if ep.dist is not None else "?"
            _sources[ep.name] = (ep.name, dist, version)
        pm.check_pending()
        if os.environ.get("INTERMASH_TRACE_PLUGINS") == "1":
            pm.trace.root.setwriter(lambda s: sys.stderr.write(s))
            pm.enable_tracing()
        _pm = pm
        return pm


_on_reset: list = []


def on_reset(callback) -> None:
    """Call ``callback()`` whenever the plugin manager is reset (the registry forgets its components)."""
    _on_reset.append(callback)


def reset_plugin_manager() -> None:
    """Forget the plugin manager (tests; after installing a plugin in-process)."""
    global _pm
    with _lock:
        _pm = None
        _sources.clear()
    for callback in _on_reset:
        callback()


def plugin_sources(plugin_name: str) -> tuple[str, str]:
    """Return ``(distribution, version)`` of a loaded plugin; ``("(in-process)", "")`` if registered by hand."""
    if plugin_name in _sources:
        _, dist, version = _sources[plugin_name]
        return dist, version
    return "(in-process)", ""


def component_trace(tag: str):
    """The plugin manager's tracer for component events (``"register"``, ``"create"``).

    It writes to the same stream, with the same indentation, as pluggy's hook trace, and only when
    ``INTERMASH_TRACE_PLUGINS=1`` switched that on; otherwise calling it does nothing.

    Parameters
    ----------
    tag : str
        The tag the lines carry (``[register]``, ``[create]``).

    Returns
    -------
    pluggy's ``TagTracerSub``
        Call it as ``trace(word, ..., {key: value})``: one line of the words, then one line per key.
    """
    return get_plugin_manager().trace.root.get(tag)
