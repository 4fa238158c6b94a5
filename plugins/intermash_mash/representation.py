"""The ``intermash`` representation: per anchor, a hand patch, an object patch and an SH contact descriptor.

Anchors: ``n`` Fibonacci points on a sphere of radius ``r`` around the (centred) object, the same for every
instance and hand (anchor index = token index). Hand patches come from the cross-hand correspondence
(:mod:`.correspondence`); object patches from a farthest-point partition of the object surface assigned to the
anchors by linear assignment (``object_patches="lap"``, default) or from the surface visible from each anchor
(``"visible"``). Contact: the degree-1 SH fit of ``K(P) = 1 - 2 (sigmoid(100 D(P)) - 0.5)`` over each object
patch, ``D`` = distance to the hand surface. Object tokens depend only on the object and are fitted once and
cached.

Token layout (per anchor, in this order): ``hand.rotation`` (6), ``hand.sh`` (9), ``hand.mask`` (7),
``contact.sh`` (4) — generated; ``object.rotation`` (6), ``object.sh`` (9), ``object.mask`` (7) — condition.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import time
from collections.abc import Mapping
from typing import Literal

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from intermash_core.dtypes import torch_dtype
from intermash_core.files import atomic_write_bytes, cache_dir
from intermash_core.geometry.rigid import pose_link_points
from intermash_core.geometry.sampling import farthest_point_sampling, fibonacci_sphere
from intermash_core.interfaces import (
    DecodedGeometry,
    EncodedTokens,
    FeatureGroup,
    HandPatches,
    PatchRepresentation,
    Representation,
    TokenLayout,
)
from intermash_core.types import GraspBatch, ObjectMesh

from .correspondence import build_correspondence
from .fit import FitConfig, _local, fit_patches
from .patches import (
    PatchSpec,
    boundary,
    decode_patches,
    patch_grid,
    rotation_from_params,
    sh_angle,
    split_params,
)
from .sh import num_sh, real_sh

__all__ = ["InterMASHConfig", "InterMASH"]


@dataclasses.dataclass
class InterMASHConfig:
    """Options of the ``intermash`` representation (decisions and their measurements: docs/representation.md)."""

    n_anchors: int = 128
    radius: float = 0.2  # m
    sh_degree: int = 2
    mask_degree: int = 3
    contact_degree: int = 1
    rotation: Literal["6d", "axis_angle"] = "6d"
    inversion: bool = False  # MASH's inversion (measured: off is better at these anchor distances)
    stretch: bool = True  # SH at the normalised polar angle
    object_patches: Literal["lap", "visible"] = "lap"
    schedule: Literal["coarse_to_fine", "direct"] = "coarse_to_fine"
    iterations: int = 30  # refinement steps of the last SH degree stage (at most; a plateau ends a stage)
    refine: bool = True  # False: closed-form fit only
    points_per_patch: int = 192  # patch points for the closed-form fit
    refine_points: int = 48  # of which the refinement uses the first ones
    fit_resolution: int = 40  # decoded points per patch during refinement
    template_samples: int = 16384
    patch_normal_weight: float = 0.02  # m: weight of surface normals in the hand patch partition
    object_samples: int = 16384
    contact_points: int = 2048  # hand points used for the contact distance D
    contact_object_points: int = 64  # object patch points the contact SH is fitted on
    contact_sharpness: float = 100.0
    batch_size: int = 32
    max_loss_m: float = 0.006  # grasps whose mean patch loss exceeds this are reported as failed
    device: str = "cpu"
    dtype: str = "float32"
    seed: int = 0


class InterMASH(Representation, PatchRepresentation):
    name = "intermash"

    def __init__(self, cfg: InterMASHConfig | None = None):
        self.cfg = cfg = cfg or InterMASHConfig()
        self.spec = PatchSpec(cfg.sh_degree, cfg.mask_degree, cfg.rotation, cfg.inversion, cfg.stretch)
        self.device = torch.device(cfg.device)
        self.dtype = torch_dtype(cfg.dtype, "representation 'intermash'")
        self._anchors = torch.as_tensor(fibonacci_sphere(cfg.n_anchors, cfg.radius), dtype=torch.float64)
        self.fit_cfg = FitConfig(
            schedule=cfg.schedule,
            iterations=cfg.iterations,
            refine=cfg.refine,
            refine_points=cfg.refine_points,
            resolution=cfg.fit_resolution,
        )
        self._objects: dict = {}
        self._mesh_hash: dict = {}
        self._corr: dict = {}
        ps = self.spec.size
        nc = num_sh(cfg.contact_degree)
        groups, o = [], 0
        for name, size, unit, role, desc in [
            ("hand.rotation", self.spec.n_rot, "1", "generated", f"patch orientation ({cfg.rotation})"),
            ("hand.sh", self.spec.n_sh, "m", "generated", "SH coefficients of the patch distance"),
            (
                "hand.mask",
                self.spec.n_mask,
                "1",
                "generated",
                "Fourier coefficients of the view-cone boundary (logit)",
            ),
            (
                "contact.sh",
                nc,
                "1",
                "generated",
                "SH coefficients of the contact strength over the object patch",
            ),
            ("object.rotation", self.spec.n_rot, "1", "condition", "object patch orientation"),
            ("object.sh", self.spec.n_sh, "m", "condition", "object patch SH coefficients"),
            ("object.mask", self.spec.n_mask, "1", "condition", "object patch view-cone coefficients"),
        ]:
            groups.append(FeatureGroup(name, o, o + size, unit, role, desc))
            o += size
        self._layout = TokenLayout(cfg.n_anchors, tuple(groups), tuple(map(tuple, self.anchors.tolist())))
        self._patch_size = ps

    @property
    def layout(self) -> TokenLayout:
        return self._layout

    @property
    def anchors(self) -> torch.Tensor:
        """(n, 3) float64 anchor positions on the sphere of ``radius`` (Fibonacci lattice), token order."""
        return self._anchors

    # -- correspondence -----------------------------------------------------------------------------------
    def correspondence(self, hand):
        """``(Correspondence, SurfaceSamples, patch sample indices (n, K))`` of ``hand``, built once per hand:
        ``hand.to(...)`` copies share it (the samples are link-local and are cast where they are used)."""
        key = (hand.name, *hand.source_files())
        if key not in self._corr:
            c = build_correspondence(
                hand,
                self.anchors.numpy(),
                n_samples=self.cfg.template_samples,
                seed=self.cfg.seed,
                normal_weight=self.cfg.patch_normal_weight,
            )
            s = hand.surface_samples(c.n_samples, seed=c.sample_seed)
            idx = torch.as_tensor(c.patch_indices(self.cfg.points_per_patch, seed=self.cfg.seed))  # (n, K)
            self._corr[key] = (c, s, idx)
        return self._corr[key]

    def hand_patches(self, hand) -> HandPatches:
        """The hand's template patches (:class:`~intermash_core.interfaces.HandPatches`): its correspondence."""
        c, s, idx = self.correspondence(hand)
        return HandPatches(s, c.labels, c.centres, c.canonical, idx)

    def hand_patch_points(self, hand, q: torch.Tensor, root_pose: torch.Tensor | None) -> torch.Tensor:
        """(B, n, K, 3) the hand's patch points (anchor order) at poses q (B, J), root_pose (B, 4, 4)."""
        c, s, idx = self.correspondence(hand)
        flat = idx.reshape(-1)
        T = hand.link_poses(q, root_pose)
        pts = pose_link_points(T, s.link_index[flat].to(T.device), s.local[flat].to(T))  # (B, n*K, 3)
        return pts.reshape(q.shape[0], *idx.shape, 3)

    # -- objects ------------------------------------------------------------------------------------------
    def _object_key(self, obj: ObjectMesh, scale: float) -> tuple:
        """``(id, scale, vertex hash)``; the hash is computed once per mesh object (encode asks once per grasp)."""
        hit = self._mesh_hash.get(id(obj))
        if hit is None or hit[0] is not obj:
            digest = hashlib.sha256(np.ascontiguousarray(obj.vertices).tobytes()).hexdigest()[:16]
            hit = self._mesh_hash[id(obj)] = (obj, digest)  # holding obj keeps its id from being reused
        return (obj.id, float(scale), hit[1])

    def object_patch_points(self, obj: ObjectMesh, scale: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Object patch points (n, K, 3) and validity (n, K), anchor order (cached in memory)."""
        key = ("points", *self._object_key(obj, scale))
        if key in self._objects:
            return self._objects[key]
        cfg = self.cfg
        pts, _ = obj.sample_points(cfg.object_samples, seed=cfg.seed, scale=scale)
        A = self.anchors.numpy()
        K = cfg.points_per_patch
        rng = np.random.default_rng(cfg.seed)
        if cfg.object_patches == "visible":
            P, M = self._visible_patches(obj, scale, K, rng)
        else:
            centres = pts[farthest_point_sampling(pts, cfg.n_anchors)]
            lab = np.argmin(((pts[:, None] - centres[None]) ** 2).sum(-1), axis=1)
            centres = np.stack([pts[lab == j].mean(0) for j in range(cfg.n_anchors)])
            ai, pj = linear_sum_assignment(np.linalg.norm(A[:, None] - centres[None], axis=-1))
            patch_of_anchor = pj[np.argsort(ai)]
            P = np.zeros((cfg.n_anchors, K, 3))
            M = np.ones((cfg.n_anchors, K), dtype=bool)
            for i, j in enumerate(patch_of_anchor):
                ids = np.where(lab == j)[0]
                P[i] = pts[rng.choice(ids, size=K, replace=len(ids) < K)]
        res = (torch.as_tensor(P), torch.as_tensor(M))
        self._objects[key] = res
        return res

    def object_patches(self, obj: ObjectMesh, scale: float):
        """Object patch points (n, K, 3), validity (n, K) and fitted object tokens (n, P); cached on disk."""
        key = self._object_key(obj, scale)
        if key in self._objects:
            return self._objects[key]
        cfg = self.cfg
        ckey = hashlib.sha256(
            f"{key}|{cfg.n_anchors}|{cfg.radius}|{self.spec}|{cfg.object_patches}|{cfg.points_per_patch}|"
            f"{cfg.object_samples}|{self.fit_cfg}|{cfg.seed}|3".encode()
        ).hexdigest()[:24]
        path = cache_dir("intermash_objects") / f"{ckey}.npz"
        if path.is_file():
            with np.load(path) as z:
                res = (torch.as_tensor(z["points"]), torch.as_tensor(z["mask"]), torch.as_tensor(z["params"]))
            self._objects[key] = res
            return res
        P, M = self.object_patch_points(obj, scale)
        params, _ = fit_patches(
            P.to(self.device),
            M.to(self.device),
            self.anchors.to(self.device),
            self.spec,
            self.fit_cfg,
            dtype=self.dtype,
        )
        res = (P, M, params.cpu())
        buf = io.BytesIO()
        np.savez(buf, points=P.numpy(), mask=M.numpy(), params=params.cpu().numpy())
        atomic_write_bytes(path, buf.getvalue())
        self._objects[key] = res
        return res

    def _visible_patches(self, obj, scale, K, rng):
        """The object surface each anchor sees: rays toward the object centre within a cone that covers it."""
        m = obj.to_trimesh(scale)
        A = self.anchors.numpy()
        n = len(A)
        ext = float(np.linalg.norm(m.extents)) / 2
        P = np.zeros((n, K, 3))
        M = np.zeros((n, K), dtype=bool)
        for i, a in enumerate(A):
            z = -a / np.linalg.norm(a)
            half = math.asin(min(0.99, ext / np.linalg.norm(a)))
            k = 4 * K
            d = _cone_directions(z, half, k, rng)
            loc, ray_idx, _ = m.ray.intersects_location(np.repeat(a[None], k, 0), d, multiple_hits=False)
            if len(loc) == 0:
                continue
            sel = rng.choice(len(loc), size=min(K, len(loc)), replace=False)
            P[i, : len(sel)] = loc[sel]
            M[i, : len(sel)] = True
        return P, M

    # -- encode ------------------------------------------------------------------------------------------
    def encode(
        self, hand, grasps: GraspBatch, objects: Mapping[str, ObjectMesh], *, progress=None
    ) -> EncodedTokens:
        cfg = self.cfg
        t0 = time.perf_counter()
        h = hand.to(device=self.device, dtype=self.dtype)
        N = len(grasps)
        n = cfg.n_anchors
        P = self._patch_size
        nc = num_sh(cfg.contact_degree)
        tokens = torch.zeros(N, n, 2 * P + nc, dtype=torch.float64)
        loss = torch.zeros(N, dtype=torch.float64)
        anchors = self.anchors.to(self.device)
        s_contact = h.surface_samples(cfg.contact_points, seed=cfg.seed + 1)
        for start in range(0, N, cfg.batch_size):
            sl = slice(start, min(N, start + cfg.batch_size))
            B = sl.stop - sl.start
            q = torch.as_tensor(grasps.joints[sl], dtype=self.dtype, device=self.device)
            root = torch.as_tensor(grasps.root_pose[sl], dtype=self.dtype, device=self.device)
            with torch.no_grad():
                pts = self.hand_patch_points(h, q, root)  # (B, n, K, 3)
            mask = torch.ones(pts.shape[:-1], dtype=torch.bool, device=self.device)
            hp, hl = fit_patches(
                pts, mask, anchors.expand(B, n, 3), self.spec, self.fit_cfg, dtype=self.dtype
            )
            with torch.no_grad():
                dense = h.surface_points(q, s_contact, root).double()  # (B, Pc, 3)
            for b in range(B):
                i = sl.start + b
                obj = objects[grasps.object_ids[i]]
                op, om, oparams = self.object_patches(obj, float(grasps.object_scales[i]))
                contact = self._fit_contact(op, om, oparams, dense[b].cpu())
                tokens[i] = torch.cat([hp[b].cpu(), contact, oparams], dim=-1)
                loss[i] = hl[b].mean().cpu()
            if progress is not None:
                progress(sl.stop, N)
        bad = ~torch.isfinite(tokens).all(-1).all(-1) | ~torch.isfinite(loss) | (loss > cfg.max_loss_m)
        failed = [(int(i), float(loss[i])) for i in torch.where(bad)[0]]
        return EncodedTokens(
            tokens,
            loss,
            failed,
            {"seconds": time.perf_counter() - t0, "grasps_per_s": N / max(time.perf_counter() - t0, 1e-9)},
        )

    def contact_values(self, object_points: torch.Tensor, hand_points: torch.Tensor) -> torch.Tensor:
        """K(P) for (..., K, 3) object points against (Ph, 3) hand points -> (..., K)."""
        # the nearest-neighbour search in float32 (micrometre-level error, well under the 1 cm sigmoid width)
        hp = hand_points.float()
        flat = object_points.reshape(-1, 3).to(hp)
        d = torch.cat([torch.cdist(c, hp).min(-1).values for c in flat.split(4096)])
        d = d.reshape(object_points.shape[:-1]).to(object_points.dtype)
        return 1 - 2 * (torch.sigmoid(self.cfg.contact_sharpness * d) - 0.5)

    def _fit_contact(self, op, om, oparams, hand_pts):
        """(n, nc) degree-1 SH coefficients of the contact strength over each object patch (least squares)."""
        from .fit import _lstsq

        k = min(self.cfg.contact_object_points, op.shape[1])
        op, om = op[:, :k], om[:, :k]
        kv = self.contact_values(op, hand_pts)  # (n, k)
        r, C, V = split_params(oparams, self.spec)
        R = rotation_from_params(r, self.spec)
        _, theta, phi = _local(op, self.anchors, R)
        u = (theta / boundary(V, phi, self.spec)).clamp(0, 1)
        Y = real_sh(sh_angle(u, theta, self.spec), phi, self.cfg.contact_degree)
        return _lstsq(Y, kv, om.double(), 1e-6)

    def template_tokens(self, hand) -> torch.Tensor:
        """(n, P) hand tokens of the template pose in the hand's canonical frame (the generator's hand condition)."""
        c, s, idx = self.correspondence(hand)
        h = hand.to(dtype=torch.float64)
        T = torch.as_tensor(c.canonical, dtype=torch.float64)[None]
        pts = self.hand_patch_points(h, h.template_q[None], T)[0]  # (n, K, 3)
        mask = torch.ones(pts.shape[:-1], dtype=torch.bool)
        params, _ = fit_patches(pts, mask, self.anchors, self.spec, self.fit_cfg, dtype=torch.float64)
        return params

    def condition_tokens(self, obj: ObjectMesh, scale: float = 1.0) -> torch.Tensor:
        """(n, 22) the object's patch parameters (rotation, SH, mask), fitted once per object and cached."""
        return self.object_patches(obj, float(scale))[2].double()

    # -- decode ------------------------------------------------------------------------------------------
    def decode(self, tokens: torch.Tensor, resolution: int = 64, hand=None) -> DecodedGeometry:
        dt = tokens.dtype
        lay = self.layout
        u, phi = patch_grid(resolution, device=tokens.device, dtype=dt)
        anchors = self.anchors.to(device=tokens.device, dtype=dt)
        hand_params = self.hand_params(tokens)
        obj_params = tokens[..., lay.group("object.rotation").start : lay.group("object.mask").stop]
        hp = decode_patches(hand_params, anchors, u, phi, self.spec)  # (N, n, R, 3)
        op = decode_patches(obj_params, anchors, u, phi, self.spec)
        cs = tokens[..., lay.group("contact.sh").slice]
        r, C, V = split_params(obj_params, self.spec)
        theta = u * boundary(V, phi, self.spec)
        Y = real_sh(
            sh_angle(u, theta, self.spec), phi.expand_as(theta), self.cfg.contact_degree
        )  # (N, n, R, nc)
        contact = (Y * cs[..., None, :]).sum(-1).clamp(0, 1)
        valid = torch.ones(hp.shape[:-1], dtype=torch.bool, device=tokens.device)
        return DecodedGeometry(hp, valid, op, valid.clone(), contact)

    def hand_params(self, tokens: torch.Tensor) -> torch.Tensor:
        """(..., n, T) tokens -> (..., n, P) hand patch parameters (rotation, SH, mask)."""
        lay = self.layout
        return tokens[..., lay.group("hand.rotation").start : lay.group("hand.mask").stop]


def _cone_directions(z, half, k, rng):
    """k unit directions within ``half`` radians of ``z`` (area-uniform)."""
    cosmin = math.cos(half)
    c = 1 - rng.random(k) * (1 - cosmin)
    s = np.sqrt(1 - c * c)
    ph = rng.random(k) * 2 * math.pi
    ref = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return c[:, None] * z + s[:, None] * (np.cos(ph)[:, None] * x + np.sin(ph)[:, None] * y)
