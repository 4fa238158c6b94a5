"""``intermash hand add | check | show | list``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from intermash_core.errors import HandAssetError, UnknownComponentError, UsageError
from intermash_core.interfaces.embodiment import KEYPOINT_NAMES
from intermash_core.registry import get_registry, reset_registry

from .manifest import COLLIDES, MANIFEST_NAME, SURFACES, HandManifest, load_manifest, save_manifest
from .registry import add_hand_dir, scan, user_hands_dir

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import command_group

    g = command_group(subparsers, "hand", "add, check and inspect hands")
    p = g.add_parser("add", help="add a URDF/MJCF hand: derive its manifest and register it")
    p.add_argument("path", type=Path, help="URDF (.urdf) or MJCF (.xml) file")
    p.add_argument("--name", required=True, help="name to register the hand under")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder to write NAME/hand.yaml into (default: user hands folder)",
    )
    p.add_argument(
        "--mirror",
        choices=["x", "y", "z"],
        default=None,
        help="register the mirror image (left/right variant)",
    )
    p.add_argument("--base-link", default=None, help="link whose pose grasps describe (default: derived)")
    p.add_argument("--mjcf-root-body", default=None, help="MJCF body to use as the hand root")
    p.add_argument("--force", action="store_true", help="overwrite an existing manifest of that name")
    p.add_argument(
        "--surface",
        choices=SURFACES,
        default=None,
        help="the geometry that is the hand's surface (representation, contacts, penetration); default: "
        "visual (a note gives the gap where the collision elements lie > 2 mm from the visual meshes)",
    )
    p.add_argument(
        "--collides",
        choices=COLLIDES,
        default=None,
        help="the geometry the simulator collides with; default: collision (the description's collision "
        "elements); visual: its visual meshes (convex hulls), for collision elements that are a simplified "
        "stand-in for the surface",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_add)

    p = g.add_parser(
        "check", help="validate a hand (registered name, manifest, URDF or MJCF) and print a report"
    )
    p.add_argument("target", help="hand name or path")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_check)

    p = g.add_parser("show", help="print a hand's DoF, joints, limits, fingertips, keypoints and files")
    p.add_argument("name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_show)

    p = g.add_parser("list", help="list registered hands")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_list)


def add_hand(
    path: Path,
    name: str,
    out: Path | None = None,
    mirror: str | None = None,
    base_link: str | None = None,
    mjcf_root_body: str | None = None,
    force: bool = False,
    surface: str | None = None,
    collides: str | None = None,
):
    """Derive and write a manifest for ``path``; returns ``(manifest path, Embodiment)``.

    Nothing is written unless the hand loads completely; the manifest is written atomically.
    """
    # imported here, not at module level: the CLI parser is built on every command, and these need torch
    from intermash_core.files import check_output_folder

    from .checks import geometry_problems
    from .derive import derive_surface, fill_manifest
    from .description import load_description, mirror_description
    from .embodiment import Embodiment

    path = Path(path).expanduser().resolve()
    if not name or "/" in name or name.startswith("."):
        raise UsageError(f"--name {name!r} is not a valid hand name (use letters, digits, '_' or '-')")
    out = (Path(out).expanduser() if out is not None else user_hands_dir()).resolve()
    check_output_folder(out / name, "--out")  # an unwritable place fails before the description is parsed
    target = out / name
    existing = get_registry().components("hands").get(name)
    if existing is not None and not force:
        raise UsageError(
            f"a hand named {name!r} is already registered ({existing.description}); pick another --name or pass --force"
        )
    if (target / MANIFEST_NAME).exists() and not force:
        raise UsageError(f"{target / MANIFEST_NAME} exists; pass --force to overwrite it")
    desc = load_description(path, mjcf_root_body=mjcf_root_body)
    problems = geometry_problems(desc)
    from .geometry import link_meshes

    if not problems and not link_meshes(desc, "surface"):
        problems = [
            f"{path}: no link has visual or collision geometry, so the hand has no surface to collide, touch or "
            "draw; add <collision> (or <visual>) elements (meshes or primitives) to the palm and finger links"
        ]
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise HandAssetError(problems[0] + more)
    if mirror:
        desc = mirror_description(desc, mirror)
    m = HandManifest(
        name=name,
        model=str(path),
        folder=target,
        format="mjcf"
        if desc.format == "mjcf" and not mirror
        else ("mjcf" if path.suffix.lower() == ".xml" else "urdf"),
    )
    m.mirror = mirror
    m.mjcf_root_body = mjcf_root_body or (desc.root if m.format == "mjcf" else None)
    m.base_link = base_link
    m.description = f"added from {path.name}" + (f" (mirrored across {mirror})" if mirror else "")
    m.surface = surface
    m.collides = collides
    derive_surface(m, desc)
    fill_manifest(m, desc)
    m.notes = list(dict.fromkeys(m.notes + desc.notes))
    created = not target.exists()
    try:
        target.mkdir(parents=True, exist_ok=True)
        # validate by building the embodiment (from the manifest's own fields) before anything is written
        emb = Embodiment.from_manifest(m, dtype="float64")
        mp = save_manifest(m, target)
        load_manifest(mp)  # what we wrote reads back
    except BaseException:
        if created and target.exists():
            shutil.rmtree(target, ignore_errors=True)
        raise
    if out != user_hands_dir().resolve():
        add_hand_dir(out)
    reset_registry()
    return mp, emb


def _cmd_add(args) -> int:
    from intermash_core.cli import console

    mp, emb = add_hand(
        args.path,
        args.name,
        args.out,
        args.mirror,
        args.base_link,
        args.mjcf_root_body,
        args.force,
        args.surface,
        args.collides,
    )
    info = emb.info()
    if args.json:
        print(json.dumps({"manifest": str(mp), **info}, indent=2))
        return 0
    con = console()
    con.print(f"[bold]added hand {args.name!r}[/bold]: {mp}")
    con.print(f"  {info['dof']} DoF ({info['num_joints']} joints), base link {info['base_link']!r}")
    con.print("  fingers: " + ", ".join(f"{k} -> {v['tip_link']}" for k, v in info["fingers"].items()))
    con.print(
        f"  {info['contact_candidates']} contact candidates, {info['collision_proxies']} self-collision spheres"
    )
    for n in info["notes"]:
        con.print(f"  note: {n}")
    return 0


def _resolve_target(target: str):
    """A registered hand name, a manifest (or its folder), or a URDF/MJCF path."""
    comps = get_registry().components("hands")
    if target in comps:
        return "hand", target
    p = Path(target).expanduser()
    if p.is_dir() and (p / "hand.yaml").is_file():
        return "manifest", p / "hand.yaml"
    if p.is_file() and p.name == "hand.yaml":
        return "manifest", p
    if p.is_file():
        return "model", p
    raise UnknownComponentError("hand", target, list(comps))


def check_hand(target: str) -> dict:
    """Validate a hand and return the report as a dict (``ok``, ``errors``, ``warnings``, ``info``)."""
    from .checks import inspect
    from .derive import derive_manifest
    from .description import load_description
    from .embodiment import Embodiment

    kind, what = _resolve_target(target)
    manifest = None
    if kind == "hand":
        get_registry().get("hands", what)  # a registered name: fail early if it cannot be resolved
        for folder, _ in get_registry().hand_dirs():
            for name, mp, _d in scan(folder):
                if name == what:
                    manifest = mp
        model_path = load_manifest(manifest).model_path if manifest else None
    elif kind == "manifest":
        manifest = what
        model_path = load_manifest(what).model_path
    else:
        model_path = what
    from .checks import manifest_problems

    m = load_manifest(manifest) if manifest else None
    _, rep = inspect(model_path, mjcf_root_body=m.mjcf_root_body if m else None)
    if m is not None:
        rep.errors.extend(manifest_problems(m, str(manifest)))
    if rep.ok:
        try:
            if m is None:
                d = load_description(model_path)
                m = derive_manifest(d, "check", str(Path(model_path).resolve()), Path(model_path).parent)
            emb = Embodiment.from_manifest(m, dtype="float64")
            info = emb.info()
            rep.info.append(
                f"embodiment OK: {info['dof']} DoF, fingers {', '.join(info['fingers'])}, "
                f"{info['contact_candidates']} contact candidates, {info['collision_proxies']} proxies"
            )
            missing_kp = [k for k, v in zip(KEYPOINT_NAMES, emb.keypoint_mask.tolist()) if not v]
            if missing_kp:
                rep.info.append(f"keypoints absent (fewer fingers): {', '.join(missing_kp)}")
            for n in emb.manifest.notes:  # the derived manifest's notes (the file's plus derivation notes)
                rep.info.append(n)
        except HandAssetError as exc:
            rep.errors.append(str(exc))
        except Exception as exc:  # a report, not a traceback
            rep.errors.append(
                f"the hand could not be built from {manifest or model_path}: {type(exc).__name__}: {exc}"
            )
    rep_dict = rep.to_json()
    rep_dict["target"] = target
    return rep_dict


def _cmd_check(args) -> int:
    rep = check_hand(args.target)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        from intermash_core.cli import console

        con = console()
        con.print(
            f"[bold]hand check[/bold] {args.target}: {'[green]OK[/green]' if rep['ok'] else '[red]FAILED[/red]'}"
        )
        from rich.markup import escape  # messages quote values like [nan, 0, 1]: never markup

        for e in rep["errors"]:
            con.print(f"  [red]error[/red]: {escape(e)}")
        for w in rep["warnings"]:
            con.print(f"  [yellow]warning[/yellow]: {escape(w)}")
        for i in rep["info"]:
            con.print(f"  {escape(i)}")
    return 0 if rep["ok"] else 1


def _cmd_show(args) -> int:
    from intermash_core import create

    emb = create("hands", args.name, {"dtype": "float64"})
    info = emb.info()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    from rich.table import Table

    from intermash_core.cli import console

    con = console()
    con.print(f"[bold]{info['name']}[/bold]  {info['description']}")
    con.print(
        f"  files: manifest {info['files']['manifest']}; model {info['files']['model']} ({info['files']['format']})"
    )
    con.print(
        f"  DoF {info['dof']} (independent), {info['num_joints']} joints, base link {info['base_link']!r}"
    )
    t = Table(show_edge=False)
    for c in ("joint", "lower", "upper", "mimic"):
        t.add_column(c)
    for n, (lo, hi) in info["limits"].items():
        mm = info["mimic"].get(n)
        t.add_row(n, f"{lo:.4f}", f"{hi:.4f}", f"{mm['multiplier']:g} x {mm['source']}" if mm else "")
    con.print(t)
    con.print("  fingertips: " + ", ".join(f"{k}: {v['tip_link']}" for k, v in info["fingers"].items()))
    con.print("  keypoints: " + ", ".join(f"{k}@{v['link']}" for k, v in info["keypoints"].items()))
    con.print(
        f"  representation links: {len(info['representation_links'])}; contact candidates {info['contact_candidates']};"
        f" self-collision spheres {info['collision_proxies']}"
    )
    for n in info["notes"]:
        con.print(f"  note: {n}")
    return 0


def _cmd_list(args) -> int:
    comps = get_registry().components("hands")
    rows = [{"name": c.name, "plugin": c.plugin, "description": c.description} for c in comps.values()]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in sorted(rows, key=lambda r: r["name"]):
            print(f"{r['name']:24s} {r['description']}")
    return 0
