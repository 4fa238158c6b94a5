"""Physics terms on token predictions: ``L_phys`` of the points decoded (differentiably) from clean tokens.

For a batch of predicted clean tokens (raw units, full layout) the representation decodes hand points per anchor
``h`` (B, n, R, 3) and, where it has them, contact strengths per anchor. With the object's signed distance field
``sdf`` (negative inside):

* ``penetration`` (ERF-like): mean over grasps of the deepest hand point inside the object, ``max relu(-sdf(h))``;
* ``penetration_mean`` (dense): the mean depth of every hand point inside the object, ``sum relu(-sdf(h)) /
  #inside`` (0 when none is inside); unlike the maximum, its gradient reaches every penetrating point, so it
  moves the patches that are inside rather than the whole hand;
* ``contact`` (SPF-like): hand points pulled onto the surface, weighted by their anchor's contact strength (the
  mean decoded contact of the anchor's object patch; uniform where the representation has no contact), counting
  only points within ``contact_radius`` of the surface: ``sum_i w_i |sdf(h_i)| / sum_i w_i``;
* ``self`` (SRF-like): patches of anchors that are far apart on the template hand must not meet:
  ``sum_{i,j} relu(self_margin - |c_i - c_j|)`` over anchor pairs whose template centres are more than
  ``self_separation`` apart (c = decoded patch centres), divided by the number of such pairs.

Everything is differentiable in the tokens; the object fields are an :class:`~intermash_core.geometry.sdf_grid.
SdfStack` gathered per grasp from a bank built once per object
(:class:`~intermash_core.geometry.sdf_grid.SdfBank`).
"""

from __future__ import annotations

import dataclasses

import torch

from intermash_core.geometry.sdf_grid import SdfStack

__all__ = ["PhysicsConfig", "PhysicsLoss"]


@dataclasses.dataclass
class PhysicsConfig:
    """Weights and constants of ``L_phys`` (one instance for training, one for guided sampling)."""

    penetration: float = 1.0  # weight of the penetration term (m)
    penetration_mean: float = 0.0  # weight of the dense penetration term (m)
    contact: float = 1.0  # weight of the contact pulling term (m)
    self: float = 1.0  # weight of the self-penetration term (m)
    resolution: int = 16  # decoded points per anchor
    contact_radius: float = 0.02  # m: hand points within this of the surface are pulled onto it
    self_margin: float = 0.01  # m: far-apart patches closer than this are penetrating
    self_separation: float = 0.04  # m: template centres at least this far apart count as "far apart"
    sdf_resolution: int = 32  # object SDF grids (built once per object, cached on disk)


class PhysicsLoss:
    """``L_phys`` of raw full-layout tokens under a representation (see the module docstring)."""

    def __init__(self, representation, cfg: PhysicsConfig, template_centres: torch.Tensor | None = None):
        self.rep = representation
        self.cfg = cfg
        lay = representation.layout
        self.has_contact = any(g.name == "contact.sh" for g in lay.groups)

    def pair_mask(self, template_centres: torch.Tensor) -> torch.Tensor:
        """(B, n, n) float: anchor pairs far apart on the template hand (template_centres (B, n, 3))."""
        d = torch.cdist(template_centres, template_centres)  # (B, n, n)
        return (d > self.cfg.self_separation).to(template_centres.dtype)

    def terms(
        self, tokens: torch.Tensor, sdf: SdfStack, template_centres: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Per-grasp terms of (B, n, D) raw tokens: ``{"penetration", "penetration_mean", "contact", "self"}``,
        (B,) each."""
        cfg = self.cfg
        dec = self.rep.decode(tokens, resolution=cfg.resolution)
        h = dec.hand_points  # (B, n, R, 3)
        B, n, R, _ = h.shape
        d = sdf(h.reshape(B, n * R, 3)).reshape(B, n, R)  # signed distance of every hand point
        depth = torch.relu(-d)  # (B, n, R)
        pen = depth.amax(dim=(1, 2))  # (B,) deepest point inside
        inside = (d < 0).to(h.dtype).sum(dim=(1, 2))  # (B,)
        pen_mean = depth.sum(dim=(1, 2)) / inside.clamp_min(1.0)  # (B,) mean depth of the inside points
        if self.has_contact and dec.contact is not None:
            w = dec.contact.mean(-1).clamp(0, 1)  # (B, n) contact strength of each anchor's object patch
        else:
            w = torch.ones(B, n, dtype=h.dtype, device=h.device)
        near = (d.abs() < cfg.contact_radius).to(h.dtype)  # (B, n, R)
        ww = w[..., None] * near
        contact = (ww * d.abs()).sum(dim=(1, 2)) / ww.sum(dim=(1, 2)).clamp_min(1e-6)  # (B,)
        if template_centres is not None and cfg.self > 0:
            c = h.mean(2)  # (B, n, 3) decoded patch centres
            dc = torch.cdist(c, c)  # (B, n, n)
            m = self.pair_mask(template_centres.to(h))
            selfpen = (torch.relu(cfg.self_margin - dc) * m).sum(dim=(1, 2)) / m.sum(dim=(1, 2)).clamp_min(1)
        else:
            selfpen = torch.zeros(B, dtype=h.dtype, device=h.device)
        return {"penetration": pen, "penetration_mean": pen_mean, "contact": contact, "self": selfpen}

    def __call__(self, tokens, sdf, template_centres=None) -> torch.Tensor:
        """(B,) weighted sum of the terms."""
        t = self.terms(tokens, sdf, template_centres)
        c = self.cfg
        out = c.penetration * t["penetration"] + c.contact * t["contact"] + c.self * t["self"]
        return out + c.penetration_mean * t["penetration_mean"] if c.penetration_mean else out
