"""Object sets and grasp dataset formats."""

from __future__ import annotations

import abc
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ..types import GraspBatch, ObjectMesh

__all__ = ["ObjectSet", "GraspFormat", "PATH_OBJECT_SET", "resolve_object_set", "object_set_reference"]

#: the registered object set that opens a mesh file or folder given as a path (its config has a ``path`` field)
PATH_OBJECT_SET = "mesh_folder"


class ObjectSet(Mapping):
    """A named collection of objects: a read-only mapping ``id -> ObjectMesh`` with a fixed split."""

    name: str

    @abc.abstractmethod
    def ids(self, split: str | None = None) -> list[str]:
        """Object ids, optionally only those of ``split`` (``"train"`` or ``"test"``), in a fixed order."""

    @abc.abstractmethod
    def get_object(self, object_id: str) -> ObjectMesh:
        """Return one object (centred, metres). Unknown ids raise with the known ids."""

    def split_of(self, object_id: str) -> str:
        return "test" if object_id in set(self.ids("test")) else "train"

    def reference(self) -> dict:
        """``{"set": name, "options": {...}}``: what derived files store so :func:`resolve_object_set` reopens
        this set (the options are the set's config as a plain mapping, ``None`` without a config)."""
        import dataclasses

        cfg = getattr(self, "cfg", None)
        options = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else None
        return {"set": self.name, "options": options}

    # Mapping protocol
    def __getitem__(self, key: str) -> ObjectMesh:
        return self.get_object(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self.ids())

    def __len__(self) -> int:
        return len(self.ids())


class GraspFormat(abc.ABC):
    """Reads and writes one public grasp dataset format."""

    name: str
    #: one line saying what the format is and whether loading it unpickles
    description: str = ""

    @abc.abstractmethod
    def read(self, path: Path, **options: Any) -> list[GraspBatch]:
        """Read ``path`` into grasp batches (one per hand)."""

    @abc.abstractmethod
    def write(self, batches: list[GraspBatch], path: Path, **options: Any) -> Path:
        """Write batches in this format; returns the written path."""


def resolve_object_set(spec: str | None = None, meta: Mapping[str, Any] | None = None) -> ObjectSet:
    """Open the object set a command or a file refers to.

    Parameters
    ----------
    spec : str, optional
        A registered object-set name, or the path of a mesh file or folder (opened by the
        :data:`PATH_OBJECT_SET` set, keeping the mesh-folder options stored in ``meta``, e.g. ``centre: false``).
    meta : mapping, optional
        A grasp or token file's metadata; its ``objects`` entry (``{"set", "options"}``, written by
        :meth:`ObjectSet.reference`) is used when ``spec`` is empty. Without either, the built-in
        ``primitives`` set.

    Raises
    ------
    UsageError
        ``spec`` is neither a registered set nor an existing path (the message says which it looked like).
    """
    from ..config import create
    from ..errors import UsageError
    from ..registry import get_registry

    meta = meta or {}
    stored = meta.get("objects") if isinstance(meta.get("objects"), Mapping) else None
    if spec:
        names = get_registry().names("object_sets")
        if spec in names:
            return create("object_sets", spec)
        p = Path(spec).expanduser()
        if p.exists():
            opts = (
                dict(stored.get("options") or {}) if stored and stored.get("set") == PATH_OBJECT_SET else {}
            )
            return create("object_sets", PATH_OBJECT_SET, {**opts, "path": str(p.resolve())})
        looks_like_path = any(c in spec for c in "/\\.") or spec.startswith("~")
        if looks_like_path:
            raise UsageError(f"objects: the path {spec!r} does not exist (give a mesh file or folder)")
        from ..errors import UnknownComponentError

        raise UnknownComponentError("object set", spec, names + ["<a mesh file or folder>"])
    if stored and "set" in stored:
        return create("object_sets", stored["set"], stored.get("options") or None)
    return create("object_sets", "primitives")


def object_set_reference(spec: str | None = None, meta: Mapping[str, Any] | None = None) -> dict | None:
    """The ``{"set", "options"}`` reference of :func:`resolve_object_set`'s result, without opening meshes
    when the reference is already stored (what derived files record)."""
    meta = meta or {}
    if not spec and isinstance(meta.get("objects"), Mapping):
        return dict(meta["objects"])
    return resolve_object_set(spec, meta).reference()
