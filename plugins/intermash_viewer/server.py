"""The live viewer (viser): a local web server showing :mod:`.layers` scenes with controls.

:func:`draw_scene` puts a :class:`~intermash_viewer.layers.Scene` into a viser scene (also used by the export);
:class:`GraspViewer` steps through the grasps of a source (filters by object and success);
:class:`HandViewer` shows a hand with one slider per DoF. Both bind to ``127.0.0.1`` unless another host is
given.
"""

from __future__ import annotations

import contextlib
import io
import threading
from typing import Any

import numpy as np

from .hand_view import hand_scene
from .layers import GROUPS, Scene

__all__ = [
    "draw_scene",
    "configure_look",
    "GraspViewer",
    "HandViewer",
    "new_server",
    "stop_server",
    "require_viser",
]

DEFAULT_HOST = "127.0.0.1"


def require_viser():
    """Import viser or raise :class:`~intermash_core.errors.MissingDependencyError` saying how to install it."""
    try:
        import viser
    except ImportError as exc:
        from intermash_core.errors import MissingDependencyError

        raise MissingDependencyError(
            f"intermash view needs the viser package (pip install 'viser==1.1.1'); importing it failed: {exc}"
        ) from exc
    return viser


def new_server(host: str = DEFAULT_HOST, port: int = 8080):
    """A viser server on ``host:port`` (viser moves to the next free port when ``port`` is taken; ``port=0``
    takes any free one), with the viewer's look."""
    viser = require_viser()
    import logging

    # a browser's unused speculative connections make websockets log "opening handshake failed" tracebacks
    logging.getLogger("websockets.server").setLevel(logging.CRITICAL)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner; the CLI prints the URL
        server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(control_width="large", show_share_button=False)
    configure_look(server)
    return server


def stop_server(server) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def configure_look(server) -> None:
    """Z up, plain lights (no environment map or shadows: fast on software renderers and headless browsers)."""
    server.scene.set_up_direction("+z")
    server.scene.configure_environment_map(hdri=None)
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    server.scene.add_light_ambient("/viewer_lights/ambient", intensity=1.2)
    server.scene.add_light_hemisphere("/viewer_lights/hemi", intensity=0.8)


def set_camera(server, scene: Scene, direction=None, panel_shift: float = 0.8) -> None:
    """Look at the scene's framing sphere from ``direction`` (default: the scene's ``view``), shifted so the
    scene sits left of the control panel."""
    c = np.asarray(scene.centre, dtype=np.float64)
    d = np.asarray(direction if direction is not None else scene.view, dtype=np.float64)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(-d, up)
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-6 else np.array([1.0, 0.0, 0.0])
    r = max(scene.radius, 0.03)
    look = c + right * panel_shift * r
    server.initial_camera.look_at = tuple(look)
    server.initial_camera.position = tuple(look + d * r * 3.4)
    server.initial_camera.near = 0.002
    server.initial_camera.fov = 50 * np.pi / 180


_SPHERE: Any = None


def _unit_sphere():
    global _SPHERE
    if _SPHERE is None:
        import trimesh

        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        _SPHERE = (np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))
    return _SPHERE


def draw_scene(
    server, scene: Scene, visible: dict[str, bool] | None = None, prefix: str = "/scene", drawn=None
):
    """Draw ``scene`` under ``prefix``; layers of ``drawn`` (the names a previous call returned) that the new
    scene lacks are removed. Returns ``{layer name: handle}``."""
    visible = dict(GROUPS if visible is None else visible)
    handles = {}
    sc = server.scene
    drawn = drawn or {}
    for la in scene.layers:
        name = f"{prefix}/{la.name}"
        show = visible.get(la.group, True)
        key = _digest(la)
        old = drawn.get(la.name)
        if (
            old is not None and len(old) > 2 and old[2] == key
        ):  # unchanged (anchors, the same object): keep it
            old[0].visible = show
            handles[la.name] = old
            continue
        if la.kind == "mesh":
            h = sc.add_mesh_simple(
                name,
                np.asarray(la.positions, np.float32),
                np.asarray(la.faces, np.uint32),
                color=la.color,
                opacity=la.opacity,
                side="double" if la.opacity is None else "front",  # a see-through mesh: one layer, not two
                cast_shadow=False,
                receive_shadow=False,
                visible=show,
            )
        elif la.kind == "points":
            colors = la.colors if la.colors is not None else np.asarray(la.color, np.uint8)
            h = sc.add_point_cloud(
                name,
                np.asarray(la.positions, np.float32).reshape(-1, 3),
                colors,
                point_size=la.size,
                point_shape="circle",
                precision="float32",
                point_shading="flat",
                visible=show,
            )
        elif la.kind == "spheres":
            v, f = _unit_sphere()
            n = len(la.positions)
            colors = la.colors if la.colors is not None else np.tile(np.asarray(la.color, np.uint8), (n, 1))
            h = sc.add_batched_meshes_simple(
                name,
                v,
                f,
                batched_wxyzs=np.tile(np.array([1.0, 0, 0, 0], np.float32), (n, 1)),
                batched_positions=np.asarray(la.positions, np.float32).reshape(-1, 3),
                batched_scales=np.asarray(la.radii, np.float32),
                batched_colors=np.asarray(colors, np.uint8).reshape(-1, 3),
                opacity=la.opacity,
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
                visible=show,
            )
        elif la.kind == "label":
            h = sc.add_label(name, la.text, position=tuple(float(x) for x in la.positions[0]), visible=show)
        else:  # pragma: no cover - the scene module only makes the kinds above
            raise ValueError(f"unknown layer kind {la.kind!r}")
        handles[la.name] = (h, la.group, key)
    for name, entry in drawn.items():
        if name not in handles:
            entry[0].remove()
    return handles


def _digest(la) -> str:
    """What a layer draws, as a hash (equal layers are not sent again)."""
    import hashlib

    h = hashlib.sha1(f"{la.kind}|{la.group}|{la.color}|{la.size}|{la.opacity}|{la.text}".encode())
    for a in (la.positions, la.faces, la.colors, la.radii):
        if a is not None:
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


class _Viewer:
    def __init__(self, host: str, port: int, visible: dict[str, bool] | None = None):
        self.server = new_server(host, port)
        self._lock = threading.RLock()
        self._drawn: dict = {}
        self.visible = {**GROUPS, **(visible or {})}
        self.error: str | None = None

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        if ":" in shown and not shown.startswith("["):
            shown = f"[{shown}]"
        return f"http://{shown}:{self.port}/"

    def _layer_toggles(self, groups):
        gui = self.server.gui
        with gui.add_folder("Layers"):
            for g in groups:
                cb = gui.add_checkbox(g, initial_value=self.visible.get(g, True))

                @cb.on_update
                def _(event, g=g, cb=cb):
                    self.visible[g] = bool(cb.value)
                    for h, grp, *_ in self._drawn.values():
                        if grp == g:
                            h.visible = bool(cb.value)

    def _draw(self, scene: Scene):
        with self._lock:
            self._drawn = draw_scene(self.server, scene, self.visible, drawn=self._drawn)

    def stop(self) -> None:
        stop_server(self.server)


class GraspViewer(_Viewer):
    """Step through the grasps of a :class:`~intermash_viewer.sources.ViewSource`.

    Controls: object filter, success filter (evaluation folders), a slider over the selected grasps with
    previous / next buttons, the grasp's caption (with its result), layer checkboxes, and (grasp files and
    evaluation folders) a checkbox fitting the representation to the shown grasp to show its patches.
    """

    def __init__(
        self,
        builder,
        host: str = DEFAULT_HOST,
        port: int = 8080,
        object_id=None,
        success=None,
        start=0,
        visible=None,
    ):
        src = builder.source
        selection = src.select(object_id, success)
        if not selection:
            from intermash_core.errors import UsageError

            raise UsageError(f"{src.path}: no grasp matches object={object_id!r} success={success!r}")
        super().__init__(host, port, visible)
        self.builder = builder
        self.selection = selection
        gui = self.server.gui
        gui.add_markdown(f"**intermash view** {src.kind}: `{src.path.name}`  \n{len(src)} grasps")
        with gui.add_folder("Grasps"):
            prev_b, next_b = self._grasp_controls(object_id, success, start)
        self.caption = gui.add_markdown("")
        groups = [
            g
            for g in GROUPS
            if g in {"object", "hand", "contact", "anchors", "hand patches", "object patches"}
        ]
        self._layer_toggles(groups)
        self._wire_controls(prev_b, next_b)
        try:
            first = self.show(raise_errors=True)  # a source that cannot be shown fails the command
        except BaseException:
            self.stop()
            raise
        if first is not None:
            set_camera(self.server, first)

    def _grasp_controls(self, object_id, success, start):
        """The object and success filters, the grasp slider, the count and (grasp files and evaluation folders
        with a representation) the patch-fit checkbox; returns the previous and next buttons."""
        gui, src, builder = self.server.gui, self.builder.source, self.builder
        objs = ["all"] + sorted(set(src.object_ids))
        self.object_dd = gui.add_dropdown("object", objs, initial_value=object_id or "all")
        self.success_dd = None
        if src.kind == "eval":
            from .sources import SUCCESS_FILTERS

            self.success_dd = gui.add_dropdown("success", SUCCESS_FILTERS, initial_value=success or "all")
        n = len(self.selection)
        self.slider = gui.add_slider(
            "grasp", min=0, max=max(n - 1, 1), step=1, initial_value=min(start, n - 1)
        )
        self.count = gui.add_markdown(f"{n} grasps selected")
        prev_b = gui.add_button("previous")
        next_b = gui.add_button("next")
        if src.kind != "tokens" and builder.representation is not None:
            self.patch_cb = gui.add_checkbox("fit patches (slow)", initial_value=builder.patches)

            @self.patch_cb.on_update
            def _(event):
                builder.patches = bool(self.patch_cb.value)
                self.show()

        return prev_b, next_b

    def _wire_controls(self, prev_b, next_b) -> None:
        """The slider shows its grasp, the buttons step it, and a filter change selects again from the first."""
        src = self.builder.source

        @self.slider.on_update
        def _(event):
            self.show()

        @prev_b.on_click
        def _(event):
            self.slider.value = max(0, int(self.slider.value) - 1)

        @next_b.on_click
        def _(event):
            self.slider.value = min(len(self.selection) - 1, int(self.slider.value) + 1)

        def refilter(event):
            sel = src.select(self.object_dd.value, self.success_dd.value if self.success_dd else None)
            self.selection = sel
            self.count.content = f"{len(sel)} grasps selected"
            self.slider.max = max(len(sel) - 1, 1)
            if int(self.slider.value) != 0:
                self.slider.value = 0  # triggers show()
            else:
                self.show()

        self.object_dd.on_update(refilter)
        if self.success_dd is not None:
            self.success_dd.on_update(refilter)

    def current(self) -> int | None:
        if not self.selection:
            return None
        k = min(int(self.slider.value), len(self.selection) - 1)
        return self.selection[k]

    def show(self, raise_errors: bool = False) -> Scene | None:
        """Draw the current grasp; errors are shown in the panel (the server keeps running) unless
        ``raise_errors``."""
        pos = self.current()
        if pos is None:
            self.caption.content = "no grasp matches the filters"
            with self._lock:
                self._drawn = draw_scene(self.server, Scene([]), self.visible, drawn=self._drawn)
            return None
        try:
            scene = self.builder.grasp_scene(pos)
        except Exception as exc:
            if raise_errors:
                raise
            self.error = str(exc)
            self.caption.content = f"**cannot show grasp {pos}**: {exc}"
            return None
        self.caption.content = scene.caption
        self._draw(scene)
        return scene


class HandViewer(_Viewer):
    """A hand alone with one slider per independent DoF (limits from the manifest)."""

    def __init__(self, hand, host: str = DEFAULT_HOST, port: int = 8080, link_meshes=None, visible=None):
        import torch

        super().__init__(host, port, visible)
        self.hand = hand
        self.link_meshes = link_meshes
        with torch.no_grad():
            lo = hand.reduce(hand.lower[None])[0].double().numpy()
            hi = hand.reduce(hand.upper[None])[0].double().numpy()
            t = hand.reduce(hand.template_q[None])[0].double().numpy()
        self.lower, self.upper, self.template = lo, hi, t
        names = list(getattr(hand, "dof_names", hand.joint_names))
        gui = self.server.gui
        self.caption = gui.add_markdown("")
        self.sliders = []
        with gui.add_folder("Joints"):
            reset = gui.add_button("template pose")
            for k, name in enumerate(names):
                lo_k, hi_k = float(lo[k]), float(hi[k])
                if not hi_k > lo_k:
                    hi_k = lo_k + 1e-6
                s = gui.add_slider(
                    name,
                    min=lo_k,
                    max=hi_k,
                    step=(hi_k - lo_k) / 200,
                    initial_value=float(np.clip(t[k], lo_k, hi_k)),
                )
                s.on_update(lambda event: self.show())
                self.sliders.append(s)

        @reset.on_click
        def _(event):
            for s, v in zip(self.sliders, self.template):
                s.value = float(np.clip(v, s.min, s.max))

        self._layer_toggles(
            ["hand", "fingertips", "keypoints", "contact candidates", "collision proxies", "labels"]
        )
        first = self.show()
        set_camera(self.server, first)

    def q(self) -> np.ndarray:
        import torch

        dof = torch.as_tensor(
            np.array([[float(s.value) for s in self.sliders]]), dtype=self.hand.template_q.dtype
        )
        with torch.no_grad():
            return self.hand.expand(dof)[0].double().numpy()

    def show(self) -> Scene:
        scene = hand_scene(self.hand, self.q(), link_meshes=self.link_meshes)
        self.caption.content = scene.caption
        self._draw(scene)
        return scene
