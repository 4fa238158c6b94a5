"""Patch-wise IK: decoded hand patches -> root pose and joint angles of a hand.

1. Decode the hand patches of the tokens (``S_i``, anchor order).
2. Initialise the root pose in closed form: Umeyama alignment (rotation + translation) of the template patch
   centres (the hand's correspondence, template pose) onto the decoded patch centres.
3. Optimise root pose (6-D rotation + translation) and the independent DoF, batched, so the posed template
   patches match the decoded patches patch by patch (per-patch L1 Chamfer, known correspondence). Joint limits
   are respected by construction (the DoF are a sigmoid of free variables between the limits), mimic joints by
   expanding the DoF; a light regulariser pulls toward the template pose.

``method="global"`` replaces the per-patch Chamfer by one Chamfer between all posed hand points and all decoded
points (no correspondence), for comparison.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Literal

import numpy as np
import torch

from intermash_core.dtypes import torch_dtype
from intermash_core.geometry.chamfer import chamfer_l1, chamfer_l1_np
from intermash_core.geometry.rigid import pose_link_points
from intermash_core.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix, umeyama
from intermash_core.interfaces import IKSolver, PatchRepresentation, provides
from intermash_core.types import GraspBatch

__all__ = ["IKConfig", "PatchIK", "PatchIKSolver", "IKResult"]


@dataclasses.dataclass
class IKConfig:
    """Options of the IK solver."""

    method: Literal["patch", "global"] = "patch"  # per-patch Chamfer, or one Chamfer (no correspondence)
    iterations: int = 90
    lr: float = 0.04
    lr_decay: float = 0.98  # per 10 iterations
    template_points: int = 16  # template points per patch
    decoded_points: int = 16  # decoded points per patch
    reg: float = 1e-4  # weight of the pull toward the template pose (per DoF, radians^2)
    success_threshold_m: float = 0.1  # total L1 Chamfer below this counts as an IK success
    residual_points: int = 4096  # hand surface points for the reported residual
    device: str = "cpu"
    dtype: str = "float32"
    seed: int = 0
    batch_size: int = 64  # samples solved together
    patchless_points: int = 512  # surface points for representations without a patch correspondence (BPS)
    patchless_rotations: int = 16  # initial root rotations tried for them
    # object-aware phase (off unless a weight is set and the objects are given): after the patch fit,
    # `physics_iterations` more steps also push hand points out of the object and pull the hand points near its
    # surface onto it, on the object's SDF grid
    penetration: float = 0.0  # weight of the mean depth of hand points inside the object
    contact: float = (
        0.0  # weight of the gap of hand points within contact_radius outside the surface (mean over all)
    )
    contact_radius: float = 0.01  # m
    physics_iterations: int = 40
    physics_points: int = 512  # hand surface samples for the physics terms
    sdf_resolution: int = 48

    @property
    def physics(self) -> bool:
        return self.penetration > 0 or self.contact > 0


@dataclasses.dataclass
class IKResult:
    """Solved poses (numpy) and per-sample diagnostics."""

    root_pose: np.ndarray  # (B, 4, 4)
    joints: np.ndarray  # (B, J)
    residual_m: np.ndarray  # (B,) total L1 Chamfer between the solved hand surface and the decoded points
    success: np.ndarray  # (B,) bool
    seconds: float


def _logit(x):
    x = x.clamp(1e-4, 1 - 1e-4)
    return torch.log(x) - torch.log1p(-x)


class PatchIK:
    """Batched IK for one hand and one (InterMASH-like) representation."""

    def __init__(self, hand, representation, cfg: IKConfig | None = None):
        self.cfg = cfg = cfg or IKConfig()
        self.device = torch.device(cfg.device)
        self.dtype = torch_dtype(cfg.dtype, "IK solver 'patch'")
        self.hand = hand.to(device=self.device, dtype=self.dtype)
        self.rep = representation
        # representations that do not declare PatchRepresentation (BPS-like: points anywhere on the hand) are
        # solved point-wise: decoded points -> nearest posed surface point, root from several rotations
        self.patchless = not provides(representation, PatchRepresentation)
        if self.patchless:
            s = self.hand.surface_samples(cfg.patchless_points, seed=cfg.seed + 5)
            self._link = s.link_index.to(self.device)
            self._local = s.local.to(self.device, self.dtype)
            self.n, self.k = 1, cfg.patchless_points
        else:
            c = representation.hand_patches(self.hand)
            s = c.samples
            g = np.random.default_rng(cfg.seed)
            k = cfg.template_points
            ids = np.zeros((len(c.centres), k), dtype=np.int64)
            for i in range(len(c.centres)):
                pool = np.where(c.labels == i)[0]
                ids[i] = g.choice(pool, size=k, replace=len(pool) < k)
            flat = torch.as_tensor(ids.reshape(-1))
            self._link = s.link_index[flat].to(self.device)
            self._local = s.local[flat].to(self.device, self.dtype)
            self.n, self.k = len(c.centres), k
        h = self.hand
        self.lo = h.reduce(h.lower[None].to(self.device, self.dtype))[0]  # (D,) limits of the independent DoF
        self.hi = h.reduce(h.upper[None].to(self.device, self.dtype))[0]
        self.q0 = h.reduce(h.template_q[None].to(self.device, self.dtype))[0]
        self._res_samples = h.surface_samples(cfg.residual_points, seed=cfg.seed + 3)
        ps = h.surface_samples(cfg.physics_points, seed=cfg.seed + 7)
        self._phys_link, self._phys_local = (
            ps.link_index.to(self.device),
            ps.local.to(self.device, self.dtype),
        )
        with torch.no_grad():  # template patch centres (template pose, base frame), for the closed-form root
            self._template_centres = self.template_patches(
                self.hand.template_q[None].to(self.device, self.dtype), None
            )[0].mean(1)  # (n, 3)

    def _best_rotation(self, target: torch.Tensor):
        """(B, P, 3) decoded points -> root (R (B, 3, 3), t (B, 3)): the best of ``patchless_rotations`` fixed
        rotations (centroids aligned), by the one-sided distance of the decoded points to the template surface."""
        from intermash_core.geometry.rotations import rot6d_to_matrix

        B = target.shape[0]
        K = self.cfg.patchless_rotations
        g = torch.Generator().manual_seed(self.cfg.seed)
        Rk = rot6d_to_matrix(torch.randn(K, 6, generator=g, dtype=torch.float64)).to(self.device)  # (K, 3, 3)
        Rk[0] = torch.eye(3, dtype=torch.float64)
        surf = self.template_patches(self.hand.template_q[None].to(self.device, self.dtype), None)[
            0, 0
        ].double()
        c_s = surf.mean(0)  # (3,)
        c_t = target.double().mean(1)  # (B, 3)
        best, R0, t0 = None, None, None
        for k in range(K):
            t = c_t - (Rk[k] @ c_s)[None]  # (B, 3)
            posed = surf @ Rk[k].T + t[:, None]  # (B, P, 3)
            d = _one_sided(target.double(), posed)
            if best is None:
                best, R0, t0 = d, Rk[k].expand(B, 3, 3).clone(), t
            else:
                better = d < best
                best = torch.where(better, d, best)
                R0 = torch.where(better[:, None, None], Rk[k].expand(B, 3, 3), R0)
                t0 = torch.where(better[:, None], t, t0)
        return R0, t0

    def template_patches(self, q: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """(B, n, k, 3) template patch points at joints q (B, J) and root (B, 4, 4)."""
        T = self.hand.link_poses(q, root)
        return pose_link_points(T, self._link, self._local).reshape(q.shape[0], self.n, self.k, 3)

    def solve_points(
        self, target: torch.Tensor, sdf=None, init_root: torch.Tensor | None = None, init_joints=None
    ) -> IKResult:
        """IK for decoded hand patches ``target`` (B, n, R, 3) (anchor order).

        ``sdf``: the objects' :class:`~intermash_core.geometry.sdf_grid.SdfStack` (one grid per row); with it and
        a physics weight set, the fit ends with the object-aware phase (see :class:`IKConfig`).
        ``init_root`` (B, 4, 4) and ``init_joints`` (B, J): a warm start (default: the closed-form root of the
        template's patch centres and the template joints); joints are clamped just inside their limits.
        """
        cfg = self.cfg
        t0 = time.perf_counter()
        target = target.to(self.device, self.dtype)
        B = target.shape[0]
        full_target = target.reshape(B, -1, 3)  # the residual is measured against every decoded point
        if target.shape[2] > cfg.decoded_points:
            step = target.shape[2] / cfg.decoded_points
            target = target[:, :, (torch.arange(cfg.decoded_points) * step).long()]
        # closed-form root: template patch centres (template pose, base frame) -> decoded patch centres
        with torch.no_grad():
            if self.patchless:
                R0, t0_ = self._best_rotation(target.reshape(B, -1, 3))
            else:
                src = self._template_centres[None].expand(B, -1, -1)
                dst = target.mean(2)
                R0, t0_ = umeyama(src.double(), dst.double())
        if init_root is not None:
            init_root = torch.as_tensor(init_root, device=self.device, dtype=self.dtype)
            R0, t0_ = init_root[:, :3, :3], init_root[:, :3, 3]
        r6 = matrix_to_rot6d(R0.to(self.dtype)).clone().requires_grad_(True)
        t = t0_.to(self.dtype).clone().requires_grad_(True)
        q_init = self.q0.expand(B, -1)
        if init_joints is not None:  # (B, J) full joints -> (B, D) independent DoF
            q_init = self.hand.reduce(torch.as_tensor(init_joints, device=self.device, dtype=self.dtype))
        z = _logit((q_init - self.lo) / (self.hi - self.lo).clamp_min(1e-9)).clone().requires_grad_(True)
        opt = torch.optim.Adam([r6, t, z], lr=cfg.lr)
        sched = torch.optim.lr_scheduler.StepLR(opt, 10, gamma=cfg.lr_decay)
        tgt_flat = target.reshape(B, -1, 3)
        physics = sdf is not None and cfg.physics
        if physics:
            sdf = sdf.to(device=self.device, dtype=self.dtype)
        for it in range(cfg.iterations + (cfg.physics_iterations if physics else 0)):
            opt.zero_grad(set_to_none=True)
            qd = self.lo + (self.hi - self.lo) * torch.sigmoid(z)
            q = self.hand.expand(qd)
            root = torch.eye(4, dtype=self.dtype, device=self.device).repeat(B, 1, 1)
            root[:, :3, :3] = rot6d_to_matrix(r6)
            root[:, :3, 3] = t
            T = self.hand.link_poses(q, root)
            pts = pose_link_points(T, self._link, self._local).reshape(B, self.n, self.k, 3)  # (B, n, k, 3)
            if self.patchless:
                loss = _one_sided(tgt_flat, pts.reshape(B, -1, 3))
            elif cfg.method == "patch":
                loss = (
                    chamfer_l1(pts.reshape(B * self.n, self.k, 3), target.reshape(B * self.n, -1, 3))
                    .reshape(B, self.n)
                    .mean(1)
                )
            else:
                loss = chamfer_l1(pts.reshape(B, -1, 3), tgt_flat)
            loss = loss + cfg.reg * ((qd - self.q0) ** 2).sum(-1)
            if physics and it >= cfg.iterations:
                d = sdf(pose_link_points(T, self._phys_link, self._phys_local))  # (B, P) signed distances
                near = ((d > 0) & (d < cfg.contact_radius)).to(d.dtype)
                loss = loss + cfg.penetration * torch.relu(-d).mean(-1) + cfg.contact * (d * near).mean(-1)
            loss.sum().backward()
            opt.step()
            sched.step()
        with torch.no_grad():
            qd = self.lo + (self.hi - self.lo) * torch.sigmoid(z)
            q = self.hand.expand(qd)
            root = torch.eye(4, dtype=self.dtype, device=self.device).repeat(B, 1, 1)
            root[:, :3, :3] = rot6d_to_matrix(r6)
            root[:, :3, 3] = t
            surf = self.hand.surface_points(q, self._res_samples, root)  # (B, P, 3)
            resid = _chamfer_nn(surf, full_target)
        secs = time.perf_counter() - t0
        r = resid.double().cpu().numpy()
        return IKResult(
            root.double().cpu().numpy(), q.double().cpu().numpy(), r, r < cfg.success_threshold_m, secs
        )

    def solve(
        self, tokens: torch.Tensor, resolution: int = 64, sdf=None, init_root=None, init_joints=None
    ) -> IKResult:
        """IK for (B, n, D) tokens of the representation (``sdf``, the warm start: see :meth:`solve_points`)."""
        dec = self.rep.decode(tokens.to(torch.float64), resolution=resolution)
        return self.solve_points(dec.hand_points, sdf, init_root, init_joints)

    def to_grasps(self, res: IKResult, object_ids, object_scales, meta=None) -> GraspBatch:
        return GraspBatch(
            self.hand.name,
            self.hand.joint_names,
            list(object_ids),
            np.asarray(object_scales),
            res.root_pose,
            res.joints,
            extras={"ik_residual_m": res.residual_m, "ik_success": res.success},
            meta=meta or {},
        )


class PatchIKSolver(IKSolver):
    """The ``patch`` IK solver: :class:`PatchIK` behind the core :class:`~intermash_core.interfaces.IKSolver`
    interface, solving ``batch_size`` samples at a time (one :class:`PatchIK` per hand and representation)."""

    name = "patch"

    def __init__(self, cfg: IKConfig | None = None):
        from intermash_core.config import check_fields

        self.cfg = c = cfg or IKConfig()
        check_fields(c, "ik", [
            ("batch_size", c.batch_size >= 1, "must be >= 1"),
            ("iterations", c.iterations >= 0, "must be >= 0"),
            ("lr", c.lr > 0, "must be > 0"),
            ("lr_decay", 0 < c.lr_decay <= 1, "must be in (0, 1]"),
            ("template_points", c.template_points >= 1, "must be >= 1"),
            ("decoded_points", c.decoded_points >= 1, "must be >= 1"),
            ("reg", c.reg >= 0, "must be >= 0"),
            ("success_threshold_m", c.success_threshold_m > 0, "must be > 0 (m)"),
            ("residual_points", c.residual_points >= 1, "must be >= 1"),
            ("seed", c.seed >= 0, "must be >= 0"),
            ("patchless_points", c.patchless_points >= 1, "must be >= 1"),
            ("patchless_rotations", c.patchless_rotations >= 1, "must be >= 1"),
            ("penetration", c.penetration >= 0, "must be >= 0 (0: off)"),
            ("contact", c.contact >= 0, "must be >= 0 (0: off)"),
            ("contact_radius", c.contact_radius > 0, "must be > 0 (m)"),
            ("physics_iterations", c.physics_iterations >= 0, "must be >= 0"),
            ("physics_points", c.physics_points >= 1, "must be >= 1"),
            ("sdf_resolution", c.sdf_resolution >= 2, "must be >= 2"),
        ])  # fmt: skip
        self._solvers: dict = {}

    def _ik(self, hand, representation) -> PatchIK:
        key = (id(hand), id(representation))
        if key not in self._solvers:
            self._solvers = {key: PatchIK(hand, representation, self.cfg)}  # keep one: callers solve in runs
        return self._solvers[key]

    def solve(
        self, hand, representation, tokens, object_ids, object_scales, meta=None, progress=None, objects=None
    ):
        ik = self._ik(hand, representation)
        n, bs = tokens.shape[0], self.cfg.batch_size
        bank = None
        if objects is not None and self.cfg.physics:
            from intermash_core.geometry.sdf_grid import SdfBank

            bank = SdfBank(objects, list(object_ids), self.cfg.sdf_resolution)
        out = []
        for s in range(0, n, bs):
            sdf = None if bank is None else bank.stack(list(object_ids)[s : s + bs])
            res = ik.solve(tokens[s : s + bs], sdf=sdf)
            out.append(
                ik.to_grasps(res, list(object_ids)[s : s + bs], np.asarray(object_scales)[s : s + bs], meta)
            )
            if progress is not None:
                progress(min(n, s + bs), n)
        return GraspBatch.concatenate(out)


def _one_sided(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, P, 3), (B, Q, 3) -> (B,) mean distance from each point of ``a`` to its nearest point of ``b``
    (neighbours found without autograd; the matched pairs carry the gradient)."""
    with torch.no_grad():
        idx = torch.cdist(a, b).min(-1).indices  # (B, P)
    nb = torch.gather(b, 1, idx[..., None].expand(-1, -1, 3))
    return ((a - nb) ** 2).sum(-1).add(1e-10).sqrt().mean(-1)


def _chamfer_nn(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, P, 3), (B, Q, 3) -> (B,) L1 Chamfer for reporting (k-d trees on the CPU, chunked cdist on a GPU)."""
    if a.device.type == "cpu":
        return torch.as_tensor(
            [
                chamfer_l1_np(x, y, workers=torch.get_num_threads())
                for x, y in zip(a.double().numpy(), b.double().numpy())
            ],
            dtype=a.dtype,
        )
    return torch.cat([chamfer_l1(a[i : i + 1], b[i : i + 1]) for i in range(a.shape[0])])
