"""A MANO hand behind the :class:`~intermash_core.interfaces.HandEmbodiment` interface.

Joint vector: 15 joints x 3 axis-angle components (45, radians), named ``<joint>_x|y|z`` in MANO joint
order (index1..3, middle1..3, pinky1..3, ring1..3, thumb1..3). Shape: ``betas`` from the config.
Links are the 16 MANO joints; a link frame sits at its posed joint with the accumulated rotation, so rigid
annotations (keypoints, proxies) follow FK, and surface points follow linear-blend skinning exactly.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from intermash_core.interfaces.embodiment import KEYPOINT_NAMES, HandEmbodiment, SurfaceSamples

from .model import load_mano_model

__all__ = ["ManoHand", "MANO_JOINTS", "MANO_TIPS"]

MANO_JOINTS = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "pinky1",
    "pinky2",
    "pinky3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
)
#: common fingertip vertex ids of the official MANO mesh (thumb, index, middle, ring, pinky)
MANO_TIPS = {"thumb": 745, "index": 317, "middle": 444, "ring": 556, "little": 673}
_FINGER_JOINTS = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "little": (7, 8, 9),
}


def _rodrigues(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3)."""
    theta = aa.norm(dim=-1, keepdim=True).clamp_min(1e-12)  # (..., 1)
    k = aa / theta
    K = torch.zeros(*aa.shape[:-1], 3, 3, dtype=aa.dtype, device=aa.device)
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(K)
    return eye + s * K + (1 - c) * (K @ K)


class ManoHand(HandEmbodiment):
    """Differentiable MANO (pose and shape), batched, CPU/CUDA, float32/float64."""

    rigid_surface = False

    def __init__(
        self,
        model_path,
        betas=None,
        name="mano",
        palm_hint=(0.0, -1.0, 0.0),
        device="cpu",
        dtype="float32",
        fingertip_vertices=None,
    ):
        arrays = load_mano_model(model_path)
        self.name = name
        self.model_path = str(model_path)
        nj = arrays["kintree_table"].shape[1]
        if nj != 16:
            from intermash_core.errors import DataFormatError

            raise DataFormatError(f"{model_path}: MANO has 16 joints, this file has {nj}")
        V = arrays["v_template"].shape[0]
        tips = dict(MANO_TIPS if fingertip_vertices is None else fingertip_vertices)
        if max(tips.values()) >= V:  # a converted or synthetic model: use each finger's farthest vertex
            tips = {}
        f64 = torch.float64
        S = arrays["shapedirs"].shape[2]
        b = torch.zeros(S, dtype=f64)
        if betas is not None:
            bb = torch.as_tensor(list(betas), dtype=f64)[:S]
            b[: len(bb)] = bb
        self.betas = b
        v_shaped = torch.as_tensor(arrays["v_template"]) + torch.einsum(
            "vcs,s->vc", torch.as_tensor(arrays["shapedirs"]), b
        )
        J = torch.as_tensor(arrays["J_regressor"]) @ v_shaped  # (16, 3)
        self._v_shaped, self._J = v_shaped, J
        self._posedirs = torch.as_tensor(arrays["posedirs"]).reshape(V * 3, -1).T.contiguous()  # (135, V*3)
        self._weights = torch.as_tensor(arrays["weights"])
        self.faces = torch.as_tensor(arrays["f"])
        parents = arrays["kintree_table"][0].copy()
        parents[0] = -1
        self._parents = parents.tolist()
        self.link_names = MANO_JOINTS
        self.base_link = "wrist"
        self.joint_names = tuple(f"{j}_{a}" for j in MANO_JOINTS[1:] for a in "xyz")
        self.dof_names = self.joint_names
        self._lower = torch.full((45,), -math.pi, dtype=f64)
        self._upper = torch.full((45,), math.pi, dtype=f64)
        self._template = torch.zeros(45, dtype=f64)
        # tips: given vertex ids, or the vertex farthest from each finger's last joint along its bone
        v0 = v_shaped.numpy()
        w_arg = arrays["weights"].argmax(1)
        if not tips:
            for fn, (_a, bj, c) in _FINGER_JOINTS.items():
                d = (J[c] - J[bj]).numpy()
                cand = np.where(w_arg == c)[0]
                tips[fn] = (
                    int(cand[np.argmax((v0[cand] - J[c].numpy()) @ d)])
                    if len(cand)
                    else int(np.argmax(v0 @ d))
                )
        self._tip_vid = tips
        self.fingertip_links = tuple(MANO_JOINTS[_FINGER_JOINTS[f][2]] for f in _FINGER_JOINTS)
        # palm normal: plane of the non-thumb finger joints, oriented toward the hint
        P = J[[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]].numpy()
        n = np.linalg.svd(P - P.mean(0))[2][2]
        n = n if n @ np.asarray(palm_hint) >= 0 else -n
        self.palm_normal = torch.as_tensor(n, dtype=f64)
        # contact candidates: palmar-facing vertices of finger links (10 per link, farthest-point)
        import trimesh

        mesh = trimesh.Trimesh(v0, arrays["f"], process=False)
        vn = mesh.vertex_normals
        cl, cx = [], []
        for k in range(1, 16):
            ids = np.where((w_arg == k) & (vn @ n > 0.5))[0]
            if len(ids) == 0:
                continue
            sel = [ids[0]]
            d = np.linalg.norm(v0[ids] - v0[ids[0]], axis=1)
            for _ in range(min(10, len(ids)) - 1):
                i = int(np.argmax(d))
                sel.append(ids[i])
                d = np.minimum(d, np.linalg.norm(v0[ids] - v0[ids[i]], axis=1))
            for vid in sel:
                cl.append(k)
                cx.append(v0[vid] - J[k].numpy())
        self._cc_link = torch.tensor(cl, dtype=torch.long)
        self._cc_local = torch.as_tensor(np.array(cx).reshape(-1, 3), dtype=f64)
        # self-collision spheres: 3 per bone, radius = median vertex distance to the bone
        pl, px, pr = [], [], []
        children = {p: i for i, p in enumerate(self._parents) if p >= 0}
        for k in range(1, 16):
            a = J[k].numpy()
            bpt = (
                J[children[k]].numpy()
                if k in children
                else v0[self._tip_vid[[f for f, js in _FINGER_JOINTS.items() if k in js][0]]]
            )
            ids = np.where(w_arg == k)[0]
            seg = bpt - a
            L2 = max(float(seg @ seg), 1e-12)
            if len(ids):
                t = np.clip(((v0[ids] - a) @ seg) / L2, 0, 1)
                r = float(np.median(np.linalg.norm(v0[ids] - (a + t[:, None] * seg), axis=1)))
            else:
                r = 0.008
            for t in (0.2, 0.5, 0.8):
                pl.append(k), px.append(a + t * seg - a), pr.append(max(r * 0.9, 1e-3))
        self._px_link = torch.tensor(pl, dtype=torch.long)
        self._px_local = torch.as_tensor(np.array(px), dtype=f64)
        self._px_radius = torch.as_tensor(pr, dtype=f64)
        ii, jj = torch.triu_indices(len(pl), len(pl), 1)
        rest = np.array([J[k].numpy() + x for k, x in zip(pl, px)])
        keep = [
            (a, b)
            for a, b in zip(ii.tolist(), jj.tolist())
            if pl[a] != pl[b]
            and self._parents[pl[a]] != pl[b]
            and self._parents[pl[b]] != pl[a]
            and np.linalg.norm(rest[a] - rest[b]) >= pr[a] + pr[b] + 1e-3
        ]  # overlapping at rest: structural
        self._proxy_pairs = torch.tensor(keep, dtype=torch.long).reshape(-1, 2)
        kl, kx = [], []
        for name in KEYPOINT_NAMES:
            if name == "wrist":
                kl.append(0), kx.append([0.0, 0.0, 0.0])
                continue
            fn, part = name.split("_")
            js = _FINGER_JOINTS[fn]
            if part == "tip":
                kl.append(js[2]), kx.append((v0[self._tip_vid[fn]] - J[js[2]].numpy()).tolist())
            else:
                kl.append(js[("base", "knuckle", "joint").index(part)]), kx.append([0.0, 0.0, 0.0])
        self._kp_link = torch.tensor(kl, dtype=torch.long)
        self._kp_local = torch.tensor(kx, dtype=f64)
        self._kp_mask = torch.ones(len(KEYPOINT_NAMES), dtype=torch.bool)
        self._device, self._dtype = torch.device("cpu"), f64
        self._samples: dict = {}
        self._move(
            torch.device(device), {"float32": torch.float32, "float64": torch.float64}.get(str(dtype), dtype)
        )

    def _move(self, device, dtype):
        for k, v in list(vars(self).items()):
            if isinstance(v, torch.Tensor):
                setattr(self, k, v.to(device=device, dtype=dtype) if v.is_floating_point() else v.to(device))
        self._device, self._dtype = device, dtype
        self._samples = {}

    def to(self, device=None, dtype=None):
        import copy

        dt = (
            {"float32": torch.float32, "float64": torch.float64}.get(str(dtype), dtype)
            if dtype is not None
            else self._dtype
        )
        dev = torch.device(device) if device is not None else self._device
        new = copy.copy(self)
        new._move(dev, dt)
        return new

    @property
    def dtype(self):
        return self._dtype

    @property
    def lower(self):
        return self._lower

    @property
    def upper(self):
        return self._upper

    @property
    def template_q(self):
        return self._template

    def expand(self, q_dof):
        return q_dof

    def reduce(self, q):
        return q

    def random_q(self, n, generator=None):
        """(n, 45) random small poses (|axis-angle| <= 0.6 per component), for tests and sampling."""
        u = torch.rand(n, 45, generator=generator, dtype=torch.float64) * 1.2 - 0.6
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
            area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
            fi = rng.choice(len(f), size=n, p=area / area.sum())
            u, w = rng.random(n), rng.random(n)
            su = np.sqrt(u)
            bary = np.stack([1 - su, su * (1 - w), su * w], 1)
            pts = np.einsum("pj,pjd->pd", bary, tri[fi])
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
