"""Grasp synthesis for any registered hand: the DexGraspNet energy and annealed optimiser, batched in torch.

Energy (protocols.md section 2.1; weights from DexGraspNet):
``E = E_fc + 100 E_dis + 100 E_pen + 10 E_spen + 1 E_joints`` with

* ``E_fc``: force-closure residual of unit forces along the surface normals at the chosen contact points,
  ``|sum_i n_i|^2 + |sum_i x_i x n_i|^2``;
* ``E_dis``: sum of |signed distance| of the contact points (4 of the hand's automatic contact candidates);
* ``E_pen``: penetration of hand surface points into the object (sum of depths; the object's SDF grid);
* ``E_spen``: self-penetration of the hand's automatic proxy spheres;
* ``E_joints``: joint-limit violations.

Optimiser (section 2.2): RMSProp-scaled gradient steps with a decaying step size, contact indices resampled
with probability 0.5, and Metropolis acceptance with an annealed temperature. Initialisation: the hand's palm
faces the object from a point outside its convex hull, with jittered approach and roll, template joints plus
truncated-normal noise. Everything takes a ``torch.Generator``; GPU-ready (pass ``device``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from intermash_core.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from intermash_core.geometry.sdf_grid import SdfGrid

__all__ = ["SynthesisConfig", "GraspSynthesizer", "SynthesisResult"]


@dataclasses.dataclass
class SynthesisConfig:
    """Options of grasp synthesis (defaults: DexGraspNet's, with fewer iterations for a CPU)."""

    iterations: int = 1500
    n_contact: int = 4
    w_dis: float = 100.0
    w_pen: float = 100.0
    w_spen: float = 10.0
    w_joints: float = 1.0
    step_size: float = 0.005
    step_decay: float = 0.95
    step_decay_every: int = 50
    rmsprop_mu: float = 0.98
    temperature: float = 18.0
    temperature_decay: float = 0.95
    temperature_decay_every: int = 30
    switch_probability: float = 0.5
    hand_points: int = 2048  # hand surface samples for the penetration term
    distance_min: float = 0.01  # initial gap between the hand's grasp centre and the object hull (m)
    distance_max: float = 0.04
    jitter_deg: float = 30.0  # approach-direction jitter
    joint_noise: float = 0.1  # std of the initial joint noise, fraction of each joint's range
    sdf_resolution: int = 64
    # thresholds of "estimated success" (DexGraspNet): checked again exactly before simulation
    max_e_fc: float = 0.3
    max_e_dis: float = 0.005
    max_e_pen: float = 0.001


@dataclasses.dataclass
class SynthesisResult:
    """Optimised grasps of one object: poses in the object frame and final energies (numpy, (B, ...))."""

    root_pose: np.ndarray  # (B, 4, 4)
    joints: np.ndarray  # (B, J)
    energy: dict[str, np.ndarray]  # name -> (B,)


class GraspSynthesizer:
    """Optimises batches of grasps of one hand on one object at a time."""

    def __init__(self, hand, cfg: SynthesisConfig | None = None, device="cpu"):
        self.cfg = cfg or SynthesisConfig()
        self.device = torch.device(device)
        self.hand = hand.to(device=self.device, dtype="float32")
        self.samples = self.hand.surface_samples(self.cfg.hand_points, seed=0)
        h = self.hand
        self.lo_d = h.reduce(h.lower[None])[0].to(self.device)  # (D,) limits of the independent DoF
        self.hi_d = h.reduce(h.upper[None])[0].to(self.device)
        # the point the palm presents to the object: the contact candidates' centroid at the template pose
        with torch.no_grad():
            cc = h.contact_candidates(h.template_q[None].to(self.device))[0]
        self.grasp_centre = cc.mean(0)  # (3,) base frame
        self.palm_normal = h.palm_normal.to(self.device, torch.float32)
        self.n_cand = cc.shape[0]
        self.pairs = (
            h.proxy_pairs.to(self.device)
            if hasattr(h, "proxy_pairs")
            else torch.zeros(0, 2, dtype=torch.long)
        )

    # -- energy ------------------------------------------------------------------------------------------
    def energy(self, t, r6, qd, contacts, sdf: SdfGrid):
        """Per-grasp energy terms for root translation (B, 3), rotation (B, 6), DoF (B, D), contacts (B, n)."""
        cfg, h = self.cfg, self.hand
        B = t.shape[0]
        R = rot6d_to_matrix(r6)  # (B, 3, 3)
        root = torch.eye(4, device=t.device, dtype=t.dtype).repeat(B, 1, 1)
        root[:, :3, :3] = R
        root[:, :3, 3] = t
        q = h.expand(qd)
        T = h.link_poses(q, root)  # (B, L, 4, 4)
        from intermash_core.geometry.rigid import pose_link_points

        cand = pose_link_points(T, h._cc_link, h._cc_local)  # (B, C, 3)
        x = torch.gather(cand, 1, contacts[..., None].expand(-1, -1, 3))  # (B, n, 3)
        xd = x.detach().requires_grad_(True)
        with torch.enable_grad():
            (grad,) = torch.autograd.grad(sdf(xd).sum(), xd)
        n = -grad / grad.norm(dim=-1, keepdim=True).clamp_min(
            1e-9
        )  # (B, n, 3) inward normals (force directions)
        d = sdf(x)  # (B, n) signed distance, negative inside
        e_dis = d.abs().sum(-1)
        f = n.sum(1)  # (B, 3)
        tau = torch.linalg.cross(x, n, dim=-1).sum(1)  # (B, 3)
        e_fc = (f**2).sum(-1) + (tau**2).sum(-1)
        pts = pose_link_points(T, self.samples.link_index, self.samples.local)  # (B, P, 3)
        e_pen = torch.relu(-sdf(pts)).sum(-1)
        if len(self.pairs):
            c = pose_link_points(T, h._px_link, h._px_local)  # (B, S, 3) proxy sphere centres
            r = h._px_radius.to(c)
            dd = (c[:, self.pairs[:, 0]] - c[:, self.pairs[:, 1]]).norm(dim=-1)
            e_spen = torch.relu(r[self.pairs[:, 0]] + r[self.pairs[:, 1]] - dd).sum(-1)
        else:
            e_spen = torch.zeros_like(e_dis)
        e_joints = (torch.relu(qd - self.hi_d) + torch.relu(self.lo_d - qd)).sum(-1)
        total = e_fc + cfg.w_dis * e_dis + cfg.w_pen * e_pen + cfg.w_spen * e_spen + cfg.w_joints * e_joints
        return total, {"E_fc": e_fc, "E_dis": e_dis, "E_pen": e_pen, "E_spen": e_spen, "E_joints": e_joints}

    # -- initialisation ----------------------------------------------------------------------------------
    def initial(self, hull_points: np.ndarray, hull_normals: np.ndarray, B: int, gen: torch.Generator):
        """Initial poses (t, r6, qd) for B grasps around an object whose convex hull surface is sampled."""
        cfg, h, dev = self.cfg, self.hand, self.device
        idx = (
            torch.randperm(len(hull_points), generator=gen)[:B]
            if len(hull_points) >= B
            else torch.randint(len(hull_points), (B,), generator=gen)
        )
        p = torch.as_tensor(hull_points[idx.numpy()], dtype=torch.float32)
        nrm = torch.as_tensor(hull_normals[idx.numpy()], dtype=torch.float32)  # outward
        # jitter the approach direction (-nrm) within a cone, then roll uniformly about it
        jit = math.radians(cfg.jitter_deg)
        a = -nrm
        tilt = torch.rand(B, generator=gen) * jit
        az = torch.rand(B, generator=gen) * 2 * math.pi
        u = torch.linalg.cross(
            a,
            torch.where(
                a[:, :1].abs() < 0.9, torch.tensor([[1.0, 0, 0]]), torch.tensor([[0, 1.0, 0]])
            ).expand_as(a),
        )
        u = u / u.norm(dim=-1, keepdim=True)
        w = torch.linalg.cross(a, u)
        a = (
            a * torch.cos(tilt)[:, None]
            + (u * torch.cos(az)[:, None] + w * torch.sin(az)[:, None]) * torch.sin(tilt)[:, None]
        )
        roll = torch.rand(B, generator=gen) * 2 * math.pi
        R = _align(self.palm_normal.cpu(), a, roll)  # (B, 3, 3): palm normal -> approach direction
        gap = cfg.distance_min + torch.rand(B, generator=gen) * (cfg.distance_max - cfg.distance_min)
        centre = p + nrm * gap[:, None]  # where the grasp centre goes
        t = centre - torch.einsum("bij,j->bi", R, self.grasp_centre.cpu())
        qd0 = h.reduce(h.template_q[None].float().cpu())[0]
        lo, hi = self.lo_d.cpu(), self.hi_d.cpu()
        noise = torch.randn(B, len(qd0), generator=gen) * cfg.joint_noise * (hi - lo)
        qd = torch.maximum(torch.minimum(qd0 + noise, hi), lo)
        return t.to(dev), matrix_to_rot6d(R).to(dev), qd.to(dev)

    # -- optimisation ------------------------------------------------------------------------------------
    def optimize(
        self,
        sdf: SdfGrid,
        hull_points: np.ndarray,
        hull_normals: np.ndarray,
        B: int,
        generator: torch.Generator,
        progress=None,
    ) -> SynthesisResult:
        cfg, dev = self.cfg, self.device
        sdf = sdf.to(device=dev, dtype=torch.float32)
        t, r6, qd = self.initial(hull_points, hull_normals, B, generator)
        contacts = torch.randint(self.n_cand, (B, cfg.n_contact), generator=generator).to(dev)
        x = torch.cat([t, r6, qd], dim=1).requires_grad_(True)  # (B, 9 + D)

        def split(x):
            return x[:, :3], x[:, 3:9], x[:, 9:]

        E, terms = self.energy(*split(x), contacts, sdf)
        (g,) = torch.autograd.grad(E.sum(), x)
        v = torch.zeros_like(x)
        for step in range(cfg.iterations):
            s = cfg.step_size * cfg.step_decay ** (step // cfg.step_decay_every)
            temp = cfg.temperature * cfg.temperature_decay ** (step // cfg.temperature_decay_every)
            v = cfg.rmsprop_mu * (g**2).mean(0, keepdim=True) + (1 - cfg.rmsprop_mu) * v
            x_new = (x - s * g / (v.sqrt() + 1e-6)).detach().requires_grad_(True)
            switch = torch.rand(B, cfg.n_contact, generator=generator).to(dev) < cfg.switch_probability
            c_new = torch.where(
                switch, torch.randint(self.n_cand, (B, cfg.n_contact), generator=generator).to(dev), contacts
            )
            E_new, terms_new = self.energy(*split(x_new), c_new, sdf)
            (g_new,) = torch.autograd.grad(E_new.sum(), x_new)
            with torch.no_grad():
                accept = torch.rand(B, generator=generator).to(dev) < torch.exp((E - E_new) / temp)
                a = accept[:, None]
                x = torch.where(a, x_new, x).detach().requires_grad_(True)
                g = torch.where(a, g_new, g)
                contacts = torch.where(a, c_new, contacts)
                E = torch.where(accept, E_new, E)
                terms = {k: torch.where(accept, terms_new[k], terms[k]) for k in terms}
            if progress is not None and (step + 1) % 50 == 0:
                progress(step + 1, cfg.iterations)
        with torch.no_grad():
            t, r6, qd = split(x)
            R = rot6d_to_matrix(r6)
            root = torch.eye(4).repeat(B, 1, 1)
            root[:, :3, :3] = R.cpu()
            root[:, :3, 3] = t.cpu()
            q = self.hand.expand(qd).cpu()
        energy = {k: v.detach().cpu().double().numpy() for k, v in terms.items()}
        energy["E"] = E.detach().cpu().double().numpy()
        return SynthesisResult(root.double().numpy(), q.double().numpy(), energy)


def _align(src: torch.Tensor, dst: torch.Tensor, roll: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations taking the unit vector ``src`` (3,) onto ``dst`` (B, 3), then rolling by ``roll`` about it."""
    src = src / src.norm()
    dst = dst / dst.norm(dim=-1, keepdim=True)
    v = torch.linalg.cross(src.expand_as(dst), dst)
    c = (dst * src).sum(-1)
    K = torch.zeros(dst.shape[0], 3, 3)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    eye = torch.eye(3).expand_as(K)
    R = eye + K + K @ K / (1 + c).clamp_min(1e-6)[:, None, None]
    # antiparallel case: rotate by pi about any axis orthogonal to src
    anti = c < -0.9999
    if anti.any():
        o = torch.tensor([1.0, 0, 0]) if abs(float(src[0])) < 0.9 else torch.tensor([0, 1.0, 0])
        o = o - (o @ src) * src
        o = o / o.norm()
        R[anti] = 2 * torch.outer(o, o) - torch.eye(3)
    # roll about dst
    k = dst
    Kr = torch.zeros_like(K)
    Kr[:, 0, 1], Kr[:, 0, 2], Kr[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kr[:, 1, 0], Kr[:, 2, 0], Kr[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    Rr = eye + torch.sin(roll)[:, None, None] * Kr + (1 - torch.cos(roll))[:, None, None] * (Kr @ Kr)
    return Rr @ R
