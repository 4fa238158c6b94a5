"""Offscreen pictures of grasps (no GPU, no display): posed hand meshes and the object, shaded, several views.

A small painter's-algorithm renderer on matplotlib's Agg backend: every triangle is shaded by a headlight
(Lambert on its normal, plus ambient) and drawn back to front. Enough to see a grasp; not a photoreal image.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["posed_hand_mesh", "render_grasps", "render_evaluated"]

HAND_RGB = np.array([0.30, 0.45, 0.85])
OBJECT_RGB = np.array([0.35, 0.72, 0.40])
#: (azimuth, elevation) in degrees of the views
VIEWS = ((30, 25), (150, 15), (270, 60))


def posed_hand_mesh(hand, q: np.ndarray, root_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hand's surface triangles at one pose: ``(vertices (V, 3), faces (F, 3))`` in the object frame (a usage
    error for a hand without ``surface_meshes``)."""
    from intermash_core.geometry.hand_mesh import posed_hand_mesh as posed

    hand.require("surface_meshes", "grasp pictures")
    v, f, _ = posed(hand, q, root_pose)
    return v, f


def _rot(az: float, el: float) -> np.ndarray:
    a, e = np.radians(az), np.radians(el)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
    return Rx @ Rz  # world -> camera (camera looks along -z)


def _draw(ax, parts, R, span):
    from matplotlib.collections import PolyCollection

    polys, colours, depth = [], [], []
    for v, f, rgb in parts:
        c = v @ R.T  # (V, 3) camera coordinates
        tri = c[f]  # (F, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
        shade = 0.35 + 0.65 * np.abs(n[:, 2])  # headlight, two-sided
        polys.append(tri[:, :, :2])
        colours.append(np.clip(rgb[None] * shade[:, None], 0, 1))
        depth.append(tri[:, :, 2].mean(1))
    P, C, D = np.concatenate(polys), np.concatenate(colours), np.concatenate(depth)
    order = np.argsort(D)  # back (small z) first
    ax.add_collection(PolyCollection(P[order], facecolors=C[order], edgecolors="none", antialiased=False))
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    ax.set_aspect("equal")
    ax.axis("off")


def render_grasps(items: list[dict], path: str | Path, size: float = 2.6) -> Path:
    """One PNG row per grasp, one column per view.

    ``items``: ``{"hand": HandEmbodiment, "q": (J,), "root_pose": (4, 4), "object": ObjectMesh, "title": str}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from intermash_core.files import atomic_write_bytes

    rows = len(items)
    fig, axes = plt.subplots(rows, len(VIEWS), figsize=(size * len(VIEWS), size * rows), squeeze=False)
    for r, it in enumerate(items):
        hv, hf = posed_hand_mesh(it["hand"], it["q"], it["root_pose"])
        o = it["object"]
        parts = [(np.asarray(o.vertices), np.asarray(o.faces), OBJECT_RGB), (hv, hf, HAND_RGB)]
        centre = np.asarray(o.vertices).mean(0)
        parts = [(v - centre, f, c) for v, f, c in parts]
        span = 0.6 * max(np.ptp(np.concatenate([p[0] for p in parts]), axis=0).max(), 0.05)
        for c, (az, el) in enumerate(VIEWS):
            _draw(axes[r, c], parts, _rot(az, el), span)
        axes[r, 0].set_title(it.get("title", ""), fontsize=8, loc="left")
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def render_evaluated(hand, grasps, rows: dict, idx: list[int], objects, path: str | Path) -> Path:
    """:func:`render_grasps` of grasps ``idx`` of ``grasps`` on their objects, each titled with its evaluation
    (``rows``: ``results.jsonl`` rows by grasp index: success and penetration)."""
    items = [
        {
            "hand": hand,
            "q": grasps.joints[i],
            "root_pose": grasps.root_pose[i],
            "object": objects[grasps.object_ids[i]],
            "title": f"{grasps.hand} on {grasps.object_ids[i]}: "
            f"{'success' if rows[i]['success'] else 'failed'}, pen. {rows[i]['penetration_mm']:.1f} mm",
        }
        for i in idx
    ]
    return render_grasps(items, path)
