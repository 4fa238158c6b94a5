"""The floating dtypes a component accepts in its ``dtype`` option, parsed in one place.

Every hand, representation and solver computes in float32 or float64; a config's ``dtype`` is one of the names
in :data:`DTYPE_NAMES` (or a ``torch.float32`` / ``torch.float64`` object). Anything else, ``float16``
included, is a :class:`~intermash_core.errors.ConfigError` that names the component and the accepted values.
torch is imported when a dtype is parsed, not when this module is.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    import torch

__all__ = ["DTYPE_NAMES", "torch_dtype"]

#: accepted names -> the canonical name of the torch dtype they mean
DTYPE_NAMES: dict[str, str] = {
    "float32": "float32",
    "float64": "float64",
    "float": "float32",
    "double": "float64",
}


def torch_dtype(value: Any, where: str) -> torch.dtype:
    """The torch dtype a ``dtype`` option names.

    Parameters
    ----------
    value : str or torch.dtype
        ``"float32"``, ``"float64"`` (or their aliases ``"float"``, ``"double"``), ``torch.float32`` or
        ``torch.float64``.
    where : str
        What the option belongs to, for the error (e.g. ``"representation 'bps'"``).

    Returns
    -------
    torch.dtype
        ``torch.float32`` or ``torch.float64``.

    Raises
    ------
    ConfigError
        Any other value (``"float16"``, ``torch.bfloat16``, ``"f32"``, ...).
    """
    import torch

    if isinstance(value, torch.dtype):
        if value in (torch.float32, torch.float64):
            return value
    elif isinstance(value, str) and value in DTYPE_NAMES:
        return getattr(torch, DTYPE_NAMES[value])
    raise ConfigError(f"{where}: dtype must be float32 or float64, got {value!r}")
