"""Scenes as plain arrays: what the live viewer and the exported page draw, testable without a browser.

A :class:`Scene` is a list of :class:`Layer` s (a mesh, a point set, a set of spheres or a text label, in the
object frame, metres) plus a Markdown caption. :class:`SceneBuilder` makes the scene of one grasp of a
:class:`~intermash_viewer.sources.ViewSource`; :func:`hand_scene` the scene of a hand alone at a joint vector.

Colours
-------
* object: green :data:`OBJECT_COLOUR`; hand: blue :data:`HAND_COLOUR`;
* anchors and patches: :func:`anchor_colours`, the core's rule that ``intermash hand patches`` uses too (the
  anchor direction mapped to RGB, ``0.15 + 0.7 (d + 1) / 2``), so a patch has the same colour in every view and
  on every hand;
* contact: :func:`contact_colours` (matplotlib's ``YlOrRd``), from pale yellow (:data:`CONTACT_MIN`, about
  2 cm away) to dark red (1, touching); object points below :data:`CONTACT_MIN` are not drawn, so the object keeps
  its colour where nothing touches it. For grasp files the contact value is computed from the geometry with the contact kernel of the
  InterMASH representation, ``K(d) = 2 - 2 sigmoid(s d)`` (``s`` = 100 / m, ``d`` = distance of an object surface
  point to the hand surface); for token folders it is the decoded contact of the tokens.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from intermash_core.geometry.hand_mesh import hand_link_meshes, posed_hand_mesh
from intermash_core.interfaces.patches import anchor_colours as patch_colours

__all__ = [
    "Layer",
    "Scene",
    "SceneBuilder",
    "hand_scene",
    "posed_hand_mesh",
    "hand_link_meshes",
    "anchor_colours",
    "contact_colours",
    "contact_kernel",
    "grasp_caption",
    "OBJECT_COLOUR",
    "HAND_COLOUR",
    "GROUPS",
]

#: contact values below this are not drawn (the kernel's value about 2 cm from the hand)
CONTACT_MIN = 0.2

OBJECT_COLOUR = (80, 175, 95)
HAND_COLOUR = (60, 120, 215)
FINGERTIP_COLOUR = (220, 40, 160)
CANDIDATE_COLOUR = (40, 190, 90)
PROXY_COLOUR = (150, 150, 160)
#: keypoint colour per finger (wrist, thumb, index, middle, ring, little)
FINGER_COLOURS = ((40, 40, 40), (230, 60, 50), (250, 190, 30), (50, 170, 80), (40, 160, 220), (150, 80, 200))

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


# -- colours ------------------------------------------------------------------------------------------------
def anchor_colours(anchors: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colour per anchor: :func:`intermash_core.interfaces.patches.anchor_colours` in bytes."""
    return np.round(255 * patch_colours(anchors)).astype(np.uint8)


def contact_colours(values: np.ndarray) -> np.ndarray:
    """(P,) contact values in [0, 1] -> (P, 3) uint8 (matplotlib ``YlOrRd``: pale yellow .. dark red)."""
    from matplotlib import colormaps

    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.round(255 * colormaps["YlOrRd"](0.1 + 0.9 * v)[:, :3]).astype(np.uint8)


def contact_kernel(distance: np.ndarray, sharpness: float = 100.0) -> np.ndarray:
    """Contact value of a distance to the hand (metres): ``2 - 2 sigmoid(s d)``; 1 at contact, ~0.07 at 3 cm."""
    d = np.maximum(np.asarray(distance, dtype=np.float64), 0.0)
    return 2.0 - 2.0 / (1.0 + np.exp(-sharpness * d))


# -- hands ----------------------------------------------------------------------------------------------------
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


def _hand_mesh_layer(hand, q, root_pose, link_meshes=None) -> Layer:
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
    layers = [_hand_mesh_layer(hand, q, root_pose, link_meshes)]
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
        scene.view = _side_view(-p)  # the object of a grasp would lie along the palm normal
    return scene


def _side_view(towards_hand: np.ndarray) -> tuple[float, float, float]:
    """A three-quarter view of the gap between object and hand: mostly across it, a little from the object's
    side, a little from above."""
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


# -- grasps ---------------------------------------------------------------------------------------------------
def grasp_caption(source, rec) -> str:
    """Markdown: the grasp's position, object, hand and (evaluation folders) its result."""
    lines = [
        f"**grasp {rec.position + 1} / {len(source)}** (index {rec.index} in its grasp file)",
        f"object `{rec.object_id}` x {rec.object_scale:.3g}, hand `{rec.hand}`",
    ]
    if getattr(source, "kind", "") == "eval":
        r = rec.result
        if r is None:
            lines.append("**not evaluated**")
        elif r.get("error"):
            lines.append(f"**error**: {r['error']}")
        else:
            lines.append("**success**" if r.get("success") else "**failure**")
            ok = [bool(o) for o in (r.get("per_direction_ok") or [])]
            disp = [None if d is None else float(d) for d in (r.get("displacement_m") or [])]
            if ok:
                labels = _push_labels(getattr(source, "protocol", None), len(ok))
                cells = []
                for k, lab in enumerate(labels):
                    mm = f" {1000 * disp[k]:.1f} mm" if k < len(disp) and disp[k] is not None else ""
                    cells.append(f"{lab} {'ok' if ok[k] else 'FAIL'}{mm}")
                held = sum(ok)
                lines.append(
                    f"Suc.6 {'yes' if held == len(ok) else 'no'} ({held}/{len(ok)} pushes held): "
                    + ", ".join(cells)
                )
                if len(disp) == len(ok) + 1 and disp[-1] is not None:  # dro appends the total displacement
                    lines.append(f"total displacement {1000 * disp[-1]:.1f} mm")
            pen = r.get("penetration_mm")
            if pen is not None:
                lines.append(f"penetration {float(pen):.2f} mm, contacts {r.get('contacts', '?')}")
    return "  \n".join(lines)


def _push_labels(protocol: str | None, n: int) -> list[str]:
    from .sources import PUSH_LABELS

    labels = list(PUSH_LABELS.get(protocol or "", ()))
    return labels[:n] if len(labels) >= n else [str(k + 1) for k in range(n)]


class SceneBuilder:
    """Builds the :class:`Scene` of a grasp of a source (hands, object sets, representation and patches
    are created once and kept).

    Parameters
    ----------
    source : ViewSource
    representation : str, optional
        Registered representation whose anchors (and, with ``patches``, patches) are shown; default: the token
        folder's, else ``intermash`` when registered.
    representation_options : dict, optional
    patches : bool
        For grasp files and evaluation folders: fit the representation to each shown grasp (slow: seconds per
        grasp) to show its hand and object patches and decoded contact. Token folders always show them.
    resolution : int
        Decoded points per patch.
    hands : dict, optional
        Already built hand embodiments by name (otherwise each is created on first use, float64).
    """

    def __init__(
        self,
        source,
        representation: str | None = None,
        representation_options: dict | None = None,
        patches: bool = False,
        resolution: int = 24,
        contact_sharpness: float = 100.0,
        object_samples: int = 3000,
        hands: dict | None = None,
    ):
        self.source = source
        self.patches = patches
        self.resolution = resolution
        self.contact_sharpness = contact_sharpness
        self.object_samples = object_samples
        self._hands: dict[str, Any] = dict(hands or {})
        self._link_meshes: dict[str, Any] = {k: hand_link_meshes(h) for k, h in self._hands.items()}
        self._fits: dict[int, Any] = {}
        self._object_samples: dict[tuple, tuple] = {}
        self._rep = None
        self._rep_spec = self._representation_spec(representation, representation_options)

    # -- components -----------------------------------------------------------------------------------------
    def _representation_spec(self, name, options):
        rep = getattr(self.source, "representation", None)
        if rep is not None:  # tokens decode only with the representation and options they were fitted with
            if (name is not None and name != rep[0]) or options:
                from intermash_core.errors import UsageError

                raise UsageError(
                    f"{self.source.path}: the tokens were fitted with representation {rep[0]!r} and its stored "
                    "options; --representation / -o apply to grasp files and evaluation folders only"
                )
            return rep
        if name is None:
            from intermash_core.registry import get_registry

            return (
                ("intermash", options or {})
                if "intermash" in get_registry().names("representations")
                else None
            )
        return name, options or {}

    @property
    def representation(self):
        """The representation component (or ``None`` when no representation is available)."""
        if self._rep is None and self._rep_spec is not None:
            from intermash_core import create

            name, opts = self._rep_spec
            self._rep = create("representations", name, opts or None)
        return self._rep

    def anchors(self) -> np.ndarray | None:
        rep = self.representation
        pos = getattr(getattr(rep, "layout", None), "positions", ()) if rep is not None else ()
        return np.asarray(pos, dtype=np.float64).reshape(-1, 3) if len(pos) else None

    def hand(self, name: str):
        if name not in self._hands:
            from intermash_core import create

            self._hands[name] = create("hands", name, {"dtype": "float64"})
            self._link_meshes[name] = hand_link_meshes(self._hands[name])
        return self._hands[name]

    def _object_surface(self, rec, obj):
        key = (str(rec.objects_ref), rec.object_id, rec.object_scale)
        if key not in self._object_samples:
            pts, nrm = obj.sample_points(self.object_samples, seed=0)
            self._object_samples[key] = (pts, nrm)
        return self._object_samples[key]

    # -- patches ----------------------------------------------------------------------------------------------
    def decoded(self, rec) -> Any:
        """The decoded geometry of the grasp's tokens (token folders) or of a fit of this grasp (``patches``)."""
        import torch

        rep = self.representation
        if rep is None:
            return None
        tokens = rec.tokens
        if tokens is None:
            if not self.patches:
                return None
            if rec.position not in self._fits:
                from intermash_core import GraspBatch

                hand = self.hand(rec.hand).to(dtype=torch.float32)
                batch = GraspBatch(
                    rec.hand,
                    rec.joint_names,
                    [rec.object_id],
                    np.array([rec.object_scale]),
                    np.asarray(rec.root_pose)[None],
                    np.asarray(rec.joints)[None],
                )
                objects = self.source.object_set(rec.objects_ref)
                enc = rep.encode(hand, batch, objects)
                self._fits[rec.position] = enc.tokens[0]
            tokens = self._fits[rec.position]
        with torch.no_grad():
            return rep.decode(torch.as_tensor(tokens)[None].double(), resolution=self.resolution)

    # -- the scene --------------------------------------------------------------------------------------------
    def grasp_scene(self, position: int) -> Scene:
        """Object, posed hand, contact, anchors and patches of the grasp at ``position``."""
        src = self.source
        rec = src.record(position)
        hand = self.hand(rec.hand)
        posed = rec.joints is not None  # sampled tokens have no ground-truth pose: only their decoded patches
        if posed and tuple(rec.joint_names) != tuple(hand.joint_names):
            from intermash_core.errors import DataFormatError

            raise DataFormatError(
                f"{src.path}: grasp {rec.index} has joints {list(rec.joint_names)[:3]}..., hand {rec.hand!r} has "
                f"{list(hand.joint_names)[:3]}...; convert the grasps to the hand's joint order"
            )
        obj = src.object_mesh(rec)
        vis_v, vis_f = obj.visual_mesh()  # a remeshed object is drawn with its original surface
        layers = [
            Layer(
                "object",
                "mesh",
                "object",
                np.asarray(vis_v, float),
                faces=np.asarray(vis_f),
                color=OBJECT_COLOUR,
            )
        ]
        if posed:
            layers.append(_hand_mesh_layer(hand, rec.joints, rec.root_pose, self._link_meshes[rec.hand]))
        dec = self.decoded(rec)
        if dec is not None and dec.contact is not None and dec.object_points is not None:
            valid = (
                dec.object_valid[0].numpy()
                if dec.object_valid is not None
                else np.ones(dec.contact[0].shape, bool)
            )
            pts = dec.object_points[0].double().numpy()[valid]
            val = dec.contact[0].double().numpy()[valid]
            contact_source = "decoded"
        elif posed:
            pts, nrm = self._object_surface(rec, obj)
            hand_pts = hand_surface_points(hand, rec.joints, rec.root_pose)
            from scipy.spatial import cKDTree

            d, _ = cKDTree(hand_pts).query(pts)
            val = contact_kernel(d, self.contact_sharpness)
            pts = pts + 0.0007 * nrm  # just above the surface, so the object mesh does not hide it
            contact_source = "geometry"
        else:
            pts, val, contact_source = np.zeros((0, 3)), np.zeros(0), "none"
        keep = val >= CONTACT_MIN
        layers.append(
            Layer("contact", "points", "contact", pts[keep], colors=contact_colours(val[keep]), size=0.0025)
        )
        anchors = self.anchors()
        if anchors is not None:
            cols = anchor_colours(anchors)
            layers.append(
                Layer(
                    "anchors", "spheres", "anchors", anchors, colors=cols, radii=np.full(len(anchors), 0.003)
                )
            )
            if dec is not None:
                n, R = dec.hand_points.shape[1:3]
                per_point = np.repeat(cols[:, None], R, axis=1)  # (n, R, 3)
                hv = dec.hand_valid[0].numpy()
                layers.append(
                    Layer(
                        "hand_patches",
                        "points",
                        "hand patches",
                        dec.hand_points[0].double().numpy()[hv],
                        colors=per_point[hv],
                        size=0.0018,
                    )
                )
                if dec.object_points is not None:
                    ov = (
                        dec.object_valid[0].numpy() if dec.object_valid is not None else np.ones((n, R), bool)
                    )
                    layers.append(
                        Layer(
                            "object_patches",
                            "points",
                            "object patches",
                            dec.object_points[0].double().numpy()[ov],
                            colors=per_point[ov],
                            size=0.0018,
                        )
                    )
        caption = grasp_caption(src, rec)
        if not posed:
            caption += "  \nsampled tokens (no ground-truth pose): the hand is its decoded patches"
        scene = Scene(
            layers,
            caption=caption,
            title=f"{rec.object_id} / grasp {rec.index}",
            info={
                "position": position,
                "index": rec.index,
                "object": rec.object_id,
                "hand": rec.hand,
                "contact": contact_source,
            },
        )
        # frame on the object and the part of the hand near it (not the anchor sphere, not a forearm)
        names = [la.name for la in layers]
        ov = layers[0].positions
        hand_layer = "hand" if "hand" in names else "hand_patches" if "hand_patches" in names else None
        hv = layers[names.index(hand_layer)].positions if hand_layer else ov
        oc = (ov.min(0) + ov.max(0)) / 2
        reach = float(np.linalg.norm(ov - oc, axis=1).max()) + 0.06
        near = hv[np.linalg.norm(hv - oc, axis=1) < reach]
        pts = np.concatenate([ov, near]) if len(near) else np.concatenate([ov, hv])
        lo, hi = pts.min(0), pts.max(0)
        scene.centre = tuple(float(x) for x in (lo + hi) / 2)
        scene.radius = float(max(np.linalg.norm(hi - lo) / 2, 0.03))
        base = np.asarray(rec.root_pose)[:3, 3] if posed else hv.mean(0)
        scene.view = _side_view(base - oc)  # across the approach direction
        return scene
