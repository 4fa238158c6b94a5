"""The evaluator interface: score grasps (in a simulator or geometrically)."""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from ..types import EvalSummary, GraspBatch, GraspResult, ObjectMesh
    from .embodiment import HandEmbodiment

__all__ = ["Evaluator", "EvalReport"]


@dataclasses.dataclass
class EvalReport:
    """Per-grasp results (in input order) and their summary."""

    results: list[GraspResult]
    summary: EvalSummary


class Evaluator(abc.ABC):
    """Evaluates grasps of one hand on their objects."""

    name: str

    @abc.abstractmethod
    def evaluate(
        self,
        hand: HandEmbodiment,
        grasps: GraspBatch,
        objects: Mapping[str, ObjectMesh],
        out_dir: str | None = None,
        progress=None,
        indices=None,
    ) -> EvalReport:
        """Evaluate every grasp (or only the grasps at ``indices``).

        When ``out_dir`` is given, per-grasp results are appended to ``out_dir/results.jsonl`` as they finish
        and a rerun skips grasps already there (resume); ``out_dir/summary.json`` is written at the end of a
        full run (not for a subset). A grasp that cannot be run is recorded with ``error`` set (an error, not
        a failure). ``progress(done, total)`` is called as grasps finish.

        Returns
        -------
        EvalReport
            Results in the order of ``indices`` (each keeps its index in ``grasps``) and their summary.
        """

    def close(self) -> None:  # noqa: B027 - optional hook, deliberately a no-op by default
        """Release resources kept between calls (worker processes); the default does nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
