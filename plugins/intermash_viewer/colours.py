"""The viewer's palette: one colour per layer kind, and the colour rules of anchors and of contact.

* object: green :data:`OBJECT_COLOUR`; hand: blue :data:`HAND_COLOUR`;
* anchors and patches: :func:`anchor_colours`, the core's rule that ``intermash hand patches`` uses too (the
  anchor direction mapped to RGB, ``0.15 + 0.7 (d + 1) / 2``), so a patch has the same colour in every view and
  on every hand;
* contact: :func:`contact_colours` (matplotlib's ``YlOrRd``), from pale yellow (about 2 cm away, see
  :data:`intermash_viewer.contact.CONTACT_MIN`) to dark red (1, touching).
"""

from __future__ import annotations

import numpy as np

from intermash_core.interfaces.patches import anchor_colours as patch_colours

__all__ = [
    "OBJECT_COLOUR",
    "HAND_COLOUR",
    "FINGERTIP_COLOUR",
    "CANDIDATE_COLOUR",
    "PROXY_COLOUR",
    "FINGER_COLOURS",
    "anchor_colours",
    "contact_colours",
]

OBJECT_COLOUR = (80, 175, 95)
HAND_COLOUR = (60, 120, 215)
FINGERTIP_COLOUR = (220, 40, 160)
CANDIDATE_COLOUR = (40, 190, 90)
PROXY_COLOUR = (150, 150, 160)
#: keypoint colour per finger (wrist, thumb, index, middle, ring, little)
FINGER_COLOURS = ((40, 40, 40), (230, 60, 50), (250, 190, 30), (50, 170, 80), (40, 160, 220), (150, 80, 200))


def anchor_colours(anchors: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colour per anchor: :func:`intermash_core.interfaces.patches.anchor_colours` in bytes."""
    return np.round(255 * patch_colours(anchors)).astype(np.uint8)


def contact_colours(values: np.ndarray) -> np.ndarray:
    """(P,) contact values in [0, 1] -> (P, 3) uint8 (matplotlib ``YlOrRd``: pale yellow .. dark red)."""
    from matplotlib import colormaps

    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.round(255 * colormaps["YlOrRd"](0.1 + 0.9 * v)[:, :3]).astype(np.uint8)
