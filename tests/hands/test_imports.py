"""The hand plugins' modules import as a DAG, with no cycle hidden behind a function-level import.

Only the entry modules (``plugin``: registration; ``cli``: the parser is built for every command) defer
imports into functions, and only to stay cheap (torch); even counting those, there is no cycle. Each module
also imports on its own, first, into an interpreter that has none of the package loaded.
"""

from __future__ import annotations

import ast
import graphlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGES = ("intermash_hands", "intermash_mano")
#: modules that may import lazily (start-up cost), never to hide a cycle
ENTRY_MODULES = {"plugin", "cli"}


def _folder(pkg: str) -> Path:
    return Path(importlib.util.find_spec(pkg).submodule_search_locations[0])


def _modules(pkg: str) -> list[str]:
    return sorted(p.stem for p in _folder(pkg).glob("*.py") if p.stem != "__init__")


class _Imports(ast.NodeVisitor):
    """Intra-package imports of one module: ``(imported module, line, inside a function)``."""

    def __init__(self, pkg: str, modules: set[str]):
        self.pkg, self.modules, self.depth, self.found = pkg, modules, 0, []

    def _function(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_ImportFrom(self, node):
        if node.level == 1:
            targets = [node.module] if node.module else [a.name for a in node.names]
        elif node.level == 0 and node.module and node.module.split(".")[0] == self.pkg:
            parts = node.module.split(".")
            targets = [parts[1]] if len(parts) > 1 else [a.name for a in node.names]
        else:
            targets = []
        for t in targets:
            if t.split(".")[0] in self.modules:
                self.found.append((t.split(".")[0], node.lineno, self.depth > 0))

    def visit_Import(self, node):
        for a in node.names:
            parts = a.name.split(".")
            if parts[0] == self.pkg and len(parts) > 1 and parts[1] in self.modules:
                self.found.append((parts[1], node.lineno, self.depth > 0))


def _imports(pkg: str) -> dict[str, list[tuple[str, int, bool]]]:
    mods = set(_modules(pkg))
    out = {}
    for m in mods:
        v = _Imports(pkg, mods)
        v.visit(ast.parse((_folder(pkg) / f"{m}.py").read_text()))
        out[m] = v.found
    return out


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_function_level_imports_outside_the_entry_modules(pkg):
    lazy = [
        f"{m}.py:{line} imports .{t}"
        for m, found in _imports(pkg).items()
        if m not in ENTRY_MODULES
        for t, line, in_function in found
        if in_function
    ]
    assert not lazy, f"{pkg}: function-level imports {lazy}; import at module level (the graph is a DAG)"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_module_imports_form_a_dag(pkg):
    graph = {m: {t for t, _, _ in found} for m, found in _imports(pkg).items()}  # lazy imports included
    try:
        order = list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"{pkg}: import cycle {exc.args[1]}")
    assert set(order) == set(graph)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_each_module_imports_first(pkg):
    code = (
        "import importlib, sys\n"
        f"pkg = {pkg!r}\n"
        f"for m in {_modules(pkg)!r}:\n"
        "    for k in [k for k in sys.modules if k == pkg or k.startswith(pkg + '.')]:\n"
        "        del sys.modules[k]\n"
        "    importlib.import_module(f'{pkg}.{m}')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]


def test_building_a_hand_starts_no_opengl_probe_and_leaves_the_environment_alone():
    # pytorch-kinematics imports MuJoCo, whose OpenGL lookup starts a Python subprocess (glfw) in every process
    # that builds a hand; kinematics_backend imports it with MuJoCo's GL disabled and restores the environment
    code = (
        "import os, sys; from intermash_core import create; h = create('hands', 'barrett'); "
        "print('glfw' in sys.modules, 'mujoco' in sys.modules, 'MUJOCO_GL' in os.environ)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["False", "True", "False"], r.stdout
