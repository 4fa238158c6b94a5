"""Grasp synthesis for any registered hand: the DexGraspNet energy and annealed optimiser, batched in torch.

Energy (protocols.md section 2.1; weights from DexGraspNet):
``E = E_fc + 100 E_dis + 100 E_pen + 10 E_spen + 1 E_joints`` with

* ``E_fc``: force-closure residual of unit forces along the surface normals at the chosen contact points,
  ``|sum_i n_i|^2 + |sum_i x_i x n_i|^2``;
* ``E_dis``: sum of |signed distance| of the contact points (4 of the hand's automatic contact candidates);
* ``E_pen``: penetration of hand surface points into the object (sum of depths; the object's SDF grid);
* ``E_spen``: self-penetration of the hand's automatic proxy spheres;
* ``E_joints``: joint-limit violations (zero for the returned grasps: every step is projected into the limits).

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

from intermash_core.geometry.rotations import align_vectors, matrix_to_rot6d, rot6d_to_matrix
from intermash_core.geometry.sdf_grid import SdfStack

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
    # initial joint values that replace the hand's template pose (joint name -> value), e.g. an opposed thumb
    init_joints: dict[str, float] = dataclasses.field(default_factory=dict)
    # links whose contact candidates the force-closure term may use (empty: every candidate of the manifest)
    contact_links: list[str] = dataclasses.field(default_factory=list)
    sdf_resolution: int = 64
    # thresholds of "estimated success" (DexGraspNet): checked again exactly before simulation
    max_e_fc: float = 0.3
    max_e_dis: float = 0.005
    max_e_pen: float = 0.001


@dataclasses.dataclass
class SynthesisResult:
    """Optimised grasps of K objects, object-major (the M candidates of object 0 first), as numpy (B = K M, ...)."""

    root_pose: np.ndarray  # (B, 4, 4)
    joints: np.ndarray  # (B, J)
    energy: dict[str, np.ndarray]  # name -> (B,)


class GraspSynthesizer:
    """Optimises batches of grasps of one hand on several objects at once.

    The candidates of K objects (M each) are optimised together as one batch of K M; each object's candidates
    use their own ``torch.Generator`` and their own RMSProp statistics, so an object's grasps do not depend
    on which objects share its batch.
    """

    def __init__(self, hand, cfg: SynthesisConfig | None = None, device="cpu"):
        self.cfg = cfg or SynthesisConfig()
        self.device = torch.device(device)
        self.hand = hand.to(device=self.device, dtype="float32")
        s = self.hand.surface_samples(self.cfg.hand_points, seed=0)
        order = torch.argsort(s.link_index, stable=True)  # grouped by link: posing needs no permutation
        self.samples = dataclasses.replace(
            s, **{f.name: getattr(s, f.name)[order] for f in dataclasses.fields(s)}
        )
        h = self.hand
        self.lo_d = h.reduce(h.lower[None])[0].to(self.device)  # (D,) limits of the independent DoF
        self.hi_d = h.reduce(h.upper[None])[0].to(self.device)
        q0 = h.template_q.detach().float().cpu().clone()
        unknown = sorted(set(self.cfg.init_joints) - set(h.joint_names))
        if unknown:
            from intermash_core.errors import ConfigError

            raise ConfigError(
                f"synthesis.init_joints names joints {unknown} that hand {h.name!r} does not have; "
                f"its joints: {', '.join(h.joint_names)}"
            )
        for name, value in self.cfg.init_joints.items():
            q0[h.joint_names.index(name)] = float(value)
        self.init_q = h.expand(h.reduce(q0[None]))[0]  # (J,) the initial pose, mimic-consistent
        # the point the palm presents to the object: the contact candidates' centroid at the initial pose
        cand_links = [h.link_names[i] for i in h.contact_candidate_links.tolist()]
        if self.cfg.contact_links:
            unknown = sorted(set(self.cfg.contact_links) - set(cand_links))
            if unknown:
                from intermash_core.errors import ConfigError

                raise ConfigError(
                    f"synthesis.contact_links names {unknown}, which carry no contact candidates on hand "
                    f"{h.name!r}; links with candidates: {', '.join(dict.fromkeys(cand_links))}"
                )
        keep = [
            i for i, ln in enumerate(cand_links) if not self.cfg.contact_links or ln in self.cfg.contact_links
        ]
        self.cand_idx = torch.as_tensor(keep, dtype=torch.long, device=self.device)  # (C',) usable candidates
        with torch.no_grad():
            cc = h.contact_candidates(self.init_q[None].to(self.device))[0][self.cand_idx]
        self.grasp_centre = cc.mean(0)  # (3,) base frame
        self.palm_normal = h.palm_normal.to(self.device, torch.float32)
        self.n_cand = cc.shape[0]
        self.pairs = h.proxy_pairs.to(self.device)

    # -- energy ------------------------------------------------------------------------------------------
    def energy(self, t, r6, qd, contacts, sdf: SdfStack):
        """Per-grasp energy terms.

        Parameters
        ----------
        t, r6, qd : Tensor
            (B, 3) root translation, (B, 6) rotation, (B, D) independent DoF, with B = K M (object-major).
        contacts : Tensor
            (B, n) indices of the active contact candidates.
        sdf : SdfStack
            The K objects' SDF grids.

        Returns
        -------
        (total (B,), {term: (B,)})
        """
        cfg, h = self.cfg, self.hand
        B, K = t.shape[0], len(sdf)
        R = rot6d_to_matrix(r6)  # (B, 3, 3)
        root = torch.eye(4, device=t.device, dtype=t.dtype).repeat(B, 1, 1)
        root[:, :3, :3] = R
        root[:, :3, 3] = t
        ph = h.posed(h.expand(qd), root, self.samples)  # one FK pass

        def field(x):  # (B, P, 3) -> (B, P): each candidate's points against its own object's grid
            return sdf(x.reshape(K, -1, 3)).reshape(x.shape[:-1])

        cand = ph.contact_candidates[:, self.cand_idx]  # (B, C', 3) the usable candidates
        x = torch.gather(cand, 1, contacts[..., None].expand(-1, -1, 3))  # (B, n, 3)
        xd = x.detach().requires_grad_(True)
        with torch.enable_grad():
            (grad,) = torch.autograd.grad(field(xd).sum(), xd)
        n = -grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-9)  # (B, n, 3) inward normals (forces)
        d = field(x)  # (B, n) signed distance, negative inside
        e_dis = d.abs().sum(-1)
        f = n.sum(1)  # (B, 3)
        tau = torch.linalg.cross(x, n, dim=-1).sum(1)  # (B, 3)
        e_fc = (f**2).sum(-1) + (tau**2).sum(-1)
        e_pen = torch.relu(-field(ph.surface)).sum(-1)  # surface (B, P, 3)
        if len(self.pairs):
            c, r = ph.proxy_centres, ph.proxy_radii.to(ph.proxy_centres)  # (B, S, 3), (S,)
            dd = (c[:, self.pairs[:, 0]] - c[:, self.pairs[:, 1]]).norm(dim=-1)
            e_spen = torch.relu(r[self.pairs[:, 0]] + r[self.pairs[:, 1]] - dd).sum(-1)
        else:
            e_spen = torch.zeros_like(e_dis)
        e_joints = (torch.relu(qd - self.hi_d) + torch.relu(self.lo_d - qd)).sum(-1)
        total = e_fc + cfg.w_dis * e_dis + cfg.w_pen * e_pen + cfg.w_spen * e_spen + cfg.w_joints * e_joints
        return total, {"E_fc": e_fc, "E_dis": e_dis, "E_pen": e_pen, "E_spen": e_spen, "E_joints": e_joints}

    # -- initialisation ----------------------------------------------------------------------------------
    def initial(self, hull_points: np.ndarray, hull_normals: np.ndarray, M: int, gen: torch.Generator):
        """Initial poses (t (M, 3), r6 (M, 6), qd (M, D)) for M grasps of one object whose convex hull surface is
        sampled at ``hull_points`` (H, 3) with outward ``hull_normals`` (H, 3)."""
        cfg, h = self.cfg, self.hand
        idx = (
            torch.randperm(len(hull_points), generator=gen)[:M]
            if len(hull_points) >= M
            else torch.randint(len(hull_points), (M,), generator=gen)
        )
        p = torch.as_tensor(hull_points[idx.numpy()], dtype=torch.float32)
        nrm = torch.as_tensor(hull_normals[idx.numpy()], dtype=torch.float32)  # outward
        # jitter the approach direction (-nrm) within a cone, then roll uniformly about it
        jit = math.radians(cfg.jitter_deg)
        a = -nrm
        tilt = torch.rand(M, generator=gen) * jit
        az = torch.rand(M, generator=gen) * 2 * math.pi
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
        roll = torch.rand(M, generator=gen) * 2 * math.pi
        R = align_vectors(self.palm_normal.cpu(), a, roll)  # (M, 3, 3): palm normal -> approach direction
        gap = cfg.distance_min + torch.rand(M, generator=gen) * (cfg.distance_max - cfg.distance_min)
        centre = p + nrm * gap[:, None]  # where the grasp centre goes
        t = centre - torch.einsum("bij,j->bi", R, self.grasp_centre.cpu())
        qd0 = h.reduce(self.init_q[None])[0]
        lo, hi = self.lo_d.cpu(), self.hi_d.cpu()
        noise = torch.randn(M, len(qd0), generator=gen) * cfg.joint_noise * (hi - lo)
        qd = torch.maximum(torch.minimum(qd0 + noise, hi), lo)
        return t, matrix_to_rot6d(R), qd

    # -- optimisation ------------------------------------------------------------------------------------
    def optimize(
        self,
        sdf: SdfStack,
        hull_points: list[np.ndarray],
        hull_normals: list[np.ndarray],
        M: int,
        generators: list[torch.Generator],
        progress=None,
    ) -> SynthesisResult:
        """Optimise M candidates on each of K objects together.

        Parameters
        ----------
        sdf : SdfStack
            K SDF grids.
        hull_points, hull_normals : list of ndarray
            Per object, (H, 3) points on its convex hull and their outward normals (initial poses face them).
        M : int
            Candidates per object.
        generators : list of torch.Generator
            One per object (CPU generators); all randomness of object k comes from ``generators[k]``.
        progress : callable, optional
            ``progress(step, iterations)`` every 50 steps.

        Returns
        -------
        SynthesisResult
            K M grasps, object-major.
        """
        cfg, dev = self.cfg, self.device
        K = len(sdf)
        if not (len(hull_points) == len(hull_normals) == len(generators) == K):
            raise ValueError(
                f"{K} SDF grids but {len(hull_points)} hulls and {len(generators)} generators; give one per object"
            )
        sdf = sdf.to(device=dev, dtype=torch.float32)
        init = [self.initial(hp, hn, M, g) for hp, hn, g in zip(hull_points, hull_normals, generators)]
        t, r6, qd = (torch.cat([x[i] for x in init]).to(dev) for i in range(3))  # (B, .)
        return self._anneal(sdf, t, r6, qd, M, generators, cfg.iterations, progress)

    def refine(
        self,
        sdf: SdfStack,
        root_pose: np.ndarray,
        joints: np.ndarray,
        M: int,
        generators: list[torch.Generator],
        iterations: int | None = None,
        progress=None,
    ) -> SynthesisResult:
        """Optimise given grasps further (e.g. generated ones): the same energy and annealing from their poses.

        Parameters
        ----------
        sdf : SdfStack
            K SDF grids.
        root_pose : ndarray
            (K M, 4, 4) the grasps' root poses, object-major (the M grasps of object 0 first).
        joints : ndarray
            (K M, J) their joint angles (mimic joints follow their leaders; every step is projected into the
            joint limits).
        M : int
            Grasps per object.
        generators : list of torch.Generator
            One per object (contact choices and annealing draws).
        iterations : int, optional
            Steps (default: the config's ``iterations``).

        Returns
        -------
        SynthesisResult
            K M grasps, object-major.
        """
        K = len(sdf)
        if root_pose.shape[0] != K * M or joints.shape[0] != K * M or len(generators) != K:
            raise ValueError(
                f"{K} SDF grids x {M} grasps each need {K * M} poses and {K} generators; "
                f"got {root_pose.shape[0]} poses, {joints.shape[0]} joint rows and {len(generators)} generators"
            )
        dev = self.device
        root = torch.as_tensor(root_pose, dtype=torch.float32, device=dev)  # (B, 4, 4)
        q = torch.as_tensor(joints, dtype=torch.float32, device=dev)  # (B, J)
        qd = self.hand.reduce(q)  # (B, D); projected into the limits by _anneal, as in optimize
        t, r6 = root[:, :3, 3].clone(), matrix_to_rot6d(root[:, :3, :3])  # (B, 3), (B, 6)
        sdf = sdf.to(device=dev, dtype=torch.float32)
        n_it = self.cfg.iterations if iterations is None else iterations
        return self._anneal(sdf, t, r6, qd, M, generators, n_it, progress)

    def _within_limits(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, 9 + D) with its joint part projected into the hand's limits (detached).

        The soft ``E_joints`` term alone let joints drift past their limits (barrett's spread by up to 0.28 rad in
        the shipped dataset): the simulator then clamps them, so the accepted grasp was not the stored one.
        """
        x = x.detach()
        return torch.cat([x[:, :9], torch.maximum(torch.minimum(x[:, 9:], self.hi_d), self.lo_d)], dim=1)

    def _anneal(self, sdf, t, r6, qd, M, generators, iterations, progress) -> SynthesisResult:
        """Simulated-annealing RMSProp steps from (B, 3), (B, 6), (B, D) poses; per-object statistics."""
        cfg, dev = self.cfg, self.device
        K = len(sdf)
        B = K * M
        nc = cfg.n_contact
        contacts = torch.cat([torch.randint(self.n_cand, (M, nc), generator=g) for g in generators]).to(dev)
        x = self._within_limits(torch.cat([t, r6, qd], dim=1)).requires_grad_(True)  # (B, 9 + D)

        def split(x):
            return x[:, :3], x[:, 3:9], x[:, 9:]

        def draws():  # per object: switch (M, nc), new contact (M, nc), acceptance (M,) uniforms
            u = torch.cat([torch.rand(M, 2 * nc + 1, generator=g) for g in generators]).to(dev)  # (B, 2nc+1)
            return u[:, :nc], (u[:, nc : 2 * nc] * self.n_cand).long().clamp_max(self.n_cand - 1), u[:, -1]

        E, terms = self.energy(*split(x), contacts, sdf)
        (g,) = torch.autograd.grad(E.sum(), x)
        v = torch.zeros_like(x)
        for step in range(iterations):
            s = cfg.step_size * cfg.step_decay ** (step // cfg.step_decay_every)
            temp = cfg.temperature * cfg.temperature_decay ** (step // cfg.temperature_decay_every)
            g2 = (g**2).reshape(K, M, -1).mean(1, keepdim=True).expand(K, M, -1).reshape(B, -1)  # per object
            v = cfg.rmsprop_mu * g2 + (1 - cfg.rmsprop_mu) * v
            x_new = self._within_limits(x - s * g / (v.sqrt() + 1e-6)).requires_grad_(True)
            u_switch, c_rand, u_accept = draws()
            c_new = torch.where(u_switch < cfg.switch_probability, c_rand, contacts)
            E_new, terms_new = self.energy(*split(x_new), c_new, sdf)
            (g_new,) = torch.autograd.grad(E_new.sum(), x_new)
            with torch.no_grad():
                accept = u_accept < torch.exp((E - E_new) / temp)
                a = accept[:, None]
                x = torch.where(a, x_new, x).detach().requires_grad_(True)
                g = torch.where(a, g_new, g)
                contacts = torch.where(a, c_new, contacts)
                E = torch.where(accept, E_new, E)
                terms = {k: torch.where(accept, terms_new[k], terms[k]) for k in terms}
            if progress is not None and (step + 1) % 50 == 0:
                progress(step + 1, iterations)
        with torch.no_grad():
            t, r6, qd = split(x)
            root = torch.eye(4).repeat(B, 1, 1)
            root[:, :3, :3] = rot6d_to_matrix(r6).cpu()
            root[:, :3, 3] = t.cpu()
            q = self.hand.expand(qd).cpu()
        energy = {k: v.detach().cpu().double().numpy() for k, v in terms.items()}
        energy["E"] = E.detach().cpu().double().numpy()
        return SynthesisResult(root.double().numpy(), q.double().numpy(), energy)
