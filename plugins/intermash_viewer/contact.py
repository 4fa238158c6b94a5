"""The contact layer of a grasp scene: which object points touch the hand, and how much.

For grasp files the contact value is computed from the geometry (:func:`geometric_contact`) with the contact
kernel of the InterMASH representation, ``K(d) = 2 - 2 sigmoid(s d)`` (``s`` = 100 / m, ``d`` = distance of an
object surface point to the hand surface); for token folders it is the decoded contact of the tokens
(:func:`decoded_contact`). Object points below :data:`CONTACT_MIN` are not drawn, so the object keeps its colour
where nothing touches it.
"""

from __future__ import annotations

import numpy as np

from .colours import contact_colours
from .layers import Layer

__all__ = ["CONTACT_MIN", "contact_kernel", "geometric_contact", "decoded_contact", "contact_layer"]

#: contact values below this are not drawn (the kernel's value about 2 cm from the hand)
CONTACT_MIN = 0.2


def contact_kernel(distance: np.ndarray, sharpness: float = 100.0) -> np.ndarray:
    """Contact value of a distance to the hand (metres): ``2 - 2 sigmoid(s d)``; 1 at contact, ~0.07 at 3 cm."""
    d = np.maximum(np.asarray(distance, dtype=np.float64), 0.0)
    return 2.0 - 2.0 / (1.0 + np.exp(-sharpness * d))


def geometric_contact(
    object_points: np.ndarray, object_normals: np.ndarray, hand_points: np.ndarray, sharpness: float = 100.0
) -> tuple[np.ndarray, np.ndarray]:
    """Contact of object surface samples with a posed hand, from the distance to the hand's surface samples.

    Parameters
    ----------
    object_points, object_normals : ndarray
        (P, 3) object surface samples and their outward normals.
    hand_points : ndarray
        (H, 3) samples of the posed hand's surface.
    sharpness : float
        ``s`` of :func:`contact_kernel`, 1 / m.

    Returns
    -------
    points : ndarray
        (P, 3) the samples moved 0.7 mm out along their normal, so the object mesh does not hide them.
    values : ndarray
        (P,) contact values in [0, 1].
    """
    from scipy.spatial import cKDTree

    d, _ = cKDTree(hand_points).query(object_points)
    return object_points + 0.0007 * object_normals, contact_kernel(d, sharpness)


def decoded_contact(decoded) -> tuple[np.ndarray, np.ndarray]:
    """The valid decoded object points of grasp 0 of a decode and their contact values: (P, 3), (P,)."""
    valid = (
        decoded.object_valid[0].numpy()
        if decoded.object_valid is not None
        else np.ones(decoded.contact[0].shape, bool)
    )
    return decoded.object_points[0].double().numpy()[valid], decoded.contact[0].double().numpy()[valid]


def contact_layer(points: np.ndarray, values: np.ndarray) -> Layer:
    """The ``contact`` points layer: (P, 3) points with (P,) values, those under :data:`CONTACT_MIN` left out."""
    keep = values >= CONTACT_MIN
    return Layer(
        "contact", "points", "contact", points[keep], colors=contact_colours(values[keep]), size=0.0025
    )
