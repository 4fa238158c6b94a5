"""Plugin manager and registries: attribution, unknown and duplicate names, env filter, trace."""

from __future__ import annotations

import dataclasses

import pytest

from intermash_core import hookimpl
from intermash_core.errors import DuplicateComponentError, PluginError, UnknownComponentError
from intermash_core.plugins import get_plugin_manager
from intermash_core.registry import get_registry


@dataclasses.dataclass
class _Cfg:
    size: int = 3


class _Plugin:
    @staticmethod
    @hookimpl
    def register_evaluators(register):
        register("throwaway", lambda cfg: ("made", cfg.size), config=_Cfg, description="test evaluator")


class _Dup:
    @staticmethod
    @hookimpl
    def register_hands(register):
        register("allegro", lambda cfg: None)


def _with(plugin, name):
    pm = get_plugin_manager()
    pm.register(plugin, name=name)
    from intermash_core.registry import reset_registry

    reset_registry()
    return pm


def test_builtin_components_are_attributed(fresh_registry):
    reg = get_registry()
    hands = reg.components("hands")
    assert {"allegro", "shadow", "barrett", "human", "allegro_left"} <= set(hands)
    assert hands["allegro"].plugin == "hands" and hands["allegro"].distribution == "intermash"


def test_hook_register_evaluators_registers_and_creates(fresh_registry):
    from intermash_core import create

    pm = _with(_Plugin, "throwaway-plugin")
    try:
        comp = get_registry().get("evaluators", "throwaway")
        assert comp.plugin == "throwaway-plugin" and comp.config is _Cfg
        assert create("evaluators", "throwaway", {"size": 5}) == ("made", 5)
    finally:
        pm.unregister(name="throwaway-plugin")


def test_unknown_name_lists_known(fresh_registry):
    with pytest.raises(UnknownComponentError) as e:
        get_registry().get("hands", "alegro")
    msg = str(e.value)
    assert "'alegro'" in msg and "allegro" in msg and "shadow" in msg and "Did you mean 'allegro'" in msg


def test_duplicate_name_names_both_sources(fresh_registry):
    pm = _with(_Dup, "dup-plugin")
    try:
        with pytest.raises(DuplicateComponentError) as e:
            get_registry().components("hands")
        assert "dup-plugin" in str(e.value) and "'hands'" in str(e.value)
    finally:
        pm.unregister(name="dup-plugin")


def test_env_filter_limits_plugins(fresh_registry, monkeypatch):
    monkeypatch.setenv("INTERMASH_LOAD_PLUGINS", "mano")
    from intermash_core.plugins import reset_plugin_manager

    reset_plugin_manager()
    assert get_registry().names("hands") == ["mano"]
    monkeypatch.setenv("INTERMASH_LOAD_PLUGINS", "no-such-plugin")
    reset_plugin_manager()
    with pytest.raises(PluginError, match="no-such-plugin"):
        get_registry()


def test_trace_switch_prints_hook_calls(fresh_registry, monkeypatch, capsys):
    """``INTERMASH_TRACE_PLUGINS=1`` traces the hook calls the registry and the CLI really make.

    ``intermash plugins`` builds the parser (``register_commands``) and collects every kind (each
    ``register_*`` hook, the hands plugin's through ``register_hand_dirs``); the registry calls each plugin's
    implementation on its own, and each of those calls must reach the trace.
    """
    monkeypatch.setenv("INTERMASH_TRACE_PLUGINS", "1")
    from intermash_core.cli import main
    from intermash_core.plugins import reset_plugin_manager
    from intermash_core.registry import KINDS

    reset_plugin_manager()
    assert main(["plugins", "--json"]) == 0
    err = capsys.readouterr().err
    pm = get_plugin_manager()
    for hook_name in [*KINDS.values(), "register_hand_dirs", "register_commands"]:
        calls = err.count(f"{hook_name} [hook]")
        impls = len(getattr(pm.hook, hook_name).get_hookimpls())
        expected = 1 if hook_name == "register_commands" else impls  # one call, or one per plugin
        assert impls and calls == expected, f"{hook_name}: {calls} traced calls, expected {expected}\n{err}"
        assert f"finish {hook_name} -->" in err, err


def test_core_import_is_light():
    import subprocess
    import sys

    code = "import intermash_core, sys; bad=[m for m in ('torch','sapien','lightning') if m in sys.modules]; print(bad)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "[]"
