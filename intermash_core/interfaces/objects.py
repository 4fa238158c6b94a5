"""Object sets and grasp dataset formats."""

from __future__ import annotations

import abc
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ..types import GraspBatch, ObjectMesh

__all__ = ["ObjectSet", "GraspFormat"]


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
