"""``intermash view ... --export FILE.html``: one self-contained static page of the same scene.

viser serialises a scene (``ViserServer.get_scene_serializer()``) and its ``as_html()`` writes the recording
base64-encoded into viser's own single-file client (JavaScript, styles and fonts inlined), so the page opens
offline from disk with no network and no server. Several grasps become a timeline: each grasp is held for
``seconds`` and the page's playback bar (pause with the space bar) steps through them; each grasp carries its
caption as a label. GUI controls (filters, sliders) are not part of a static page: the export holds the grasps
the filters selected (at most ``max_grasps``).
"""

from __future__ import annotations

import html
import re
from pathlib import Path

from .layers import Layer, Scene

__all__ = ["export_html", "scene_html"]


def _plain(markdown: str) -> str:
    text = markdown.replace("  \n", "\n").replace("**", "").replace("`", "")
    return re.sub(r"\n{2,}", "\n", text).strip()


def _captioned(scene: Scene) -> Scene:
    if not scene.caption:
        return scene
    c = scene.centre
    top = (c[0], c[1], c[2] + 1.15 * scene.radius)
    label = Layer("caption", "label", "caption", __import__("numpy").array([top]), text=_plain(scene.caption))
    return Scene(scene.layers + [label], scene.caption, scene.title, scene.centre, scene.radius, scene.info)


def _framing(scenes: list[Scene]) -> Scene:
    """One camera for all grasps (it does not move between them): the first grasp's view, at the median of the
    grasps' framing radii, a little higher so the captions fit."""
    import numpy as np

    r = float(np.median([sc.radius for sc in scenes]))
    c = np.asarray(scenes[0].centre, dtype=np.float64) + np.array([0.0, 0.0, 0.2 * r])
    return Scene([], centre=tuple(c), radius=1.1 * r, view=scenes[0].view)


def scene_html(scenes: list[Scene], title: str = "intermash view", seconds: float = 3.0, visible=None) -> str:
    """The HTML of a page showing ``scenes`` one after another (``seconds`` each)."""
    from intermash_core.errors import UsageError

    from .server import draw_scene, new_server, set_camera, stop_server

    if not scenes:
        raise UsageError("export: nothing to export (no grasp matches the filters)")
    server = new_server("127.0.0.1", 0)
    try:
        set_camera(server, _framing(scenes), panel_shift=0.0)  # one camera for all; no control panel
        serializer = server.get_scene_serializer()
        drawn = None
        vis = dict(visible or {})
        vis.setdefault("caption", True)
        for sc in scenes:
            drawn = draw_scene(server, _captioned(sc), vis or None, drawn=drawn)
            serializer.insert_sleep(seconds)
        page = serializer.as_html()
    finally:
        stop_server(server)
    page = page.replace("<title>Viser</title>", f"<title>{html.escape(title)}</title>", 1)
    return page


def export_html(
    path: str | Path, scenes: list[Scene], title: str = "intermash view", seconds: float = 3.0, visible=None
) -> Path:
    """Write :func:`scene_html` to ``path`` atomically and return the path."""
    from intermash_core.files import atomic_write_text

    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        from intermash_core.errors import UsageError

        raise UsageError(f"--export {path}: the page is HTML; give a file name ending in .html")
    return atomic_write_text(path, scene_html(scenes, title, seconds, visible))
