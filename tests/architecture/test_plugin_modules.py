"""A plugin's ``plugin.py`` holds its hooks (and the factories they register), never command code: parsers,
handlers and printing live in the plugin's ``cli.py``."""

from __future__ import annotations

import ast
from pathlib import Path

PLUGINS = Path(__file__).resolve().parents[2] / "plugins"
COMMAND_CALLS = {"add_argument", "add_parser", "set_defaults", "print"}


def command_code(path: Path) -> list[str]:
    """``file:line what`` for each command handler (``_cmd_*``) or parser / print call in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name.startswith("_cmd"):
            out.append(f"{path}:{node.lineno} defines the command handler {node.name}")
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in COMMAND_CALLS:
                out.append(f"{path}:{node.lineno} calls {name}")
    return out


def test_plugin_modules_hold_hooks_only():
    files = sorted(PLUGINS.glob("intermash_*/plugin.py"))
    assert len(files) >= 14
    bad = [line for f in files for line in command_code(f)]
    assert not bad, "command code in plugin.py (move it to the plugin's cli.py):\n" + "\n".join(bad)
