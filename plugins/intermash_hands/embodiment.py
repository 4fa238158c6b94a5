"""The one generic hand embodiment: any URDF or MJCF hand plus its manifest, on torch.

Kinematics come from pytorch-kinematics (batched, differentiable, CPU/CUDA, float32/float64). Mimic joints,
which pytorch-kinematics ignores, are handled here: the full joint vector is built from the independent DoF.
All geometry (surface samples, keypoints, contact candidates, proxies) is stored in link frames, so it
follows FK exactly at any pose.

Building a hand is two steps: :meth:`Embodiment.from_manifest` (or :func:`load_embodiment`, cached) reads
the description, mirrors it if the manifest says so and derives the fields the manifest leaves empty; the
constructor only turns that already-derived data into tensors (no file I/O).
"""

from __future__ import annotations

import copy
import math
from functools import cached_property
from pathlib import Path

import numpy as np
import torch

from intermash_core.dtypes import torch_dtype
from intermash_core.errors import HandAssetError, UsageError
from intermash_core.files import sha256_file
from intermash_core.geometry.rigid import invert_rigid, pose_link_points
from intermash_core.interfaces.embodiment import (
    KEYPOINT_NAMES,
    HandEmbodiment,
    PosedHand,
    SurfaceSamples,
    float64_tensors,
    place_tensors,
)
from intermash_core.interfaces.kinematics import KinematicTree, TreeJoint

from .derive import SPREAD_ALIGNMENT, fill_manifest
from .description import load_description
from .geometry import link_meshes, merge, sample_surface, surface_link_meshes
from .kinematics_backend import pk, pkf, tf
from .manifest import HandManifest, load_manifest
from .mirror import mirror_description
from .robot_model import RobotDescription

__all__ = ["Embodiment", "load_embodiment"]

#: what every Embodiment offers beyond the required interface (see HAND_CAPABILITIES)
CAPABILITIES = frozenset({"kinematic_tree", "description", "manifest", "collision_meshes", "surface_meshes"})


def _build_chain(desc: RobotDescription):
    """A pytorch-kinematics chain built directly from the description, in float64.

    (pytorch-kinematics' own URDF reader parses joint origins in float32, which would cap FK precision at
    ~1e-7 m even in float64.)
    """
    f64 = torch.float64

    def tf_of(T):
        return tf.Transform3d(matrix=torch.as_tensor(T, dtype=f64)[None], dtype=f64)

    def rec(parent_frame):
        kids = []
        for j in desc.children(parent_frame.name):
            jt = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}.get(
                j.type, "fixed"
            )
            limits = (j.lower, j.upper) if j.lower is not None and j.upper is not None else None
            fr = pkf.Frame(j.child)
            fr.joint = pkf.Joint(
                j.name,
                offset=tf_of(j.origin),
                joint_type=jt,
                axis=[float(a) for a in j.axis],
                dtype=f64,
                limits=limits,
            )
            fr.link = pkf.Link(j.child, offset=tf_of(np.eye(4)))
            fr.children = rec(fr)
            kids.append(fr)
        return kids

    try:
        root = pkf.Frame(desc.root)
        root.joint = pkf.Joint(dtype=f64)
        root.link = pkf.Link(desc.root, offset=tf_of(np.eye(4)))
        root.children = rec(root)
        return pk.chain.Chain(root, dtype=f64)
    except Exception as exc:
        raise HandAssetError(f"{desc.path}: pytorch-kinematics cannot build the chain: {exc}") from None


def _check_derived(manifest: HandManifest) -> None:
    """The constructor needs a derived manifest; say which field is missing and how to get one."""
    for field in ("base_link", "joint_names", "fingers", "palm_normal"):
        if not getattr(manifest, field):
            raise HandAssetError(
                f"{manifest.manifest_path}: {field} is not set; build the hand with Embodiment.from_manifest "
                f"or load_embodiment, which derive the fields a manifest leaves empty"
            )


class Embodiment(HandEmbodiment):
    """A hand built from a derived manifest and its robot description.

    Parameters
    ----------
    manifest : HandManifest
        Every derived field filled (:func:`~.derive.fill_manifest`); kept as ``self.manifest``.
    description : RobotDescription
        The loaded (and, if the manifest says so, mirrored) description the manifest refers to.
    device, dtype
        Where tensors live; use :meth:`to` to move.

    Use :meth:`from_manifest` or :func:`load_embodiment` to build one from files.
    """

    def __init__(self, manifest: HandManifest, description: RobotDescription, device="cpu", dtype="float32"):
        if not isinstance(description, RobotDescription):
            raise UsageError(
                f"Embodiment(manifest, description, ...) needs the loaded RobotDescription, got "
                f"{type(description).__name__}; use Embodiment.from_manifest(manifest) to load and derive it"
            )
        _check_derived(manifest)
        self.manifest = manifest
        self.description = description
        self.name = manifest.name
        self.base_link = manifest.base_link
        self.joint_names = tuple(manifest.joint_names)
        self.link_names = tuple(description.dfs_links())
        self._link_idx = {n: i for i, n in enumerate(self.link_names)}
        self.fingertip_links = tuple(f.tip_link for f in manifest.fingers.values())
        self.finger_names = tuple(manifest.fingers)
        self._init_mimic(manifest)
        self._init_joints(description)
        self._init_chain(description)
        self._init_annotations(manifest)
        self._palm_normal = torch.tensor(manifest.palm_normal, dtype=torch.float64)
        self._device = torch.device("cpu")
        self._dtype = torch.float64
        self._samples_cache: dict = {}
        self._to_inplace(torch.device(device), torch_dtype(dtype, f"hand {self.name!r}"))
        self._proxy_pairs = self._compute_proxy_pairs()

    # -- factories ------------------------------------------------------------------------------------
    @classmethod
    def from_manifest(cls, manifest: HandManifest, device="cpu", dtype="float32") -> Embodiment:
        """Load the manifest's description (mirrored if ``mirror`` is set), derive the fields the manifest
        leaves empty (on a copy: ``manifest`` is not changed) and build the hand."""
        desc = load_description(manifest.model_path, manifest.format, manifest.mjcf_root_body)
        if manifest.mirror:
            desc = mirror_description(desc, manifest.mirror)
        derived = fill_manifest(copy.deepcopy(manifest), desc)
        return cls(derived, desc, device=device, dtype=dtype)

    # -- construction steps (tensors from the derived data) -------------------------------------------
    def _init_mimic(self, manifest: HandManifest) -> None:
        """Independent DoF and the mimic relations as index/coefficient tensors."""
        mimic = manifest.mimic
        self.dof_names = tuple(n for n in self.joint_names if n not in mimic)
        jidx = {n: i for i, n in enumerate(self.joint_names)}
        for jn, md in mimic.items():
            if md["source"] in mimic:
                raise HandAssetError(
                    f"{manifest.manifest_path}: mimic.{jn} mimics another mimic joint; chain them to the source"
                )
        self._dof_idx = torch.tensor([jidx[n] for n in self.dof_names], dtype=torch.long)
        self._mimic_idx = torch.tensor([jidx[n] for n in mimic], dtype=torch.long)
        self._mimic_src = torch.tensor([jidx[md["source"]] for md in mimic.values()], dtype=torch.long)
        self._mimic_mult = torch.tensor(
            [float(md["multiplier"]) for md in mimic.values()], dtype=torch.float64
        )
        self._mimic_off = torch.tensor(
            [float(md.get("offset", 0.0)) for md in mimic.values()], dtype=torch.float64
        )

    def _init_joints(self, desc: RobotDescription) -> None:
        """Limits (continuous joints: [-pi, pi]), template pose, and each joint's child link and axis."""
        lo, hi = [], []
        for n in self.joint_names:
            j = desc.joint(n)
            if j.type == "continuous":
                lo.append(-math.pi), hi.append(math.pi)
            else:
                lo.append(float(j.lower)), hi.append(float(j.upper))
        self._lower = torch.tensor(lo, dtype=torch.float64)
        self._upper = torch.tensor(hi, dtype=torch.float64)
        self._template = torch.tensor(
            [self.manifest.template_q.get(n, 0.0) for n in self.joint_names], dtype=torch.float64
        )
        self._joint_child = tuple(desc.joint(n).child for n in self.joint_names)
        self._joint_axis = torch.tensor(
            np.stack([desc.joint(n).axis for n in self.joint_names]), dtype=torch.float64
        )

    def _init_chain(self, desc: RobotDescription) -> None:
        """The pytorch-kinematics chain and the map from the full joint vector to its parameters."""
        self._chain = _build_chain(desc)
        pk_names = list(self._chain.get_joint_parameter_names())
        missing = [n for n in self.joint_names if n not in pk_names]
        if missing:
            raise HandAssetError(f"{desc.path}: joints {missing} are not in the kinematic chain")
        self._pk_n = len(pk_names)
        self._pk_from_full = torch.tensor([pk_names.index(n) for n in self.joint_names], dtype=torch.long)
        frame_names = set(self._chain.get_frame_names(exclude_fixed=False))
        absent = [ln for ln in self.link_names if ln not in frame_names]
        if absent:
            raise HandAssetError(f"{desc.path}: links {absent[:5]} are not frames of the kinematic chain")

    def _link_of(self, manifest: HandManifest, ln: str, field: str) -> int:
        if ln not in self._link_idx:
            raise HandAssetError(f"{manifest.manifest_path}: {field} {ln!r}, not a link")
        return self._link_idx[ln]

    def _init_annotations(self, manifest: HandManifest) -> None:
        """Keypoints, contact candidates, collision proxies and representation links, in link frames."""
        self._kp_mask = torch.tensor([k in manifest.keypoints for k in KEYPOINT_NAMES])
        kl, kx = [], []
        wrist = manifest.keypoints.get("wrist")
        if wrist is None:
            raise HandAssetError(f"{manifest.manifest_path}: keypoints.wrist is missing")
        for k in KEYPOINT_NAMES:
            kp = manifest.keypoints.get(
                k, wrist
            )  # absent keypoints copy the wrist (keypoint_mask says which)
            if kp["link"] not in self._link_idx:
                raise HandAssetError(
                    f"{manifest.manifest_path}: keypoints.{k}.link {kp['link']!r} is not a link"
                )
            kl.append(self._link_idx[kp["link"]])
            kx.append([float(v) for v in kp["xyz"]])
        self._kp_link = torch.tensor(kl, dtype=torch.long)
        self._kp_local = torch.tensor(kx, dtype=torch.float64)  # (K, 3)
        cl, cx = [], []
        for ln, pts in manifest.contact_candidates.items():
            idx = self._link_of(manifest, ln, "contact_candidates names link")
            for p in pts:
                cl.append(idx)
                cx.append([float(v) for v in p])
        self._cc_link = torch.tensor(cl, dtype=torch.long)
        self._cc_local = torch.tensor(cx, dtype=torch.float64).reshape(-1, 3)  # (C, 3)
        pl, px, pr = [], [], []
        for pd in manifest.collision_proxies:
            pl.append(self._link_of(manifest, pd["link"], "collision_proxies names link"))
            px.append([float(v) for v in pd["xyz"]])
            pr.append(float(pd["radius"]))
        self._px_link = torch.tensor(pl, dtype=torch.long)
        self._px_local = torch.tensor(px, dtype=torch.float64).reshape(-1, 3)  # (S, 3)
        self._px_radius = torch.tensor(pr, dtype=torch.float64)  # (S,)
        for ln in manifest.representation_links:
            self._link_of(manifest, ln, "representation_links names")
        self.representation_links = tuple(manifest.representation_links)

    # -- device / dtype -------------------------------------------------------------------------------
    def _to_inplace(self, device, dtype) -> None:
        """Every tensor (and the FK chain) from the float64 originals kept at construction, on ``device`` in
        ``dtype`` (:func:`~intermash_core.interfaces.embodiment.place_tensors`)."""
        if not hasattr(self, "_f64"):  # first call, from __init__: everything is float64 on the CPU
            self._f64 = float64_tensors(self)
            self._chain_f64 = copy.deepcopy(self._chain)
        place_tensors(self, self._f64, device, dtype)
        self._chain = copy.deepcopy(self._chain_f64).to(dtype=dtype, device=device)
        self._device, self._dtype = device, dtype
        self._samples_cache = {}

    def to(self, device=None, dtype=None) -> Embodiment:
        device = self._device if device is None else torch.device(device)
        dtype = self._dtype if dtype is None else torch_dtype(dtype, f"hand {self.name!r}")
        if device == self._device and dtype == self._dtype:
            return self
        new = copy.copy(self)
        new._to_inplace(device, dtype)
        return new

    @property
    def device(self) -> torch.device:
        return self._device

    @property
    def dtype(self) -> torch.dtype:
        return self._dtype

    @property
    def capabilities(self) -> frozenset[str]:
        return CAPABILITIES

    # -- joint vectors --------------------------------------------------------------------------------
    @property
    def lower(self) -> torch.Tensor:
        return self._lower

    @property
    def upper(self) -> torch.Tensor:
        return self._upper

    @property
    def template_q(self) -> torch.Tensor:
        return self._template

    @property
    def palm_normal(self) -> torch.Tensor:
        """(3,) base-frame unit vector out of the palm (the manifest's ``palm_normal``)."""
        return self._palm_normal

    def expand(self, q_dof: torch.Tensor) -> torch.Tensor:
        """(B, D) independent DoF -> (B, J) full joint vector (mimic joints = multiplier * source + offset)."""
        B = q_dof.shape[0]
        q = q_dof.new_zeros(B, self.num_joints)
        q = q.index_copy(1, self._dof_idx, q_dof)  # (B, J)
        if len(self._mimic_idx):
            src = q[:, self._mimic_src] * self._mimic_mult.to(q) + self._mimic_off.to(q)  # (B, M)
            q = q.index_copy(1, self._mimic_idx, src)
        return q

    def reduce(self, q: torch.Tensor) -> torch.Tensor:
        """(B, J) full joint vector -> (B, D) independent DoF."""
        return q[:, self._dof_idx]

    def mimic_residual(self, q: torch.Tensor) -> torch.Tensor:
        """(B, M) how far mimic joints are from their relation (0 for a consistent vector), manifest order."""
        if not len(self._mimic_idx):
            return q.new_zeros(q.shape[0], 0)
        return q[:, self._mimic_idx] - (
            q[:, self._mimic_src] * self._mimic_mult.to(q) + self._mimic_off.to(q)
        )

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """(B, J) clamped to the joint limits."""
        return torch.maximum(torch.minimum(q, self._upper.to(q)), self._lower.to(q))

    def random_q(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n, J) uniform random configurations within the limits, mimic-consistent."""
        u = torch.rand(n, self.num_dof, generator=generator, dtype=torch.float64)  # (n, D)
        lo, hi = self._lower[self._dof_idx].cpu().double(), self._upper[self._dof_idx].cpu().double()
        q_dof = (lo + u * (hi - lo)).to(device=self._device, dtype=self._dtype)
        return self.expand(q_dof)

    # -- kinematics -----------------------------------------------------------------------------------
    def link_poses(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """(B, J) -> (B, L, 4, 4) link poses (base-link frame, or ``root_pose @ ...``)."""
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise ValueError(f"{self.name}: q must be (B, {self.num_joints}), got {tuple(q.shape)}")
        B = q.shape[0]
        th = q.new_zeros(B, self._pk_n)
        th = th.index_copy(1, self._pk_from_full, q)  # (B, n_pk); virtual root joints stay 0
        fk = self._chain.forward_kinematics(th)
        T = torch.stack([fk[n].get_matrix() for n in self.link_names], dim=1)  # (B, L, 4, 4)
        inv = invert_rigid(T[:, self._link_idx[self.base_link]])  # (B, 4, 4)
        T = inv[:, None] @ T
        if root_pose is not None:
            T = root_pose[:, None].to(T) @ T
        return T

    def link_index(self, name: str) -> int:
        return self._link_idx[name]

    def joint_frames(self, q: torch.Tensor, root_pose: torch.Tensor | None = None):
        """Joint positions (B, J, 3) and unit axes (B, J, 3) in the world frame (the joint's child frame)."""
        T = self.link_poses(q, root_pose)
        idx = torch.tensor([self._link_idx[c] for c in self._joint_child], device=q.device)
        Tj = T[:, idx]  # (B, J, 4, 4)
        axes = torch.einsum("bjik,jk->bji", Tj[..., :3, :3], self._joint_axis.to(T))
        return Tj[..., :3, 3], axes

    # -- geometry -------------------------------------------------------------------------------------
    @cached_property
    def surface_meshes(self) -> dict:
        """Surface meshes (trimesh, link frames) per link: the manifest's ``surface`` geometry (visual by
        default, falling back to collision; ``surface: collision`` the other way round)."""
        return {k: merge(v) for k, v in surface_link_meshes(self.description, self.manifest.surface).items()}

    @cached_property
    def collision_meshes(self) -> dict:
        """Collision meshes per link (lists of trimesh), what a simulator collides with: the collision
        geometry, falling back to visual (``collides: visual``: the visual meshes, falling back to collision)."""
        return link_meshes(self.description, "surface" if self.manifest.collides == "visual" else "collision")

    @cached_property
    def kinematic_tree(self) -> KinematicTree:
        """The description's link tree with collision meshes and the manifest's fingers and mimic relations."""
        desc, m = self.description, self.manifest
        joints = {}
        for j in desc.joints:
            lo = None if j.lower is None else float(j.lower)
            hi = None if j.upper is None else float(j.upper)
            effort = float(j.effort) if j.effort else None
            joints.setdefault(
                j.child, TreeJoint(j.name, j.type, j.parent, j.child, j.origin, j.axis, lo, hi, effort)
            )
        fingers = {
            k: tuple(dict.fromkeys([*f.links, f.tip_link])) for k, f in m.fingers.items()
        }  # tip last, no repeats
        mimic = {
            n: (md["source"], float(md["multiplier"]), float(md.get("offset", 0.0)))
            for n, md in m.mimic.items()
        }
        inertials = {n: lk.inertial for n, lk in desc.links.items() if lk.inertial is not None}
        return KinematicTree(
            desc.root, tuple(desc.dfs_links()), joints, self.collision_meshes, fingers, mimic, inertials
        )

    def source_files(self) -> tuple[str, ...]:
        """The manifest and the URDF/MJCF it names."""
        return (str(self.manifest.manifest_path), str(self.manifest.model_path))

    def surface_samples(self, n: int, seed: int = 0, links: str = "representation") -> SurfaceSamples:
        key = (n, seed, links)
        if key not in self._samples_cache:
            names = self.representation_links if links == "representation" else tuple(self.surface_meshes)
            names = [ln for ln in names if ln in self.surface_meshes]
            meshes = [self.surface_meshes[ln] for ln in names]
            mi, fi, bary, pts, nrm = sample_surface(meshes, n, seed)
            link_index = torch.tensor(
                [self._link_idx[names[i]] for i in mi], dtype=torch.long, device=self._device
            )
            self._samples_cache[key] = SurfaceSamples(
                link_index=link_index,
                face_index=torch.as_tensor(fi, device=self._device),
                barycentric=torch.as_tensor(bary, dtype=self._dtype, device=self._device),
                local=torch.as_tensor(pts, dtype=self._dtype, device=self._device),
                normal=torch.as_tensor(nrm, dtype=self._dtype, device=self._device),
            )
        return self._samples_cache[key]

    def _pose_points(self, T: torch.Tensor, link: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        return pose_link_points(T, link, local)  # (B, P, 3)

    def keypoints(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        return self._pose_points(self.link_poses(q, root_pose), self._kp_link, self._kp_local)  # (B, K, 3)

    @property
    def keypoint_mask(self) -> torch.Tensor:
        return self._kp_mask

    def contact_candidates(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        return self._pose_points(self.link_poses(q, root_pose), self._cc_link, self._cc_local)  # (B, C, 3)

    @property
    def contact_candidate_links(self) -> torch.Tensor:
        """(C,) link index of each contact candidate."""
        return self._cc_link

    def collision_proxies(self, q: torch.Tensor, root_pose: torch.Tensor | None = None):
        c = self._pose_points(self.link_poses(q, root_pose), self._px_link, self._px_local)  # (B, S, 3)
        return c, self._px_radius, self._px_link

    def posed(self, q: torch.Tensor, root_pose: torch.Tensor | None = None, samples=None) -> PosedHand:
        """One FK pass for link poses, surface samples, contact candidates and proxy spheres."""
        T = self.link_poses(q, root_pose)  # (B, L, 4, 4)
        surface = pose_link_points(T, samples.link_index, samples.local) if samples is not None else None
        return PosedHand(
            T,
            surface,
            self._pose_points(T, self._cc_link, self._cc_local),  # (B, C, 3)
            self._pose_points(T, self._px_link, self._px_local),  # (B, S, 3)
            self._px_radius,
        )

    @property
    def proxy_pairs(self) -> torch.Tensor:
        """(P, 2) sphere pairs checked for self-collision: different, non-adjacent links, apart at the template."""
        return self._proxy_pairs

    def _compute_proxy_pairs(self) -> torch.Tensor:
        S = len(self._px_link)
        if S < 2:
            return torch.zeros(0, 2, dtype=torch.long)
        parent = {}
        for j in self.description.joints:
            parent[j.child] = j.parent
        links = [self.link_names[i] for i in self._px_link.tolist()]
        c, r, _ = self.collision_proxies(self._template[None].to(self._dtype))
        c = c[0].double().cpu()
        r = r.double().cpu()
        ii, jj = torch.triu_indices(S, S, 1)
        keep = []
        for a, b in zip(ii.tolist(), jj.tolist()):
            la, lb = links[a], links[b]
            if la == lb or parent.get(la) == lb or parent.get(lb) == la:
                continue
            if float((c[a] - c[b]).norm()) < float(r[a] + r[b]) + 1e-3:
                continue  # overlapping in the template pose: structural, not a collision
            keep.append((a, b))
        return torch.tensor(keep, dtype=torch.long).reshape(-1, 2).to(self._device)

    def self_penetration(self, q: torch.Tensor, root_pose: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) sum over proxy pairs of max(0, r_i + r_j - |c_i - c_j|) in metres."""
        c, r, _ = self.collision_proxies(q, root_pose)
        p = self._proxy_pairs
        if len(p) == 0:
            return q.new_zeros(q.shape[0])
        d = (c[:, p[:, 0]] - c[:, p[:, 1]]).norm(dim=-1)  # (B, P)
        return torch.relu(r[p[:, 0]] + r[p[:, 1]] - d).sum(-1)

    def is_flexion_joint(self) -> torch.Tensor:
        """(J,) bool: joints whose axis (at the template pose) is not aligned with the palm normal."""
        _, axes = self.joint_frames(self._template[None])
        return (axes[0] @ self.palm_normal.to(axes)).abs() < SPREAD_ALIGNMENT

    def info(self) -> dict:
        """What ``intermash hand show`` prints."""
        m = self.manifest
        return {
            "name": self.name,
            "description": m.description,
            "files": {"manifest": str(m.manifest_path), "model": str(m.model_path), "format": m.format},
            "mirror": m.mirror,
            "surface": m.surface or "visual",
            "collides": m.collides or "collision",
            "base_link": self.base_link,
            "dof": self.num_dof,
            "num_joints": self.num_joints,
            "joint_names": list(self.joint_names),
            "limits": {
                n: [float(a), float(b)]
                for n, a, b in zip(self.joint_names, self._lower.tolist(), self._upper.tolist())
            },
            "mimic": m.mimic,
            "fingers": {k: {"links": v.links, "tip_link": v.tip_link} for k, v in m.fingers.items()},
            "fingertips": list(self.fingertip_links),
            "keypoints": {k: m.keypoints[k] for k in KEYPOINT_NAMES if k in m.keypoints},
            "representation_links": list(self.representation_links),
            "contact_candidates": int(len(self._cc_link)),
            "collision_proxies": int(len(self._px_link)),
            "notes": list(m.notes) + list(self.description.notes),
        }


_CACHE: dict = {}


def load_embodiment(path: str | Path, device="cpu", dtype="float32") -> Embodiment:
    """Load a hand from a manifest path or folder (cached per file contents, device and dtype)."""
    path = Path(path)
    mpath = path / "hand.yaml" if path.is_dir() else path
    key = (str(mpath.resolve()), sha256_file(mpath) if mpath.exists() else "", str(device), str(dtype))
    if key not in _CACHE:
        base_key = (key[0], key[1], "cpu", "float64")
        if base_key not in _CACHE:
            _CACHE[base_key] = Embodiment.from_manifest(load_manifest(mpath), device="cpu", dtype="float64")
        _CACHE[key] = _CACHE[base_key].to(device=device, dtype=dtype)
    return _CACHE[key]
