"""``intermash data import | export | info``."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers) -> None:
    from intermash_core.cli import command_group

    g = command_group(subparsers, "data", "objects, grasp synthesis, dataset import/export")
    p = g.add_parser("import", help="import a public grasp dataset into intermash grasp files")
    p.add_argument("format", help="registered grasp format (intermash plugins lists them)")
    p.add_argument("path", type=Path, help="the dataset file or folder")
    p.add_argument(
        "--meshes", default=None, help="folder with the dataset's object meshes (recorded as the object set)"
    )
    p.add_argument("--hand", default=None, help="target hand (default: the format's default)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=_cmd_import)

    p = g.add_parser("export", help="export intermash grasp files to a public format")
    p.add_argument("format")
    p.add_argument("data", type=Path, help="a grasp file or a folder of them")
    p.add_argument(
        "--out",
        required=True,
        help="output file (dro, multidex, cmap: .pt; grab: .npz); a folder (an existing one, or a path ending "
        "in '/') gets a file named after the format inside it (e.g. exported/dro.pt). dexgraspnet writes one "
        ".npy per object into the folder --out",
    )
    p.set_defaults(func=_cmd_export)

    p = g.add_parser("info", help="summarise a folder of grasp files")
    p.add_argument("data", type=Path)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_info)


def _format(name: str, **options):
    from intermash_core import create
    from intermash_core.registry import get_registry

    comp = get_registry().get("grasp_formats", name)
    valid = {
        k: v
        for k, v in options.items()
        if v is not None and comp.config is not None and k in comp.config.__dataclass_fields__
    }
    return create("grasp_formats", name, valid or None)


def _cmd_import(args) -> int:
    from intermash_core import save_grasps
    from intermash_core.files import check_output_folder

    check_output_folder(args.out, "--out")
    fmt = _format(args.format, meshes=args.meshes, hand=args.hand)
    if getattr(fmt, "pickled", False):
        print(
            f"note: {args.format} files are pickles; they are read with a restricted unpickler (arrays and plain "
            f"containers only, no code runs)"
        )
    batches = fmt.read(args.path)
    args.out.mkdir(parents=True, exist_ok=True)
    for b in batches:
        p = save_grasps(args.out / f"{args.format}_{b.hand}.grasps.safetensors", b)
        print(f"{p}: {len(b)} grasps of hand {b.hand!r} on {len(set(b.object_ids))} objects")
    return 0


def export_path(fmt, name: str, out: str) -> Path:
    """Where ``data export`` writes: a folder-format's folder, or the file ``out`` (inside a folder ``out``: a
    file named after the format). Checked before any work (a folder cannot be written as a file)."""
    import os

    from intermash_core.files import check_output_file, check_output_folder

    suffix = getattr(fmt, "suffix", None)
    if suffix is None:  # the format writes a folder of files
        return check_output_folder(Path(out), "--out")
    p = Path(out)
    if out.endswith(("/", os.sep)) or p.is_dir():
        p = p / f"{name}{suffix}"
    return check_output_file(p, "--out", f"{suffix} file")


def _cmd_export(args) -> int:
    from intermash_core import load_grasps
    from intermash_core.grasp_file import grasp_files

    fmt = _format(args.format)
    out_path = export_path(fmt, args.format, args.out)
    batches = [load_grasps(f) for f in grasp_files(args.data)]
    out = fmt.write(batches, out_path)
    print(f"wrote {sum(len(b) for b in batches)} grasps to {out}")
    return 0


def data_info(path: Path) -> dict:
    """Counts per file, hand and object of a grasp file or folder."""
    import numpy as np

    from intermash_core import load_grasps
    from intermash_core.grasp_file import grasp_files

    rows = []
    for f in grasp_files(path):
        b = load_grasps(f)
        objs = {}
        for o in b.object_ids:
            objs[o] = objs.get(o, 0) + 1
        rows.append(
            {
                "file": str(f),
                "hand": b.hand,
                "grasps": len(b),
                "objects": len(objs),
                "per_object": objs,
                "scales": sorted({float(s) for s in np.round(b.object_scales, 6)}),
                "extras": sorted(b.extras),
                "meta": b.meta,
            }
        )
    return {"files": rows, "grasps": sum(r["grasps"] for r in rows)}


def _cmd_info(args) -> int:
    from intermash_core.dataset import is_dataset, open_dataset

    if is_dataset(args.data):
        info = open_dataset(args.data).info()
        if args.json:
            print(json.dumps(info, indent=2, default=str))
            return 0
        cv = info["code_version"] or {}
        print(
            f"{info['name']} (version {info['version']}, created {info['created']}, intermash "
            f"{cv.get('intermash')} commit {str(cv.get('commit'))[:12]}{' +changes' if cv.get('dirty') else ''})"
        )
        print(f"  objects: {info['objects']}  filter protocol: {info['protocol']}")
        print(f"  {info['files']} files, {info['bytes'] / 1e6:.2f} MB, checksums verified")
        for h, e in info["hands"].items():
            counts = list(e["per_object"].values()) or [0]
            div = e.get("diversity")
            print(
                f"  {h}: {e['accepted']} accepted grasps of {e['candidates']} candidates "
                f"({e['success_before']:.1%} accepted), {e['objects_with_grasps']} of {e['objects']} objects, "
                f"{min(counts)}-{max(counts)} per object, diversity "
                f"{'-' if div is None else f'{div:.3f}'} rad, recipe {e['config']}"
            )
        return 0
    info = data_info(args.data)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return 0
    for r in info["files"]:
        print(
            f"{r['file']}: {r['grasps']} grasps, hand {r['hand']}, {r['objects']} objects, scales {r['scales'][:6]}"
        )
        src = r["meta"].get("source_format")
        if src:
            print(f"  imported from {src} ({r['meta'].get('source_file', '')})")
    print(f"total: {info['grasps']} grasps")
    return 0
