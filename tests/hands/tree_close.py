"""Comparing derived data (parsed manifests) across machines: floats within a tolerance, everything else exact."""

from __future__ import annotations


def assert_tree_close(a, b, path: str = "", atol: float = 1e-9) -> None:
    """``a`` and ``b`` (parsed YAML) have the same structure, strings and integers, and floats within ``atol``."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_tree_close(a[k], b[k], f"{path}.{k}", atol)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_tree_close(x, y, f"{path}[{i}]", atol)
    elif isinstance(a, float) or isinstance(b, float):
        assert abs(a - b) <= atol, f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"
