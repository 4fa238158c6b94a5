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


def test_a_long_list_of_known_names_is_cut_but_the_close_match_is_still_offered():
    """A mesh folder of hundreds of files once gave an error line listing every one of them."""
    known = [f"obj_{i:03d}" for i in range(100)]
    msg = str(UnknownComponentError("object", "obj_0999", known))
    listed = msg.split("known objects: ", 1)[1].split(" and ", 1)[0].split(", ")
    assert listed == known[:40] and "and 60 more." in msg
    assert "Did you mean 'obj_099'" in msg  # the 100th name, not among those listed
    assert "and" not in str(UnknownComponentError("object", "x", known[:40])).split("known objects: ")[1]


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


def test_trace_switch_shows_every_component_registered_and_created(fresh_registry, monkeypatch, capsys):
    """With ``INTERMASH_TRACE_PLUGINS=1`` each component a ``register_*`` hook registers is traced once, with the
    plugin that registered it, and each :func:`create` is traced with its plugin, its config and what the
    factory returned."""
    monkeypatch.setenv("INTERMASH_TRACE_PLUGINS", "1")
    from intermash_core import create
    from intermash_core.cli import main
    from intermash_core.plugins import reset_plugin_manager
    from intermash_core.registry import KINDS, SINGULAR

    reset_plugin_manager()
    assert main(["plugins", "--json"]) == 0
    lines = capsys.readouterr().err.splitlines()
    seen = 0
    for kind in KINDS:
        for name, comp in get_registry().components(kind).items():
            head = f"{SINGULAR[kind]} {name} [register]"
            at = [i for i, line in enumerate(lines) if line.strip() == head]
            assert len(at) == 1, f"{head!r} traced {len(at)} times"
            assert lines[at[0] + 1].strip() == f"plugin: {comp.plugin}", lines[at[0] : at[0] + 2]
            seen += 1
    assert seen >= 10
    made = {
        ("hands", "allegro"): create("hands", "allegro", {"dtype": "float64"}),
        ("ik_solvers", "patch"): create("ik_solvers", "patch", {"iterations": 7}),
    }
    lines = capsys.readouterr().err.splitlines()
    for (kind, name), obj in made.items():
        head = f"{SINGULAR[kind]} {name} [create]"
        at = [i for i, line in enumerate(lines) if line.strip() == head]
        assert len(at) == 1, f"{head!r} traced {len(at)} times:\n" + "\n".join(lines)
        comp = get_registry().get(kind, name)
        assert lines[at[0] + 1].strip() == f"plugin: {comp.plugin}"
        assert lines[at[0] + 2].strip().startswith(f"config: {comp.config.__name__}(")
        finish = f"finish {SINGULAR[kind]} {name} --> {type(obj).__name__} [create]"
        assert finish in [line.strip() for line in lines[at[0] :]], lines[at[0] :]
    assert "iterations=7" in "\n".join(lines)


def test_core_import_is_light():
    import subprocess
    import sys

    code = "import intermash_core, sys; bad=[m for m in ('torch','sapien','lightning') if m in sys.modules]; print(bad)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "[]"
