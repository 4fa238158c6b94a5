"""Reading a MANO model file without chumpy, with a restricted unpickler.

Accepted files: the official ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` (Python-2 pickles whose arrays are
chumpy objects) and ``.npz`` conversions with the same keys. The unpickler only allows NumPy arrays,
SciPy sparse matrices and chumpy array objects (read as plain arrays); anything else in the file is refused,
so loading never runs foreign code. MANO data is never shipped with intermash: get it from
https://mano.is.tue.mpg.de (licence required).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from intermash_core.errors import DataFormatError
from intermash_core.safe_pickle import NUMPY_ALLOWED, restricted_load

__all__ = ["REQUIRED_KEYS", "load_mano_model"]

REQUIRED_KEYS = ("v_template", "f", "J_regressor", "weights", "kintree_table", "shapedirs", "posedirs")


class _ChumpyArray:
    """Stands in for chumpy ``Ch`` objects: keeps only their array value."""

    def __init__(self, *args, **kwargs):
        self.x = None

    def __setstate__(self, state):
        if isinstance(state, dict):
            for k in ("x", "a", "_x"):
                if k in state and state[k] is not None:
                    self.x = np.asarray(state[k])
                    return
            arrays = [v for v in state.values() if isinstance(v, np.ndarray)]
            self.x = arrays[0] if arrays else None


_SPARSE = {
    ("scipy.sparse.csc", "csc_matrix"),
    ("scipy.sparse._csc", "csc_matrix"),
    ("scipy.sparse.csr", "csr_matrix"),
    ("scipy.sparse._csr", "csr_matrix"),
}


def _substitute(module, name):
    if module.startswith("chumpy"):
        return _ChumpyArray
    return None


def _arr(v):
    if isinstance(v, _ChumpyArray):
        return v.x
    if hasattr(v, "toarray"):
        return v.toarray()
    return np.asarray(v)


def load_mano_model(path: str | Path) -> dict[str, np.ndarray]:
    """Return the MANO arrays (float64 / int64) from a ``.pkl`` or ``.npz`` file.

    Keys: ``v_template`` (V, 3), ``f`` (F, 3), ``J_regressor`` (16, V), ``weights`` (V, 16),
    ``kintree_table`` (2, 16), ``shapedirs`` (V, 3, S), ``posedirs`` (V, 3, 135), and, when present,
    ``hands_components`` (45, 45) and ``hands_mean`` (45,).
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(
            f"MANO model file {str(path)!r} does not exist; download MANO_RIGHT.pkl from https://mano.is.tue.mpg.de "
            f"and set INTERMASH_MANO_MODEL or the 'model_path' option"
        )
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    else:
        try:
            with open(path, "rb") as f:
                raw = restricted_load(f, str(path), allowed=NUMPY_ALLOWED | _SPARSE, substitute=_substitute)
        except DataFormatError as exc:
            raise DataFormatError(f"{exc} (a MANO pickle holds only arrays)") from None
        if not isinstance(raw, dict):
            raise DataFormatError(f"{path}: a MANO pickle holds a dict, got {type(raw).__name__}")
    out: dict[str, np.ndarray] = {}
    for k in REQUIRED_KEYS:
        if k not in raw:
            raise DataFormatError(f"{path}: MANO field {k!r} is missing")
    for k, v in raw.items():
        if k in ("bs_style", "bs_type"):
            continue
        a = _arr(v)
        if a is None or not isinstance(a, np.ndarray) or a.dtype == object:
            continue
        out[k] = a
    V = out["v_template"].shape[0]
    checks = {
        "v_template": (V, 3),
        "weights": (V, None),
        "J_regressor": (None, V),
        "kintree_table": (2, None),
    }
    for k, shp in checks.items():
        a = out[k]
        if a.ndim != 2 or any(s is not None and s != d for s, d in zip(shp, a.shape)):
            raise DataFormatError(f"{path}: MANO field {k!r} has shape {a.shape}, expected {shp}")
    nj = out["kintree_table"].shape[1]
    if out["weights"].shape[1] != nj or out["J_regressor"].shape[0] != nj:
        raise DataFormatError(f"{path}: weights/J_regressor do not match the {nj} joints of kintree_table")
    if out["shapedirs"].shape[:2] != (V, 3):
        raise DataFormatError(
            f"{path}: MANO field 'shapedirs' has shape {out['shapedirs'].shape}, expected ({V}, 3, S)"
        )
    if out["posedirs"].shape != (V, 3, 9 * (nj - 1)):
        raise DataFormatError(
            f"{path}: MANO field 'posedirs' has shape {out['posedirs'].shape}, expected ({V}, 3, {9 * (nj - 1)})"
        )
    out["f"] = out["f"].astype(np.int64)
    out["kintree_table"] = out["kintree_table"].astype(np.int64)
    for k in out:
        if out[k].dtype.kind == "f":
            out[k] = out[k].astype(np.float64)
    return out
