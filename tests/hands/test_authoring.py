"""``scripts/author_builtin_hands.py`` still produces ``hands/`` byte for byte (URDFs, meshes, manifests)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from intermash_hands.registry import builtin_hands_dir

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "author_builtin_hands.py"


def _script():
    sys.path.insert(
        0, str(SCRIPT.parent)
    )  # as `python scripts/author_builtin_hands.py` has it (hand_authoring/)
    spec = importlib.util.spec_from_file_location("author_builtin_hands", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_authoring_script_reproduces_the_builtin_hands(tmp_path, capsys):
    assert _script().main(["--out", str(tmp_path)]) == 0
    ours, shipped = _files(tmp_path), _files(builtin_hands_dir())
    shipped = {k: v for k, v in shipped.items() if "/" in k and not k.startswith("__")}  # hand folders only
    assert sorted(ours) == sorted(shipped)
    differ = [k for k in ours if ours[k] != shipped[k]]
    assert not differ, f"regenerated files differ from hands/: {differ[:10]}"
