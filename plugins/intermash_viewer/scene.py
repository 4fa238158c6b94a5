"""The scene of one grasp of a :class:`~intermash_viewer.sources.ViewSource`: :class:`SceneBuilder`.

A grasp scene is the object, the posed hand (:mod:`.hand_view`), the contact (:mod:`.contact`), the anchors and
patches of a representation (:mod:`.patches`) and a caption (:mod:`.caption`), as plain arrays
(:mod:`.layers`), testable without a browser. :func:`~intermash_viewer.hand_view.hand_scene` makes the scene
of a hand alone; :mod:`.colours` holds the palette.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from intermash_core.geometry.hand_mesh import hand_link_meshes

from .caption import grasp_caption
from .colours import OBJECT_COLOUR
from .contact import contact_layer, decoded_contact, geometric_contact
from .hand_view import hand_mesh_layer, hand_surface_points
from .layers import Layer, Scene, side_view
from .patches import patch_layers

__all__ = ["SceneBuilder"]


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
        rec = self.source.record(position)
        hand = self.hand(rec.hand)
        posed = rec.joints is not None  # sampled tokens have no ground-truth pose: only their decoded patches
        if posed:
            self._check_joint_order(rec, hand)
        obj = self.source.object_mesh(rec)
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
            layers.append(hand_mesh_layer(hand, rec.joints, rec.root_pose, self._link_meshes[rec.hand]))
        dec = self.decoded(rec)
        pts, val, contact_source = self._contact(rec, hand, obj, dec, posed)
        layers.append(contact_layer(pts, val))
        anchors = self.anchors()
        if anchors is not None:
            layers += patch_layers(anchors, dec)
        caption = grasp_caption(self.source, rec)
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
        _frame_on_the_grasp(scene, np.asarray(rec.root_pose)[:3, 3] if posed else None)
        return scene

    def _check_joint_order(self, rec, hand) -> None:
        if tuple(rec.joint_names) != tuple(hand.joint_names):
            from intermash_core.errors import DataFormatError

            raise DataFormatError(
                f"{self.source.path}: grasp {rec.index} has joints {list(rec.joint_names)[:3]}..., hand "
                f"{rec.hand!r} has {list(hand.joint_names)[:3]}...; convert the grasps to the hand's joint order"
            )

    def _contact(self, rec, hand, obj, dec, posed) -> tuple[np.ndarray, np.ndarray, str]:
        """Contact points (P, 3), values (P,) and where they come from: ``decoded``, ``geometry`` or ``none``."""
        if dec is not None and dec.contact is not None and dec.object_points is not None:
            return (*decoded_contact(dec), "decoded")
        if posed:
            pts, nrm = self._object_surface(rec, obj)
            hand_pts = hand_surface_points(hand, rec.joints, rec.root_pose)
            return (*geometric_contact(pts, nrm, hand_pts, self.contact_sharpness), "geometry")
        return np.zeros((0, 3)), np.zeros(0), "none"


def _frame_on_the_grasp(scene: Scene, hand_base: np.ndarray | None) -> None:
    """Frame the camera on the object and the part of the hand near it (not the anchor sphere, not a forearm),
    looking across the approach direction.

    Parameters
    ----------
    scene : Scene
        A grasp scene whose first layer is the object.
    hand_base : ndarray, optional
        (3,) the hand's base position; without it (sampled tokens) the centre of the hand's patches.
    """
    names = scene.names()
    ov = scene.layers[0].positions  # (V, 3) object vertices
    hand_layer = "hand" if "hand" in names else "hand_patches" if "hand_patches" in names else None
    hv = scene.layer(hand_layer).positions if hand_layer else ov
    oc = (ov.min(0) + ov.max(0)) / 2
    reach = float(np.linalg.norm(ov - oc, axis=1).max()) + 0.06
    near = hv[np.linalg.norm(hv - oc, axis=1) < reach]
    pts = np.concatenate([ov, near]) if len(near) else np.concatenate([ov, hv])
    lo, hi = pts.min(0), pts.max(0)
    scene.centre = tuple(float(x) for x in (lo + hi) / 2)
    scene.radius = float(max(np.linalg.norm(hi - lo) / 2, 0.03))
    base = hand_base if hand_base is not None else hv.mean(0)
    scene.view = side_view(base - oc)  # across the approach direction
