"""The hand embodiment interface.

A hand is data (a manifest plus a URDF or MJCF); one generic implementation (the ``hands`` plugin) serves
every robot hand, and the MANO plugin implements the same interface with linear-blend skinning.

Conventions
-----------
* ``B``: batch, ``J``: full joint vector (manifest ``joint_names`` order), ``D``: independent DoF
  (``dof_names``; mimic joints removed), ``L``: links, ``P``: surface points, ``K``: keypoints.
* Poses are (B, 4, 4) homogeneous transforms in metres. ``root_pose`` is the pose of ``base_link`` in the
  world/object frame; ``None`` means identity.
* Every method is batched, differentiable and follows the embodiment's device and dtype (``.to()``).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    import torch

__all__ = ["HandEmbodiment", "PosedHand", "SurfaceSamples", "KEYPOINT_NAMES", "FINGER_NAMES"]

#: Semantic finger names, thumb first (the order of fingers and fingertips everywhere).
FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

#: The fixed semantic keypoint list shared by every hand (homologous keypoints). A hand with fewer fingers
#: maps its fingers onto a subset; ``HandEmbodiment.keypoint_mask`` says which ones it has.
KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_base", "thumb_knuckle", "thumb_joint", "thumb_tip",
    "index_base", "index_knuckle", "index_joint", "index_tip",
    "middle_base", "middle_knuckle", "middle_joint", "middle_tip",
    "ring_base", "ring_knuckle", "ring_joint", "ring_tip",
    "little_base", "little_knuckle", "little_joint", "little_tip",
)  # fmt: skip


@dataclasses.dataclass
class SurfaceSamples:
    """Points sampled on the hand's link meshes, stored so they follow FK exactly at any pose.

    Attributes
    ----------
    link_index : Tensor
        (P,) int64 index into ``HandEmbodiment.link_names``.
    face_index : Tensor
        (P,) int64 face of that link's mesh.
    barycentric : Tensor
        (P, 3) barycentric coordinates on that face.
    local : Tensor
        (P, 3) the point in its link frame (equals the barycentric combination of the face's vertices).
    normal : Tensor
        (P, 3) outward unit normal in the link frame.
    """

    link_index: torch.Tensor
    face_index: torch.Tensor
    barycentric: torch.Tensor
    local: torch.Tensor
    normal: torch.Tensor

    def __len__(self) -> int:
        return int(self.link_index.shape[0])


@dataclasses.dataclass
class PosedHand:
    """Everything a batch of poses puts in the world, from one forward-kinematics pass (see
    :meth:`HandEmbodiment.posed`).

    Attributes
    ----------
    link_poses : Tensor
        (B, L, 4, 4).
    surface : Tensor or None
        (B, P, 3) the posed ``samples`` (``None`` when no samples were given).
    contact_candidates : Tensor
        (B, C, 3).
    proxy_centres : Tensor
        (B, S, 3) self-collision sphere centres; ``proxy_radii`` (S,) their radii.
    """

    link_poses: torch.Tensor
    surface: torch.Tensor | None
    contact_candidates: torch.Tensor
    proxy_centres: torch.Tensor
    proxy_radii: torch.Tensor


class HandEmbodiment(abc.ABC):
    """A hand: kinematics, geometry and the semantic annotations the representation and evaluators need."""

    #: registered name
    name: str
    #: full joint vector order (J)
    joint_names: tuple[str, ...]
    #: independent DoF (D); equals ``joint_names`` when there are no mimic joints
    dof_names: tuple[str, ...]
    #: link names (L), in the order used by ``link_index`` and :meth:`link_poses`
    link_names: tuple[str, ...]
    #: the link whose pose ``root_pose`` describes
    base_link: str
    #: fingertip links, thumb first where the hand has a thumb
    fingertip_links: tuple[str, ...]
    #: True when surface points move rigidly with their link (URDF/MJCF); False for skinned hands (MANO)
    rigid_surface: bool = True

    # -- joint vectors ------------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def lower(self) -> torch.Tensor:
        """(J,) lower joint limits."""

    @property
    @abc.abstractmethod
    def upper(self) -> torch.Tensor:
        """(J,) upper joint limits."""

    @abc.abstractmethod
    def expand(self, q_dof: torch.Tensor) -> torch.Tensor:
        """Independent DoF (B, D) -> full joint vector (B, J), applying mimic relations."""

    @abc.abstractmethod
    def reduce(self, q: torch.Tensor) -> torch.Tensor:
        """Full joint vector (B, J) -> independent DoF (B, D) (mimic joints dropped)."""

    @property
    @abc.abstractmethod
    def template_q(self) -> torch.Tensor:
        """(J,) the canonical template pose (fingers slightly open, inside the limits)."""

    # -- kinematics ---------------------------------------------------------------------------------
    @abc.abstractmethod
    def link_poses(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """Forward kinematics.

        Parameters
        ----------
        q : Tensor
            (B, J) full joint vector.
        root_pose : Tensor, optional
            (B, 4, 4) pose of ``base_link``.

        Returns
        -------
        Tensor
            (B, L, 4, 4) link poses in ``link_names`` order.
        """

    # -- geometry -----------------------------------------------------------------------------------
    @abc.abstractmethod
    def surface_samples(self, n: int, seed: int = 0, links: str = "representation") -> SurfaceSamples:
        """Area-weighted samples on the link meshes (deterministic for a given ``n`` and ``seed``).

        ``links`` selects ``"representation"`` (the manifest's representation links) or ``"all"``.
        """

    def surface_points(
        self, q: torch.Tensor, samples: SurfaceSamples, root_pose: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Pose stored samples: returns (B, P, 3) points in the world/object frame."""
        from ..geometry.rigid import pose_link_points

        return pose_link_points(self.link_poses(q, root_pose), samples.link_index, samples.local)

    @abc.abstractmethod
    def keypoints(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """(B, K, 3) homologous keypoints in :data:`KEYPOINT_NAMES` order (missing ones are NaN-free copies of
        the nearest present keypoint; use :attr:`keypoint_mask`)."""

    @property
    @abc.abstractmethod
    def keypoint_mask(self) -> torch.Tensor:
        """(K,) bool: which of :data:`KEYPOINT_NAMES` this hand has."""

    @abc.abstractmethod
    def contact_candidates(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """(B, C, 3) contact-candidate points on the palmar side of the finger links."""

    @property
    @abc.abstractmethod
    def contact_candidate_links(self) -> torch.Tensor:
        """(C,) int64 index into :attr:`link_names` of the link each contact candidate moves with."""

    @abc.abstractmethod
    def collision_proxies(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> tuple:
        """Self-collision proxies: ``(centres (B, S, 3), radii (S,), link_index (S,))`` spheres."""

    @property
    def proxy_pairs(self) -> torch.Tensor:
        """(P, 2) int64 pairs of proxy spheres checked for self-collision (default: none)."""
        import torch

        return torch.zeros(0, 2, dtype=torch.long)

    def posed(
        self, q: torch.Tensor, root_pose: torch.Tensor | None = None, samples: SurfaceSamples | None = None
    ) -> PosedHand:
        """Link poses, surface points, contact candidates and proxy spheres of (B, J) poses in one call.

        The default calls the individual methods (each runs FK); rigid hands override it to run FK once.
        Differentiable in ``q`` and ``root_pose``.
        """
        T = self.link_poses(q, root_pose)
        surface = self.surface_points(q, samples, root_pose) if samples is not None else None
        c, r, _ = self.collision_proxies(q, root_pose)
        return PosedHand(T, surface, self.contact_candidates(q, root_pose), c, r)

    @abc.abstractmethod
    def to(self, device=None, dtype=None) -> HandEmbodiment:
        """Return the embodiment on ``device`` / ``dtype`` (float32 or float64)."""
