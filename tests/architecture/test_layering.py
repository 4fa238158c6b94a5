"""The layering rule: plugins talk through the core only (core <- plugins; a plugin never imports another)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PLUGINS = REPO / "plugins"
#: data packages every plugin may read (no code): the built-in hands
SHARED_DATA = {"intermash_builtin_hands"}


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def cross_plugin_imports(root: Path = PLUGINS) -> list[str]:
    """``file:line imports other.module`` for every import of another plugin's modules."""
    own_names = {p.name for p in root.iterdir() if (p / "__init__.py").is_file()}
    bad = []
    for pkg in sorted(own_names):
        for f in sorted((root / pkg).rglob("*.py")):
            for line, mod in _imports(f):
                top = mod.split(".")[0]
                if top in own_names and top != pkg and top not in SHARED_DATA:
                    bad.append(f"{f.relative_to(REPO)}:{line} imports {mod}")
    return bad


def test_no_plugin_imports_another_plugins_modules():
    bad = cross_plugin_imports()
    assert not bad, "plugins must talk through intermash_core (registry, interfaces):\n" + "\n".join(bad)


def test_the_core_imports_no_plugin():
    own_names = {p.name for p in PLUGINS.iterdir() if (p / "__init__.py").is_file()}
    bad = [
        f"{f.relative_to(REPO)}:{line} imports {mod}"
        for f in sorted((REPO / "intermash_core").rglob("*.py"))
        for line, mod in _imports(f)
        if mod.split(".")[0] in own_names
    ]
    assert not bad, "\n".join(bad)


def test_the_rule_catches_a_cross_import(tmp_path):
    """The checker itself: a plugin that imports another plugin's module is reported with its line."""
    for name, body in {"a_plugin": "from b_plugin.internals import helper\n", "b_plugin": "x = 1\n"}.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("")
        (tmp_path / name / "mod.py").write_text(body)
    global REPO
    old, REPO = REPO, tmp_path
    try:
        assert cross_plugin_imports(tmp_path) == ["a_plugin/mod.py:1 imports b_plugin.internals"]
    finally:
        REPO = old
