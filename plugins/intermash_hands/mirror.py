"""Mirroring a description (left-hand variants are data: ``mirror: y`` in a manifest)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .robot_model import Geometry, Link, RobotDescription
from .urdf_write import to_urdf_text

__all__ = ["mirror_description"]


def mirror_description(desc: RobotDescription, axis: str = "y") -> RobotDescription:
    """Mirror a description across the plane normal to ``axis`` through the root origin.

    Every transform T becomes S T S (S = diag with -1 on ``axis``); rotation axes (pseudo-vectors) become
    -S a so positive joint angles still mean the mirrored motion; meshes are reflected and their faces flipped.
    Returns a new description whose ``model_text`` is a URDF with the mirrored kinematics.
    """
    idx = "xyz".index(axis)
    S = np.eye(4)
    S[idx, idx] = -1.0
    S3 = S[:3, :3]

    def mt(T):  # (4, 4) -> (4, 4)
        return S @ T @ S

    def mg(g: Geometry) -> Geometry:
        g2 = dataclasses.replace(g, origin=mt(g.origin))
        if g.kind == "mesh":
            g2.scale = tuple(-s if i == idx else s for i, s in enumerate(g.scale))
        return g2

    links = {
        n: Link(
            n,
            [mg(g) for g in lk.visuals],
            [mg(g) for g in lk.collisions],
            # S F S is a proper rotation again, and S I S its tensor: the principal moments stay
            None if lk.inertial is None else dataclasses.replace(lk.inertial, frame=mt(lk.inertial.frame)),
        )
        for n, lk in desc.links.items()
    }
    # a rotation axis is a pseudo-vector (-S a keeps the joint angle's meaning); a sliding axis is a vector (S a)
    joints = [
        dataclasses.replace(
            j, origin=mt(j.origin), axis=(S3 @ j.axis) if j.type == "prismatic" else -(S3 @ j.axis)
        )
        for j in desc.joints
    ]
    out = RobotDescription(
        desc.path, "urdf", desc.name + "_mirrored", links, joints, desc.root, "", {}, list(desc.notes)
    )
    out.model_text = to_urdf_text(out)
    out.notes.append(f"mirrored across the {axis}=0 plane")
    return out
