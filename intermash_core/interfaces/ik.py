"""The IK interface: geometry decoded from tokens -> the root pose and joint angles of a hand."""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np
    import torch

    from ..types import GraspBatch
    from .embodiment import HandEmbodiment
    from .representation import Representation

__all__ = ["IKSolver", "solve_token_shards"]


class IKSolver(abc.ABC):
    """Turns token sequences of a representation into grasps of a hand."""

    name: str

    @abc.abstractmethod
    def solve(
        self,
        hand: HandEmbodiment,
        representation: Representation,
        tokens: torch.Tensor,
        object_ids: Sequence[str],
        object_scales: np.ndarray | Sequence[float],
        meta: dict[str, Any] | None = None,
        progress: Callable[[int, int], None] | None = None,
        objects: Any = None,
    ) -> GraspBatch:
        """Solve every token sequence.

        Parameters
        ----------
        tokens : Tensor
            (N, n, D) tokens of ``representation`` (raw units), e.g. encoded or sampled.
        object_ids, object_scales
            (N,) the objects the grasps belong to (copied into the result).
        meta : dict, optional
            Stored as the result's ``meta`` (e.g. the object-set reference).
        progress : callable, optional
            ``progress(done, total)``.
        objects : ObjectSet or mapping, optional
            Object id -> mesh for the ``object_ids``: a solver that can use the object's geometry (e.g. to keep
            the hand out of it) does so when it is given; others ignore it.

        Returns
        -------
        GraspBatch
            N grasps of ``hand`` with extras ``ik_residual_m`` (N,) (total L1 Chamfer between the solved hand
            surface and the decoded hand points) and ``ik_success`` (N,) bool.
        """


def solve_token_shards(
    shards, solver: str = "patch", solver_config=None, hand=None, progress=None
) -> GraspBatch:
    """IK for token shards (:class:`intermash_core.token_file.TokenShard`) of one representation.

    The representation is rebuilt from the shards' stored config, the hand is the shards' hand unless given,
    and the solver is a registered ``ik_solvers`` component.

    Returns
    -------
    GraspBatch
        One grasp per token sample (shard order), extras ``ik_residual_m`` and ``ik_success``, and the shards'
        object-set reference in ``meta["objects"]``.
    """
    import json

    from ..config import create
    from ..errors import DataFormatError
    from ..types import GraspBatch

    if not shards:
        raise DataFormatError("no token shards to solve")
    reps = {(sh.representation, json.dumps(sh.representation_config, sort_keys=True)) for sh in shards}
    if len(reps) > 1:
        raise DataFormatError(
            f"token shards come from {len(reps)} different representation configs; solve them separately"
        )
    hands = {sh.hand for sh in shards}
    if hand is None and len(hands) > 1:
        raise DataFormatError(
            f"token shards hold {len(hands)} hands ({sorted(hands)}); solve them separately"
        )
    sh0 = shards[0]
    rep = create("representations", sh0.representation, dict(sh0.representation_config))
    ik = create("ik_solvers", solver, solver_config)
    cfg = getattr(ik, "cfg", None)
    if hand is None:
        opts = {k: getattr(cfg, k) for k in ("dtype", "device") if hasattr(cfg, k)}
        hand = create("hands", sh0.hand, opts or None)
    total = sum(len(sh) for sh in shards)
    done, out = 0, []
    for sh in shards:
        meta = {"source": "intermash ik", "tokens": str(sh.source), "objects": sh.objects}
        out.append(ik.solve(hand, rep, sh.tokens, sh.object_ids, sh.object_scales, meta))
        done += len(sh)
        if progress is not None:
            progress(done, total)
    return GraspBatch.concatenate(out)
