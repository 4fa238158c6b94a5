"""``intermash view PATH | --hand NAME [--port P] [--host H] [--export FILE.html] [--screenshot FILE.png]``."""

from __future__ import annotations

import time
from pathlib import Path

from intermash_core.errors import UnknownComponentError, UsageError

__all__ = ["add_commands", "build_viewer", "build_scenes", "open_hand"]

DESCRIPTION = """\
View grasps in the browser: a grasp file (*.grasps.safetensors), a token folder (`intermash encode --out`)
or an evaluation folder (`intermash eval --out`): the object, the hand posed by each grasp (step through them,
filter by object and success), the anchors, the hand and object patches coloured by anchor, the contact map,
and for evaluation folders each grasp's result. `--hand NAME` shows a hand alone with joint sliders,
fingertips, keypoints, contact candidates and collision proxies. The server listens on 127.0.0.1 unless
--host says otherwise. `--export FILE.html` writes a self-contained page instead (opens offline).
"""


def add_commands(subparsers) -> None:
    from .sources import SUCCESS_FILTERS

    p = subparsers.add_parser(
        "view",
        help="view grasps, tokens, evaluation results or a hand in the browser (or export an HTML page)",
        description=DESCRIPTION,
    )
    p.add_argument("path", nargs="?", type=Path, help="grasp file, token folder or evaluation folder")
    p.add_argument("--hand", default=None, help="view this registered hand alone (no PATH)")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--port", type=int, default=8080, help="port (the next free one if taken; default 8080)")
    p.add_argument(
        "--objects", default=None, help="object set or mesh folder (default: the one the files name)"
    )
    p.add_argument(
        "--grasps",
        type=Path,
        default=None,
        help="evaluation folders without eval_config.json (evaluations inside other jobs): the evaluated grasp file",
    )
    p.add_argument("--object", default=None, help="show only grasps on this object id")
    p.add_argument(
        "--success", default=None, choices=SUCCESS_FILTERS, help="evaluation folders: show only these"
    )
    p.add_argument("--grasp", type=int, default=0, help="start at this grasp of the selection (0-based)")
    p.add_argument("--representation", default=None, help="representation whose anchors/patches are shown")
    p.add_argument(
        "-o", "--rep-option", action="append", default=[], metavar="KEY=VALUE", help="representation option"
    )
    p.add_argument(
        "--patches",
        action="store_true",
        help="grasp files / evaluation folders: fit the representation to each shown grasp to show its patches",
    )
    p.add_argument("--resolution", type=int, default=24, help="decoded points per patch")
    p.add_argument(
        "--export", type=Path, default=None, metavar="FILE.html", help="write a self-contained page and exit"
    )
    p.add_argument(
        "--max-grasps", type=int, default=20, help="--export: at most this many grasps (default 20)"
    )
    p.add_argument(
        "--seconds", type=float, default=3.0, help="--export: seconds per grasp on the page's timeline"
    )
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="save a headless-Chromium screenshot and exit",
    )
    p.add_argument("--size", default="1280x800", help="--screenshot: WIDTHxHEIGHT")
    p.set_defaults(func=_cmd_view)


def _rep_options(items: list[str]) -> dict | None:
    if not items:
        return None
    bad = [s for s in items if "=" not in s]
    if bad:
        raise UsageError(f"-o/--rep-option takes KEY=VALUE, got {bad[0]!r}")
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.from_dotlist(list(items)))


def open_hand(name: str):
    from intermash_core import create

    try:
        return create("hands", name, {"dtype": "float64"})
    except UnknownComponentError as exc:
        raise UsageError(
            f"--hand {name!r}: {exc} (add one with `intermash hand add FILE --name NAME`)"
        ) from exc


def _check_args(args) -> None:
    if args.path is None and args.hand is None:
        raise UsageError("view: give a PATH (grasp file, token folder or evaluation folder) or --hand NAME")
    if args.path is not None and args.hand is not None:
        raise UsageError("view: give either a PATH or --hand NAME, not both")
    if args.max_grasps < 1:
        raise UsageError(f"--max-grasps must be at least 1, got {args.max_grasps}")
    if not 0 <= args.port < 65536:
        raise UsageError(f"--port must lie in [0, 65535], got {args.port}")
    if args.export is None and args.screenshot is None:
        check_host(args.host)


def check_host(host: str) -> None:
    """Refuse a ``--host`` this machine cannot listen on (before: the server retried port after port, forever).

    Raises
    ------
    UsageError
        ``host`` does not resolve, or is not an address of this machine.
    """
    import socket

    try:
        family, kind, _, _, addr = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind) as s:
            s.bind(addr)
    except OSError as exc:
        raise UsageError(
            f"--host {host}: cannot listen there ({exc.strerror or exc}); give an address of this machine: "
            "127.0.0.1 (this machine only, the default) or 0.0.0.0 (every network interface)"
        ) from None


def _builder(args):
    from .scene import SceneBuilder
    from .sources import open_source

    source = open_source(args.path, args.objects, args.grasps)
    return SceneBuilder(
        source,
        representation=args.representation,
        representation_options=_rep_options(args.rep_option),
        patches=args.patches,
        resolution=args.resolution,
    )


def build_scenes(args) -> tuple[list, str]:
    """The scenes an export holds (``--object`` / ``--success`` / ``--grasp`` / ``--max-grasps``) and a title."""
    from .hand_view import hand_scene

    if args.hand is not None:
        hand = open_hand(args.hand)
        return [hand_scene(hand)], f"intermash hand {hand.name}"
    b = _builder(args)
    sel = b.source.select(args.object, args.success)
    sel = sel[args.grasp : args.grasp + args.max_grasps]
    if not sel:
        raise UsageError(f"{args.path}: no grasp matches object={args.object!r} success={args.success!r}")
    return [b.grasp_scene(i) for i in sel], f"intermash view {Path(args.path).name}"


def build_viewer(args, host: str | None = None, port: int | None = None):
    """The live viewer (:class:`~intermash_viewer.server.GraspViewer` or ``HandViewer``) for parsed arguments."""
    from .server import GraspViewer, HandViewer, require_viser

    require_viser()
    host = args.host if host is None else host
    port = args.port if port is None else port
    if args.hand is not None:
        return HandViewer(open_hand(args.hand), host, port)
    return GraspViewer(_builder(args), host, port, args.object, args.success, args.grasp)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must be WIDTHxHEIGHT, e.g. 1280x800; got {text!r}") from None
    if w < 64 or h < 64:
        raise UsageError(f"--size {text}: at least 64x64")
    return w, h


def _cmd_view(args) -> int:
    from intermash_core.files import check_output_file

    _check_args(args)
    size = _size(args.size)
    if args.export is not None:  # output paths are checked before the scenes are built
        check_output_file(args.export, "--export", ".html file")
    if args.screenshot is not None:
        check_output_file(args.screenshot, "--screenshot", ".png file")
    if args.export is not None:
        from .export import export_html

        scenes, title = build_scenes(args)
        out = export_html(args.export, scenes, title=title, seconds=args.seconds)
        print(f"wrote {out} ({len(scenes)} scene{'s' * (len(scenes) != 1)}; opens offline)")
        if args.screenshot is not None:
            from .snapshot import screenshot

            screenshot(out.resolve().as_uri(), args.screenshot, size=size)
            print(f"wrote {args.screenshot}")
        return 0
    if args.screenshot is not None:
        from .snapshot import screenshot

        viewer = build_viewer(args, host="127.0.0.1", port=0)
        try:
            screenshot(viewer.url, args.screenshot, size=size)
        finally:
            viewer.stop()
        print(f"wrote {args.screenshot}")
        return 0
    viewer = build_viewer(args)
    print(
        f"intermash view: {viewer.url}  (listening on {viewer.server.get_host()}; Ctrl+C stops)", flush=True
    )
    if args.hand is None:
        print(viewer.builder.source.describe(), flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0
