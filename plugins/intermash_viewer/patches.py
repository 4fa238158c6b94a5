"""The anchor and patch overlays of a grasp scene: a representation's anchors and a decode's patches, each in
its anchor's colour (:func:`~intermash_viewer.colours.anchor_colours`)."""

from __future__ import annotations

import numpy as np

from .colours import anchor_colours
from .layers import Layer

__all__ = ["patch_layers"]


def patch_layers(anchors: np.ndarray, decoded=None) -> list[Layer]:
    """The ``anchors`` spheres and, given a decode, the ``hand_patches`` and ``object_patches`` points.

    Parameters
    ----------
    anchors : ndarray
        (n, 3) anchor positions of the representation's layout.
    decoded : DecodedGeometry, optional
        A decode of one grasp: ``hand_points`` (1, n, R, 3) with ``hand_valid`` (1, n, R), and optionally
        ``object_points`` (1, n, R, 3) with ``object_valid``.

    Returns
    -------
    list of Layer
    """
    cols = anchor_colours(anchors)  # (n, 3)
    layers = [
        Layer("anchors", "spheres", "anchors", anchors, colors=cols, radii=np.full(len(anchors), 0.003))
    ]
    if decoded is None:
        return layers
    n, R = decoded.hand_points.shape[1:3]
    per_point = np.repeat(cols[:, None], R, axis=1)  # (n, R, 3)
    for side, points, valid in (
        ("hand", decoded.hand_points, decoded.hand_valid),
        ("object", decoded.object_points, decoded.object_valid),
    ):
        if points is None:  # a decode without object patches
            continue
        keep = valid[0].numpy() if valid is not None else np.ones((n, R), bool)  # (n, R)
        layers.append(
            Layer(
                f"{side}_patches",
                "points",
                f"{side} patches",
                points[0].double().numpy()[keep],
                colors=per_point[keep],
                size=0.0018,
            )
        )
    return layers
