"""Geometric measures of generated tokens: where the decoded hand sits against the object.

Epsilon-MSE says little about grasp quality (most channels stay at noise level while the placement, carried by a
few, is what matters), so training validation and the benchmarks also measure the decoded geometry:

* ``radius``: the mean distance of the decoded hand patch centres from the object centre (the origin of the
  object frame); a generator that returns the mean hand places it too close (inside the object);
* ``inside``: the fraction of decoded hand points with a negative signed distance to the object;
* ``deepest``: the deepest decoded hand point inside the object (0 when none is inside);
* ``nearest``: for each generated grasp, the smallest mean per-anchor patch-centre distance to any reference grasp
  of the same object and hand (the anchor correspondence makes this a distance between grasps, not between point
  clouds): how close a sample is to *some* real grasp;
* ``sensitivity``: the rms change of a prediction when only its object condition changes.

Every function takes raw full-layout tokens and a :class:`~intermash_core.interfaces.Representation` (its
``decode``), so any representation is measured the same way. Shapes: ``B`` grasps, ``n`` anchors, ``R`` points
per anchor.
"""

from __future__ import annotations

import torch

__all__ = ["decoded_hand", "hand_geometry", "nearest_grasp", "sensitivity"]


def decoded_hand(rep, tokens: torch.Tensor, resolution: int = 16) -> torch.Tensor:
    """(B, n, D) raw tokens -> (B, n, R, 3) decoded hand points (differentiable, the tokens' dtype)."""
    return rep.decode(tokens, resolution=resolution).hand_points


def hand_geometry(points: torch.Tensor, sdf) -> dict[str, torch.Tensor]:
    """Per-grasp placement of (B, n, R, 3) decoded hand points against the objects' signed distance ``sdf``.

    ``sdf`` maps (B, P, 3) points to (B, P) signed distances, negative inside (an
    :class:`~intermash_core.geometry.sdf_grid.SdfStack` gathered per grasp).

    Returns
    -------
    dict
        ``"radius"`` (B,) m, mean distance of the patch centres from the origin; ``"inside"`` (B,) fraction of
        points inside; ``"deepest"`` (B,) m, the deepest point's depth (0 if none is inside); ``"centres"``
        (B, n, 3).
    """
    B, n, R, _ = points.shape
    c = points.mean(-2)  # (B, n, 3) patch centres
    d = sdf(points.reshape(B, n * R, 3))  # (B, n R)
    return {
        "radius": c.norm(dim=-1).mean(-1),
        "inside": (d < 0).to(points.dtype).mean(-1),
        "deepest": (-d).clamp_min(0).amax(-1),
        "centres": c,
    }


def nearest_grasp(centres: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """(S, n, 3) generated patch centres, (G, n, 3) reference centres -> (S,) distance to the nearest reference.

    The distance between two grasps is the mean over anchors of ``|c_i - r_i|`` (anchor ``i`` of one grasp against
    anchor ``i`` of the other).
    """
    if reference.shape[0] == 0:
        raise ValueError("nearest_grasp needs at least one reference grasp")
    diff = centres[:, None] - reference[None]  # (S, G, n, 3)
    return diff.norm(dim=-1).mean(-1).amin(-1)  # (S,)


def sensitivity(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Root mean square of ``a - b`` over every element: () (e.g. two predictions under different objects)."""
    return (a - b).pow(2).mean().sqrt()
