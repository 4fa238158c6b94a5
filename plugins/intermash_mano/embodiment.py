"""A MANO hand behind the :class:`~intermash_core.interfaces.HandEmbodiment` interface.

Joint vector: 15 joints x 3 axis-angle components (45, radians), named ``<joint>_x|y|z`` in MANO joint
order (index1..3, middle1..3, pinky1..3, ring1..3, thumb1..3). Shape: ``betas`` from the config.
Links are the 16 MANO joints; a link frame sits at its posed joint with the accumulated rotation, so rigid
annotations (keypoints, proxies) follow FK, and surface points follow linear-blend skinning exactly.

Build one with :meth:`ManoHand.from_model_file`: it reads the model file (:mod:`.model`) and derives the rig
(:mod:`.rig`); the constructor takes the derived :class:`~.rig.ManoRig` and does no file I/O.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from intermash_core.dtypes import torch_dtype
from intermash_core.geometry.sampling import sample_surface
from intermash_core.interfaces.embodiment import (
    KEYPOINT_NAMES,
    HandEmbodiment,
    SurfaceSamples,
    float64_tensors,
    place_tensors,
)

from .model import load_mano_model
from .rig import FINGER_JOINTS, MANO_JOINTS, MANO_TIPS, ManoRig, build_rig

__all__ = ["ManoHand", "MANO_JOINTS", "MANO_TIPS"]

#: the axis-angle components of each finger joint; ``joint_frames`` axes are these parent-frame unit vectors
_AXES = "xyz"
#: random_q draws each axis-angle component uniformly in [-RANDOM_Q_RANGE, RANDOM_Q_RANGE] (rad)
RANDOM_Q_RANGE = 0.6
CAPABILITIES = frozenset({"vertices"})


def _rodrigues(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3).

    Kept instead of :func:`intermash_core.geometry.rotations.axis_angle_to_matrix`: both agree to 1e-12 for
    angles >= 1e-8 rad, but the core function returns the identity below 1e-8 rad, so its gradient at the
    rest pose (q = 0, MANO's template) is zero; this one keeps the exact gradient there (a test checks both).
    """
    theta = aa.norm(dim=-1, keepdim=True).clamp_min(1e-12)  # (..., 1)
    k = aa / theta
    K = torch.zeros(*aa.shape[:-1], 3, 3, dtype=aa.dtype, device=aa.device)
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(K)
    return eye + s * K + (1 - c) * (K @ K)


class ManoHand(HandEmbodiment):
    """Differentiable MANO (pose and shape), batched, CPU/CUDA, float32/float64.

    Parameters
    ----------
    rig : ManoRig
        The shaped model and its annotations (:func:`~.rig.build_rig`).
    name
        Registered name.
    model_path
        The model file the rig came from (reported by :meth:`info`).
    device, dtype
        Where tensors live; use :meth:`to` to move.
    """

    rigid_surface = False

    def __init__(self, rig: ManoRig, name="mano", model_path="", device="cpu", dtype="float32"):
        f64 = torch.float64
        self.name = name
        self.model_path = str(model_path)
        self.betas = rig.betas
        self._v_shaped, self._J = rig.v_shaped, rig.J
        self._posedirs = rig.posedirs  # (135, V*3)
        self._weights = rig.weights
        self.faces = rig.faces
        self._parents = list(rig.parents)
        self.link_names = MANO_JOINTS
        self.base_link = "wrist"
        self.joint_names = tuple(f"{j}_{a}" for j in MANO_JOINTS[1:] for a in _AXES)
        self.dof_names = self.joint_names
        self._lower = torch.full((45,), -math.pi, dtype=f64)
        self._upper = torch.full((45,), math.pi, dtype=f64)
        self._template = torch.zeros(45, dtype=f64)
        self._tip_vid = dict(rig.tip_vid)
        self.fingertip_links = tuple(MANO_JOINTS[FINGER_JOINTS[f][2]] for f in FINGER_JOINTS)
        self.finger_names = tuple(FINGER_JOINTS)
        self._palm_normal = rig.palm_normal
        self._cc_link, self._cc_local = rig.cc_link, rig.cc_local
        self._px_link, self._px_local, self._px_radius = rig.px_link, rig.px_local, rig.px_radius
        self._proxy_pairs = rig.proxy_pairs
        self._kp_link, self._kp_local = rig.kp_link, rig.kp_local
        self._kp_mask = torch.ones(len(KEYPOINT_NAMES), dtype=torch.bool)
        # joint j moves link j // 3 + 1 about axis j % 3 of that link's parent frame
        self._joint_link = torch.arange(45) // 3 + 1
        self._joint_parent = torch.tensor([self._parents[k] for k in self._joint_link.tolist()])
        self._joint_axis = torch.arange(45) % 3
        self._device, self._dtype = torch.device("cpu"), f64
        self._samples: dict = {}
        self._move(torch.device(device), torch_dtype(dtype, f"hand {name!r}"))

    @classmethod
    def from_model_file(
        cls,
        model_path,
        betas=None,
        name="mano",
        palm_hint=(0.0, -1.0, 0.0),
        device="cpu",
        dtype="float32",
        fingertip_vertices=None,
    ) -> ManoHand:
        """Read a MANO model file (``.pkl`` or ``.npz``), shape it with ``betas`` and build the hand.

        ``palm_hint`` orients the palm normal; ``fingertip_vertices`` overrides :data:`MANO_TIPS`.
        """
        arrays = load_mano_model(model_path)
        rig = build_rig(arrays, betas, palm_hint, fingertip_vertices, source=str(model_path))
        return cls(rig, name=name, model_path=model_path, device=device, dtype=dtype)

    def _move(self, device, dtype):
        """Every tensor from the float64 originals kept at construction (``place_tensors``), on ``device`` in
        ``dtype``."""
        if not hasattr(self, "_f64"):  # first call, from __init__: everything is float64 on the CPU
            self._f64 = float64_tensors(self)
        place_tensors(self, self._f64, device, dtype)
        self._device, self._dtype = device, dtype
        self._samples = {}

    def to(self, device=None, dtype=None):
        dt = torch_dtype(dtype, f"hand {self.name!r}") if dtype is not None else self._dtype
        dev = torch.device(device) if device is not None else self._device
        new = copy.copy(self)
        new._move(dev, dt)
        return new

    @property
    def dtype(self):
        return self._dtype

    @property
    def device(self):
        return self._device

    @property
    def capabilities(self) -> frozenset[str]:
        return CAPABILITIES

    def source_files(self) -> tuple[str, ...]:
        """The MANO model file."""
        return (self.model_path,)

    # -- joint vectors --------------------------------------------------------------------------------
    @property
    def lower(self):
        return self._lower

    @property
    def upper(self):
        return self._upper

    @property
    def template_q(self):
        return self._template

    @property
    def palm_normal(self):
        """(3,) wrist-frame unit normal of the plane of the non-thumb finger joints, on the palm side."""
        return self._palm_normal

    def expand(self, q_dof):
        return q_dof

    def reduce(self, q):
        return q

    def clamp(self, q):
        """(B, 45) clamped to [-pi, pi] per axis-angle component."""
        return torch.maximum(torch.minimum(q, self._upper.to(q)), self._lower.to(q))

    def random_q(self, n, generator=None):
        """(n, 45) random small poses (|axis-angle| <= 0.6 per component), for tests and sampling."""
        u = (
            torch.rand(n, 45, generator=generator, dtype=torch.float64) * (2 * RANDOM_Q_RANGE)
            - RANDOM_Q_RANGE
        )
        return u.to(self._device, self._dtype)

    # -- skinning -----------------------------------------------------------------------------------
    def _transforms(self, q):
        """(B, 16, 4, 4) skinning transforms and (B, 16, 3, 3) accumulated rotations."""
        B = q.shape[0]
        R = _rodrigues(q.reshape(B, 15, 3))  # (B, 15, 3, 3)
        eye = torch.eye(3, dtype=q.dtype, device=q.device).expand(B, 1, 3, 3)
        R = torch.cat([eye, R], dim=1)  # (B, 16, 3, 3); the wrist's orientation comes from root_pose
        J = self._J.to(q)
        G = [None] * 16
        for k in range(16):
            p = self._parents[k]
            T = torch.zeros(B, 4, 4, dtype=q.dtype, device=q.device)
            T[:, :3, :3] = R[:, k]
            T[:, :3, 3] = J[k] - (J[p] if p >= 0 else torch.zeros_like(J[k]))
            T[:, 3, 3] = 1
            G[k] = T if p < 0 else G[p] @ T
        G = torch.stack(G, dim=1)  # (B, 16, 4, 4): link frames (origin at posed joint)
        return G, R

    def link_poses(self, q, root_pose=None):
        G, _ = self._transforms(q)
        G = G.clone()
        G[..., :3, 3] = G[..., :3, 3] - self._J[0].to(q)  # wrist joint at the origin of the base frame
        if root_pose is not None:
            G = root_pose[:, None].to(G) @ G
        return G

    def joint_frames(self, q, root_pose=None):
        """Positions (B, 45, 3): the posed joint (its link's origin); axes (B, 45, 3): the x/y/z unit vector of
        the parent link's frame the component rotates about (exact when the joint's other components are 0)."""
        T = self.link_poses(q, root_pose)  # (B, 16, 4, 4)
        pos = T[:, self._joint_link, :3, 3]  # (B, 45, 3)
        Rt = T[:, self._joint_parent, :3, :3].transpose(-1, -2)  # (B, 45, 3, 3): rows = parent frame axes
        axes = Rt[:, torch.arange(45, device=Rt.device), self._joint_axis]  # (B, 45, 3): column j % 3
        return pos, axes

    def vertices(self, q, root_pose=None):
        """(B, V, 3) skinned vertices (pose blend shapes included)."""
        B = q.shape[0]
        G, R = self._transforms(q)
        feat = (R[:, 1:] - torch.eye(3, dtype=q.dtype, device=q.device)).reshape(B, -1)  # (B, 135)
        v = self._v_shaped.to(q) + (feat @ self._posedirs.to(q)).reshape(B, -1, 3)  # (B, V, 3)
        A = G.clone()
        A[..., :3, 3] = G[..., :3, 3] - torch.einsum("bkij,kj->bki", G[..., :3, :3], self._J.to(q))
        T = torch.einsum("vk,bkij->bvij", self._weights.to(q), A)  # (B, V, 4, 4)
        out = torch.einsum("bvij,bvj->bvi", T[..., :3, :3], v) + T[..., :3, 3] - self._J[0].to(q)
        if root_pose is not None:
            out = torch.einsum("bij,bvj->bvi", root_pose[:, :3, :3].to(out), out) + root_pose[
                :, None, :3, 3
            ].to(out)
        return out

    def surface_samples(self, n, seed=0, links="representation"):
        key = (n, seed)
        if key not in self._samples:
            rng = np.random.default_rng(seed)
            v = self._v_shaped.double().cpu().numpy()
            f = self.faces.cpu().numpy()
            tri = v[f]
            _, fi, bary, pts = sample_surface([tri], n, rng)  # (n,) faces, (n, 3) barycentric, (n, 3) points
            nrm = np.cross(tri[fi, 1] - tri[fi, 0], tri[fi, 2] - tri[fi, 0])
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True).clip(1e-12)
            wts = self._weights.double().cpu().numpy()
            link = (wts[f[fi]] * bary[..., None]).sum(1).argmax(1)
            J = self._J.double().cpu().numpy()
            self._samples[key] = SurfaceSamples(
                link_index=torch.as_tensor(link, device=self._device),
                face_index=torch.as_tensor(fi, device=self._device),
                barycentric=torch.as_tensor(bary, dtype=self._dtype, device=self._device),
                local=torch.as_tensor(pts - J[link], dtype=self._dtype, device=self._device),
                normal=torch.as_tensor(nrm, dtype=self._dtype, device=self._device),
            )
        return self._samples[key]

    def surface_points(self, q, samples, root_pose=None):
        """Skinned points: barycentric combination of the skinned face vertices (exact LBS)."""
        v = self.vertices(q, root_pose)  # (B, V, 3)
        tri = v[:, self.faces[samples.face_index]]  # (B, P, 3, 3)
        return torch.einsum("pj,bpjd->bpd", samples.barycentric.to(v), tri)

    def _pose_points(self, T, link, local):
        Tl = T[:, link]
        return torch.einsum("bpij,pj->bpi", Tl[..., :3, :3], local.to(T)) + Tl[..., :3, 3]

    def keypoints(self, q, root_pose=None):
        return self._pose_points(self.link_poses(q, root_pose), self._kp_link, self._kp_local)

    @property
    def keypoint_mask(self):
        return self._kp_mask

    def contact_candidates(self, q, root_pose=None):
        return self._pose_points(self.link_poses(q, root_pose), self._cc_link, self._cc_local)

    @property
    def contact_candidate_links(self):
        return self._cc_link

    @property
    def proxy_pairs(self):
        return self._proxy_pairs

    def collision_proxies(self, q, root_pose=None):
        c = self._pose_points(self.link_poses(q, root_pose), self._px_link, self._px_local)
        return c, self._px_radius, self._px_link

    def self_penetration(self, q, root_pose=None):
        c, r, _ = self.collision_proxies(q, root_pose)
        p = self._proxy_pairs
        d = (c[:, p[:, 0]] - c[:, p[:, 1]]).norm(dim=-1)
        return torch.relu(r[p[:, 0]] + r[p[:, 1]] - d).sum(-1)

    def info(self):
        return {
            "name": self.name,
            "model": self.model_path,
            "dof": 45,
            "num_joints": 45,
            "joint_names": list(self.joint_names),
            "base_link": self.base_link,
            "fingertips": list(self.fingertip_links),
            "betas": self.betas.tolist(),
        }
