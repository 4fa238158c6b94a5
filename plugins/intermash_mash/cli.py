"""``intermash hand patches NAME --png FILE``: the template coloured by anchor index."""

from __future__ import annotations

from pathlib import Path

from intermash_core.interfaces.patches import anchor_colours

__all__ = ["add_commands", "anchor_colours", "render_patches"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import command_group

    g = command_group(subparsers, "hand", "add, check and inspect hands")
    p = g.add_parser(
        "patches",
        help="render a hand's template patches coloured by anchor (same colour = same anchor on every hand)",
    )
    p.add_argument("names", nargs="+", help="hand name(s); several hands are drawn side by side")
    p.add_argument("--png", type=Path, required=True)
    p.add_argument("--anchors", type=int, default=128)
    p.set_defaults(func=_cmd_patches)


def render_patches(names, png: Path, n_anchors: int = 128) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from intermash_core import create
    from intermash_core.files import atomic_write_bytes

    from .representation import InterMASH, InterMASHConfig

    rep = InterMASH(InterMASHConfig(n_anchors=n_anchors))
    cols = anchor_colours(rep.anchors.numpy())
    fig = plt.figure(figsize=(4.2 * len(names), 4.6))
    for k, name in enumerate(names):
        h = create("hands", name, {"dtype": "float64"})
        c, s, _ = rep.correspondence(h)
        with torch.no_grad():
            pts = h.surface_points(h.template_q[None], s)[0].numpy()
        T = c.canonical
        can = pts @ T[:3, :3].T + T[:3, 3]
        ax = fig.add_subplot(1, len(names), k + 1)
        order = np.argsort(can[:, 2])  # palm side (+z) drawn last, on top
        ax.scatter(can[order, 0], can[order, 1], c=cols[c.labels[order]], s=1.2, linewidths=0)
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {n_anchors} patches (palm view)")
        ax.axis("off")
    import io

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(png, buf.getvalue())


def _cmd_patches(args) -> int:
    from intermash_core.files import check_output_file

    check_output_file(args.png, "--png", ".png file")  # before the rendering
    out = render_patches(args.names, args.png, args.anchors)
    print(f"wrote {out}")
    return 0
