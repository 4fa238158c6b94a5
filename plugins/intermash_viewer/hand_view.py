"""The hand in a scene: its posed mesh (the core's :func:`~intermash_core.geometry.hand_mesh.posed_hand_mesh`)
and surface samples, and :func:`hand_scene`, a hand alone at a joint vector with its fingertips, keypoints,
contact candidates and collision proxies."""

from __future__ import annotations

import numpy as np

from intermash_core.geometry.hand_mesh import posed_hand_mesh

from .colours import (
    CANDIDATE_COLOUR,
    FINGER_COLOURS,
    FINGERTIP_COLOUR,
    HAND_COLOUR,
    PROXY_COLOUR,
)
from .layers import Layer, Scene, side_view

__all__ = ["hand_scene", "hand_mesh_layer", "hand_surface_points"]


def _batch(hand, q, root_pose):
    import torch

    dtype = getattr(hand, "dtype", torch.float64)
    qt = torch.as_tensor(np.asarray(q, dtype=np.float64)[None], dtype=dtype)
    rt = None if root_pose is None else torch.as_tensor(np.asarray(root_pose)[None], dtype=dtype)
    return qt, rt


def hand_surface_points(hand, q, root_pose=None, n: int = 2048) -> np.ndarray:
    """(n, 3) area-weighted samples of the whole hand surface at a pose."""
    import torch

    qt, rt = _batch(hand, q, root_pose)
    with torch.no_grad():
        s = hand.surface_samples(n, seed=0, links="all")
        return hand.surface_points(qt, s, rt)[0].double().numpy()


def hand_mesh_layer(hand, q, root_pose, link_meshes=None) -> Layer:
    """The ``hand`` layer at a pose: its posed link meshes, or its surface samples for a hand without link
    meshes (e.g. skinned)."""
    posed = posed_hand_mesh(hand, q, root_pose, link_meshes)
    if posed is None:  # a hand without link meshes (e.g. skinned): its surface samples
        return Layer(
            "hand", "points", "hand", hand_surface_points(hand, q, root_pose, 4096), color=HAND_COLOUR
        )
    v, f, _ = posed
    return Layer("hand", "mesh", "hand", v, faces=f, color=HAND_COLOUR)


def hand_scene(
    hand, q: np.ndarray | None = None, root_pose: np.ndarray | None = None, link_meshes=None
) -> Scene:
    """The hand alone: its mesh, fingertips, keypoints, contact candidates and collision proxies at ``q``.

    ``q`` defaults to the template pose; the frame is the base link's (``root_pose`` None).
    """
    import torch

    from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

    q = hand.template_q.double().numpy() if q is None else np.asarray(q, dtype=np.float64)
    qt, rt = _batch(hand, q, root_pose)
    layers = [hand_mesh_layer(hand, q, root_pose, link_meshes)]
    layers[0].opacity = 0.35  # keypoints and proxies lie inside the links
    with torch.no_grad():
        T = hand.link_poses(qt, rt)[0].double().numpy()
        kp = hand.keypoints(qt, rt)[0].double().numpy()
        cc = hand.contact_candidates(qt, rt)[0].double().numpy()
        centres, radii, _ = hand.collision_proxies(qt, rt)
    index = {n: i for i, n in enumerate(hand.link_names)}
    tips = np.array([T[index[t], :3, 3] for t in hand.fingertip_links if t in index]).reshape(-1, 3)
    layers.append(
        Layer(
            "fingertips",
            "spheres",
            "fingertips",
            tips,
            radii=np.full(len(tips), 0.005),
            color=FINGERTIP_COLOUR,
        )
    )
    mask = np.asarray(hand.keypoint_mask, dtype=bool)
    finger = np.array([0] + [1 + (k - 1) // 4 for k in range(1, len(KEYPOINT_NAMES))])
    kcol = np.array(FINGER_COLOURS, dtype=np.uint8)[finger]
    layers.append(
        Layer(
            "keypoints",
            "spheres",
            "keypoints",
            kp[mask],
            colors=kcol[mask],
            radii=np.full(int(mask.sum()), 0.0045),
        )
    )
    layers.append(
        Layer("contact_candidates", "points", "contact candidates", cc, color=CANDIDATE_COLOUR, size=0.002)
    )
    c = centres[0].double().numpy()
    r = np.asarray(radii.double().numpy() if hasattr(radii, "numpy") else radii, dtype=np.float64)
    layers.append(
        Layer(
            "collision_proxies", "spheres", "collision proxies", c, radii=r, color=PROXY_COLOUR, opacity=0.35
        )
    )
    for k in np.nonzero(mask)[0]:
        layers.append(
            Layer(f"label_{KEYPOINT_NAMES[k]}", "label", "labels", kp[k : k + 1], text=KEYPOINT_NAMES[k])
        )
    names = getattr(hand, "dof_names", hand.joint_names)
    scene = Scene(
        layers,
        title=f"hand {hand.name}",
        caption=(
            f"**hand `{hand.name}`**: {len(hand.joint_names)} joints ({len(names)} DoF), {len(hand.link_names)} "
            f"links, {len(tips)} fingertips, {int(mask.sum())}/{len(mask)} keypoints, {len(cc)} contact "
            f"candidates, {len(c)} collision proxies"
        ),
        info={"hand": hand.name, "fingertips": list(hand.fingertip_links)},
    )
    scene.frame()
    palm = getattr(hand, "palm_normal", None)
    if palm is not None and root_pose is None:
        p = np.asarray(palm.double().numpy() if hasattr(palm, "numpy") else palm, dtype=np.float64).reshape(3)
        scene.view = side_view(-p)  # the object of a grasp would lie along the palm normal
    return scene
