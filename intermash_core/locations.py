"""Where the project's data lives outside the code: each location is an environment value, with one rule for
the defaults.

* ``project``: ``INTERMASH_PROJECT_DIR``, default the source checkout the package runs from;
* ``dataset``: ``INTERMASH_DATASET``, default ``<project>/data/intermash-synth-v1`` (``make data``);
* ``checkpoint``: ``INTERMASH_CHECKPOINT``, default ``<project>/data/checkpoints/intermash-dit-cpu/model.ckpt``;
* ``assets``: ``INTERMASH_SHARED_ASSETS``, no default (the reference assets live outside the repository).

No library module computes a data path from its own ``__file__``; they ask :func:`location`. A location with
neither a value nor a default (``assets`` unset, or a package installed outside a checkout) is a
:class:`~intermash_core.errors.UsageError` naming the environment value to set.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import UsageError

__all__ = ["LOCATIONS", "location", "project_dir"]

#: name -> (environment value, path below the project folder or None, what it is)
LOCATIONS: dict[str, tuple[str, str | None, str]] = {
    "dataset": ("INTERMASH_DATASET", "data/intermash-synth-v1", "the shipped dataset (make data builds it)"),
    "checkpoint": (
        "INTERMASH_CHECKPOINT",
        "data/checkpoints/intermash-dit-cpu/model.ckpt",
        "the shipped generator checkpoint",
    ),
    "assets": (
        "INTERMASH_SHARED_ASSETS",
        None,
        "the reference assets (real robot hands, DexGraspNet samples)",
    ),
}


def project_dir() -> Path:
    """The project folder: ``INTERMASH_PROJECT_DIR``, else the source checkout holding this package (the folder
    with ``pyproject.toml`` above ``intermash_core``).

    Raises
    ------
    UsageError
        Neither is there (e.g. a package installed from a wheel).
    """
    env = os.environ.get("INTERMASH_PROJECT_DIR")
    if env:
        return Path(env).expanduser()
    here = Path(__file__).resolve().parents[1]
    if (here / "pyproject.toml").is_file():
        return here
    raise UsageError(
        f"intermash does not run from its source checkout ({here} has no pyproject.toml); set "
        "INTERMASH_PROJECT_DIR to the checkout, or the environment value of the location you need"
    )


def location(name: str, needed_by: str = "") -> Path:
    """The path of location ``name`` (:data:`LOCATIONS`): its environment value, else its default.

    The path need not exist; callers check (and say what makes it).

    Raises
    ------
    UsageError
        ``name`` is not a location, or it has neither a value nor a default; the message names the
        environment value and ``needed_by``.
    """
    if name not in LOCATIONS:
        raise UsageError(f"unknown location {name!r}; known: {', '.join(LOCATIONS)}")
    env, default, what = LOCATIONS[name]
    value = os.environ.get(env)
    if value:
        return Path(value).expanduser()
    if default is None:
        by = f"{needed_by} needs " if needed_by else "this needs "
        raise UsageError(f"{by}{what}: set {env} to its folder")
    return project_dir() / default
