"""Restricted unpickling for public formats that are pickles (never executes foreign code).

Only the classes in an explicit allowlist can be created; anything else raises
:class:`~intermash_core.errors.DataFormatError` naming the class.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Callable
from pathlib import Path

from .errors import DataFormatError

__all__ = ["NUMPY_ALLOWED", "restricted_load", "load_npy_pickle"]

#: what NumPy arrays, scalars and plain containers need
NUMPY_ALLOWED = frozenset({
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("copy_reg", "_reconstructor"), ("copyreg", "_reconstructor"),
    ("__builtin__", "object"), ("builtins", "object"), ("_codecs", "encode"),
    ("collections", "OrderedDict"),
})  # fmt: skip


class _Unpickler(pickle.Unpickler):
    def __init__(self, f, allowed, substitute, where, **kw):
        super().__init__(f, **kw)
        self._allowed, self._substitute, self._where = allowed, substitute, where

    def find_class(self, module, name):
        if self._substitute is not None:
            sub = self._substitute(module, name)
            if sub is not None:
                return sub
        if (module, name) in self._allowed:
            import importlib

            mod = importlib.import_module(
                {"copy_reg": "copyreg", "__builtin__": "builtins"}.get(module, module)
            )
            return getattr(mod, name)
        raise DataFormatError(
            f"{self._where}: the pickle refers to {module}.{name}, which is not allowed "
            f"(only arrays and plain containers are read)"
        )


def restricted_load(
    f, where: str, allowed=NUMPY_ALLOWED, substitute: Callable | None = None, encoding="latin1"
):
    """Unpickle ``f`` (a binary file object) allowing only ``allowed`` ``(module, name)`` classes."""
    try:
        return _Unpickler(f, allowed, substitute, where, encoding=encoding).load()
    except DataFormatError:
        raise
    except (pickle.UnpicklingError, EOFError, AttributeError, ValueError, TypeError, IndexError) as exc:
        raise DataFormatError(f"{where}: not a readable pickle ({exc})") from None


def load_npy_pickle(path: str | Path):
    """Read a ``.npy`` file holding an object array (a pickle inside) with the restricted unpickler."""
    import numpy as np
    from numpy.lib import format as npf

    path = Path(path)
    with open(path, "rb") as f:
        try:
            version = npf.read_magic(f)
            reader = npf.read_array_header_1_0 if version == (1, 0) else npf.read_array_header_2_0
            shape, fortran, dtype = reader(f)
        except ValueError as exc:
            raise DataFormatError(f"{path}: not a .npy file ({exc})") from None
        if dtype.hasobject:
            arr = restricted_load(io.BytesIO(f.read()), str(path))
            return np.asarray(arr)
    return np.load(path, allow_pickle=False)
