"""Meta-tests: every hook is documented in docs/hooks.md with its exact signature, and has a test."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

from intermash_core import hookspecs

DOCS = Path(__file__).resolve().parents[1] / "docs" / "hooks.md"


def _hooks():
    return {n: f for n, f in vars(hookspecs).items() if inspect.isfunction(f) and n.startswith("register_")}


def test_every_hook_is_documented_with_its_signature():
    text = DOCS.read_text()
    for name, fn in _hooks().items():
        sig = f"{name}{inspect.signature(fn)}"
        assert re.search(rf"^##+ `{re.escape(sig)}`", text, re.M), f"docs/hooks.md lacks a heading `{sig}`"


def test_every_hook_has_a_test():
    tests = (Path(__file__).parent / "core" / "test_hooks.py").read_text()
    for name in _hooks():
        assert f"def test_hook_{name}(" in tests, f"no test_hook_{name} in tests/core/test_hooks.py"


def test_hookspecs_have_docstrings_and_no_bodies():
    for name, fn in _hooks().items():
        assert fn.__doc__ and fn.__doc__.strip(), f"hook {name} has no docstring"
        src = inspect.getsource(fn)
        body = src.split('"""')[-1].strip()
        assert body == "", f"hook {name} has a body"
