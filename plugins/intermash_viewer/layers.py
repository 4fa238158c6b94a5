"""The scene model: :class:`Layer` s and a :class:`Scene` as plain arrays, the layer groups, and the camera.

A :class:`Scene` is a list of :class:`Layer` s (a mesh, a point set, a set of spheres or a text label, in the
object frame, metres) plus a Markdown caption; :mod:`.server` and :mod:`.export` draw it, the tests read it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["Layer", "Scene", "GROUPS", "side_view"]

#: layer groups (one checkbox each in the live viewer), in display order, with their default visibility
GROUPS = {
    "object": True,
    "hand": True,
    "contact": True,
    "anchors": True,
    "hand patches": True,
    "object patches": False,
    "fingertips": True,
    "keypoints": True,
    "contact candidates": True,
    "collision proxies": False,
    "labels": False,
}


@dataclasses.dataclass
class Layer:
    """One drawable thing, in the object (or, for ``--hand``, base-link) frame, metres.

    Attributes
    ----------
    name : str
        Unique scene-tree name (``"hand"``, ``"anchors"``, ...).
    kind : str
        ``"mesh"`` (``positions`` are vertices, ``faces`` (F, 3)), ``"points"``, ``"spheres"`` (``radii``) or
        ``"label"`` (``text`` at ``positions[0]``).
    group : str
        The :data:`GROUPS` entry that shows or hides it.
    positions : ndarray
        (V, 3) float.
    faces : ndarray, optional
    colors : ndarray, optional
        (V, 3) uint8 per vertex / point / sphere; otherwise ``color`` for all.
    color : tuple of int
    size : float
        Point size in metres (``points``).
    radii : ndarray, optional
        (V,) sphere radii (``spheres``).
    opacity : float, optional
    text : str
    """

    name: str
    kind: str
    group: str
    positions: np.ndarray
    faces: np.ndarray | None = None
    colors: np.ndarray | None = None
    color: tuple[int, int, int] = (200, 200, 200)
    size: float = 0.003
    radii: np.ndarray | None = None
    opacity: float | None = None
    text: str = ""


@dataclasses.dataclass
class Scene:
    """Layers plus a caption (Markdown) and a framing sphere for the camera."""

    layers: list[Layer]
    caption: str = ""
    title: str = ""
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.15
    #: direction from the centre towards the camera
    view: tuple[float, float, float] = (1.0, -1.3, 0.9)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    def layer(self, name: str) -> Layer:
        for layer in self.layers:
            if layer.name == name:
                return layer
        raise KeyError(f"scene has no layer {name!r}; layers: {[la.name for la in self.layers]}")

    def names(self) -> list[str]:
        return [la.name for la in self.layers]

    def frame(self) -> None:
        """Set ``centre`` / ``radius`` from the geometry (labels excluded)."""
        pts = [la.positions for la in self.layers if la.kind != "label" and len(la.positions)]
        if not pts:
            return
        p = np.concatenate(pts)
        lo, hi = p.min(0), p.max(0)
        self.centre = tuple(float(x) for x in (lo + hi) / 2)
        self.radius = float(max(np.linalg.norm(hi - lo) / 2, 0.02))


def side_view(towards_hand: np.ndarray) -> tuple[float, float, float]:
    """A three-quarter view of the gap between object and hand: mostly across it, a little from the object's
    side, a little from above.

    Parameters
    ----------
    towards_hand : ndarray
        (3,) direction from the object towards the hand.

    Returns
    -------
    tuple of float
        Unit direction from the scene centre towards the camera (:attr:`Scene.view`).
    """
    v = np.asarray(towards_hand, dtype=np.float64)
    n = np.linalg.norm(v)
    if n < 1e-9:
        return (1.0, -1.3, 0.9)
    v = v / n
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, v)
    if np.linalg.norm(side) < 1e-6:
        side = np.array([1.0, 0.0, 0.0])
    side = side / np.linalg.norm(side)
    d = 1.0 * side - 0.75 * v + 0.55 * up
    return tuple(float(x) for x in d / np.linalg.norm(d))
