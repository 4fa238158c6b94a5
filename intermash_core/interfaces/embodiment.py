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

Members
-------
Every hand has the abstract members of :class:`HandEmbodiment` (joint vectors, kinematics, geometry,
annotations, device/dtype, ``info()``). What only some hands have is a named *capability*
(:data:`HAND_CAPABILITIES`): ``hand.capabilities`` lists them and ``hand.require(name, needed_by)`` returns
the member or raises :class:`~intermash_core.errors.UsageError` saying which hand lacks what, and what
needs it.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import TYPE_CHECKING, Any

from ..errors import UsageError

if TYPE_CHECKING:  # pragma: no cover
    import torch

__all__ = [
    "HandEmbodiment",
    "PosedHand",
    "SurfaceSamples",
    "KEYPOINT_NAMES",
    "FINGER_NAMES",
    "HAND_CAPABILITIES",
    "HAND_INFO_KEYS",
    "float64_tensors",
    "place_tensors",
]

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


#: Optional capabilities, each named after the member it provides, with what that member is.
HAND_CAPABILITIES: dict[str, str] = {
    "kinematic_tree": "the hand as a tree of rigid links, joints, collision meshes and finger chains "
    "(KinematicTree, intermash_core.interfaces.kinematics): what a simulator builds an articulation from",
    "description": "the parsed robot description (links, joints, geometry; RobotDescription of the hands plugin)",
    "manifest": "the hand manifest (fingers, mimic relations, annotations; HandManifest of the hands plugin)",
    "collision_meshes": "link -> list of collision meshes (trimesh, link frames)",
    "surface_meshes": "link -> one surface mesh (trimesh, link frame)",
    "vertices": "vertices(q, root_pose) -> (B, V, 3) skinned mesh vertices, with faces (F, 3)",
}

#: Keys every :meth:`HandEmbodiment.info` dict has (a hand may add more).
HAND_INFO_KEYS: tuple[str, ...] = ("name", "dof", "num_joints", "joint_names", "base_link", "fingertips")


def float64_tensors(obj) -> dict[str, torch.Tensor]:
    """The tensor attributes of ``obj`` (a hand built in float64 on the CPU), kept so that :func:`place_tensors`
    derives every device and dtype from them: a hand moved to float32 and back to float64 is then the hand built in
    float64, bit for bit (a cast back would keep float32's rounding, and simulators amplify that)."""
    import torch

    return {k: v for k, v in vars(obj).items() if isinstance(v, torch.Tensor)}


def place_tensors(obj, originals: dict[str, torch.Tensor], device, dtype) -> None:
    """Set ``obj``'s tensor attributes to ``originals`` (from :func:`float64_tensors`) on ``device``, floating ones
    in ``dtype``; tensor attributes made later (not in ``originals``) are cast from their current values."""
    import torch

    for k, v in list(vars(obj).items()):
        if isinstance(v, torch.Tensor):
            v = originals.get(k, v)
            setattr(obj, k, v.to(device=device, dtype=dtype) if v.is_floating_point() else v.to(device))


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
    #: semantic finger names (a subset of :data:`FINGER_NAMES`), in ``fingertip_links`` order
    finger_names: tuple[str, ...]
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

    @property
    def num_joints(self) -> int:
        """J, the length of the full joint vector (``len(joint_names)``)."""
        return len(self.joint_names)

    @property
    def num_dof(self) -> int:
        """D, the number of independent DoF (``len(dof_names)``)."""
        return len(self.dof_names)

    @abc.abstractmethod
    def random_q(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n, J) random configurations inside ``[lower, upper]``, mimic-consistent, on the hand's device and
        dtype; the same ``generator`` state gives the same configurations."""

    @abc.abstractmethod
    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """(B, J) -> (B, J) joint vector clamped into ``[lower, upper]`` (idempotent; differentiable inside)."""

    def mimic_residual(self, q: torch.Tensor) -> torch.Tensor:
        """(B, J - D) how far the joints outside ``dof_names`` are from their mimic relations (0 when
        consistent; (B, 0) for a hand without mimic joints). Default: ``q - expand(reduce(q))`` on those
        joints, in ``joint_names`` order."""
        dof = set(self.dof_names)
        idx = [i for i, n in enumerate(self.joint_names) if n not in dof]
        return (q - self.expand(self.reduce(q)))[:, idx]  # (B, J - D)

    # -- device and dtype ---------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def dtype(self) -> torch.dtype:
        """Floating dtype of every tensor the hand returns (float32 or float64)."""

    @property
    @abc.abstractmethod
    def device(self) -> torch.device:
        """Device of every tensor the hand returns."""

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

    def link_index(self, name: str) -> int:
        """Index of link ``name`` in :attr:`link_names` (a ``ValueError`` for unknown names)."""
        return self.link_names.index(name)

    @abc.abstractmethod
    def joint_frames(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> tuple:
        """Where each joint of the full joint vector is and what it rotates about, in the world frame.

        Parameters
        ----------
        q : Tensor
            (B, J) full joint vector.
        root_pose : Tensor, optional
            (B, 4, 4) pose of ``base_link``.

        Returns
        -------
        tuple of Tensor
            ``(positions (B, J, 3), axes (B, J, 3))``: each joint's position (the origin of the link it moves)
            and its unit axis (rotation axis, or sliding direction for prismatic joints).
        """

    @property
    @abc.abstractmethod
    def palm_normal(self) -> torch.Tensor:
        """(3,) unit vector in the base-link frame pointing out of the palm (the side the fingers close to)."""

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

    @abc.abstractmethod
    def self_penetration(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) self-penetration depth in metres: the sum over :attr:`proxy_pairs` of
        ``max(0, r_i + r_j - |c_i - c_j|)`` (0 without pairs)."""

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

    # -- description and capabilities ---------------------------------------------------------------
    @abc.abstractmethod
    def info(self) -> dict:
        """A JSON-serialisable summary (what ``intermash hand show`` prints), with at least the keys of
        :data:`HAND_INFO_KEYS`: ``name``, ``dof`` (D), ``num_joints`` (J), ``joint_names``, ``base_link`` and
        ``fingertips`` (the fingertip links)."""

    @property
    def capabilities(self) -> frozenset[str]:
        """The optional members (:data:`HAND_CAPABILITIES`) this hand provides (default: none)."""
        return frozenset()

    def source_files(self) -> tuple[str, ...]:
        """The files the hand is made from (e.g. its manifest and its URDF/MJCF; MANO: its model file), for
        content hashes and caches; default: none. A path may name a file that does not exist (a hash then uses
        the path itself)."""
        return ()

    def require(self, capability: str, needed_by: str = "this operation") -> Any:
        """The member named ``capability``, or a :class:`~intermash_core.errors.UsageError` naming the hand,
        the missing capability and ``needed_by`` (what needs it, e.g. ``"the SAPIEN evaluator"``)."""
        if capability not in HAND_CAPABILITIES:
            raise UsageError(
                f"{needed_by} asks hands for {capability!r}, which is not a hand capability; "
                f"known capabilities: {', '.join(HAND_CAPABILITIES)}"
            )
        if capability not in self.capabilities:
            has = ", ".join(sorted(self.capabilities)) or "none"
            raise UsageError(
                f"hand {self.name!r} does not provide {capability!r} ({HAND_CAPABILITIES[capability]}), which "
                f"{needed_by} needs (this hand provides: {has}); use a hand that provides {capability!r}"
            )
        return getattr(self, capability)
