"""One test per hook (meta-test in test_hookspecs.py): a throwaway plugin implements it, the core sees it."""

from __future__ import annotations

import dataclasses

import pytest

from intermash_core import hookimpl
from intermash_core.plugins import get_plugin_manager
from intermash_core.registry import get_registry, reset_registry


@dataclasses.dataclass
class _Opts:
    value: float = 1.0


def _register(plugin, name):
    get_plugin_manager().register(plugin, name=name)
    reset_registry()


@pytest.fixture
def plugin_slot(fresh_registry):
    names = []

    def add(plugin, name):
        _register(plugin, name)
        names.append(name)

    yield add
    for n in names:
        get_plugin_manager().unregister(name=n)


def _component_plugin(hook):
    def impl(register):
        register(f"via_{hook}", lambda cfg: cfg.value * 2, config=_Opts, description=hook)

    impl.__name__ = hook
    return type("P", (), {hook: staticmethod(hookimpl(impl))})


def _check_component(plugin_slot, kind, hook):
    plugin_slot(_component_plugin(hook), f"p-{hook}")
    comp = get_registry().get(kind, f"via_{hook}")
    assert comp.plugin == f"p-{hook}" and comp.description == hook
    from intermash_core import create

    assert create(kind, f"via_{hook}", {"value": 2.5}) == 5.0


def test_hook_register_hands(plugin_slot):
    _check_component(plugin_slot, "hands", "register_hands")


def test_hook_register_representations(plugin_slot):
    _check_component(plugin_slot, "representations", "register_representations")


def test_hook_register_generators(plugin_slot):
    _check_component(plugin_slot, "generators", "register_generators")


def test_hook_register_evaluators(plugin_slot):
    _check_component(plugin_slot, "evaluators", "register_evaluators")


def test_hook_register_object_sets(plugin_slot):
    _check_component(plugin_slot, "object_sets", "register_object_sets")


def test_hook_register_grasp_formats(plugin_slot):
    _check_component(plugin_slot, "grasp_formats", "register_grasp_formats")


def test_hook_register_ik_solvers(plugin_slot):
    _check_component(plugin_slot, "ik_solvers", "register_ik_solvers")


def test_hook_register_hand_dirs(plugin_slot, tmp_path):
    import shutil

    from intermash_hands.registry import builtin_hands_dir

    src = builtin_hands_dir() / "barrett"
    dst = tmp_path / "extra" / "barrett_copy"
    shutil.copytree(src, dst)
    text = (dst / "hand.yaml").read_text().replace("name: barrett", "name: barrett_copy", 1)
    (dst / "hand.yaml").write_text(text)

    class P:
        @staticmethod
        @hookimpl
        def register_hand_dirs(register):
            register(tmp_path / "extra")

    plugin_slot(P, "p-hand-dirs")
    assert (tmp_path / "extra", "p-hand-dirs") in get_registry().hand_dirs()
    assert "barrett_copy" in get_registry().names("hands")


def test_hook_register_commands(plugin_slot, capsys):
    from intermash_core.cli import main

    class P:
        @staticmethod
        @hookimpl
        def register_commands(subparsers):
            p = subparsers.add_parser("hello-test", help="say hello")
            p.add_argument("--who", default="world")
            p.set_defaults(func=lambda args: print(f"hello {args.who}") or 0)

    plugin_slot(P, "p-commands")
    assert main(["hello-test", "--who", "hands"]) == 0
    assert "hello hands" in capsys.readouterr().out
