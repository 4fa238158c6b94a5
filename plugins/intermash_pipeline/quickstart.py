"""``intermash quickstart``: the framework generating grasps, from the shipped dataset and checkpoint, on a CPU.

Stages (each composed from public commands; finished stages are skipped on a rerun, ``report.json`` is
written after each):

1. ``tokens``: a few hundred of each hand's grasps from the shipped dataset (``data/intermash-synth-v1``),
   encoded as InterMASH tokens (``intermash encode``).
2. ``finetune``: the shipped checkpoint (``data/checkpoints/intermash-dit-cpu/model.ckpt``) fine-tuned briefly
   on those tokens (``intermash train cpu init_from=...``).
3. ``sample``: per hand, grasps sampled on the held-out test objects, solved by IK and simulated under ``dro``
   (``intermash sample --eval dro``).
4. ``pictures``: the best and the failed samples of each hand, rendered offscreen from three views (PNG).
5. ``report``: ``report.md`` and ``report.html``: the metrics table, each stage's time, the pictures.
"""

from __future__ import annotations

import dataclasses
import html
import json
import time
from pathlib import Path

import numpy as np

from intermash_core.cli import run_command
from intermash_core.files import atomic_write_json, atomic_write_text

__all__ = ["QuickstartConfig", "run_quickstart", "default_checkpoint"]


def default_checkpoint() -> Path:
    """The shipped checkpoint: the location ``checkpoint`` (``INTERMASH_CHECKPOINT``, default
    ``<project>/data/checkpoints/intermash-dit-cpu/model.ckpt``; :mod:`intermash_core.locations`)."""
    from intermash_core.locations import location

    return location("checkpoint")


@dataclasses.dataclass
class QuickstartConfig:
    """The quickstart run (``intermash quickstart key=value ...``)."""

    out: str = "runs/quickstart"
    hands: list[str] = dataclasses.field(default_factory=lambda: ["allegro", "barrett"])
    checkpoint: str = ""  # default: the shipped checkpoint
    grasps_per_hand: int = 256  # tokens for fine-tuning, spread over the train objects
    finetune_steps: int = 150
    samples: int = 16  # grasps per test object and hand
    test_objects: int = 0  # 0: every object of the test split (11 built-in objects)
    sample_steps: int = 25
    workers: int = 2
    seed: int = 0


def _subset(dataset, hand: str, n: int, path: Path) -> Path:
    from intermash_core import save_grasps

    if path.is_file():
        return path
    g = dataset.load(hand)
    if n and n < len(g):
        idx = (
            np.linspace(0, len(g) - 1, n).round().astype(int)
        )  # spread over objects (the file is object-major)
        g = g.select(np.unique(idx))
    save_grasps(path, g)
    return path


def _stage_tokens(cfg: QuickstartConfig, out: Path) -> dict:
    from intermash_core.dataset import default_dataset, open_dataset

    ds = open_dataset(default_dataset())
    res = {}
    for h in cfg.hands:
        folder = out / "tokens" / h
        if not (folder / "index.json").is_file():
            data = _subset(ds, h, cfg.grasps_per_hand, out / "data" / f"{h}.grasps.safetensors")
            run_command(["encode", "--data", str(data), "--out", str(folder)])
        res[h] = json.loads((folder / "index.json").read_text())["tokens"]
    return {"tokens": res, "dataset": str(ds.root)}


def _stage_finetune(cfg: QuickstartConfig, out: Path) -> dict:
    ck = Path(cfg.checkpoint) if cfg.checkpoint else default_checkpoint()
    run = out / "finetune"
    folders = ",".join(str(out / "tokens" / h) for h in cfg.hands)
    run_command(
        [
            "train", "cpu", f"data=[{folders}]", f"out={run}", f"init_from={ck}",
            f"max_steps={cfg.finetune_steps}", "warmup_steps=10", "lr=3e-4", "muon_lr=0.005",
            f"checkpoint_every={cfg.finetune_steps}", f"val_every={cfg.finetune_steps}", "progress=false",
            f"seed={cfg.seed}",
        ]
    )  # fmt: skip
    return {"from": str(ck), "checkpoint": str(run / "model.ckpt"), "steps": cfg.finetune_steps}


def _stage_sample(cfg: QuickstartConfig, out: Path) -> dict:
    res = {}
    for h in cfg.hands:
        argv = [
            "sample", "--ckpt", str(out / "finetune" / "model.ckpt"), "--hand", h, "--num", str(cfg.samples),
            "--out", str(out / "samples" / f"{h}.grasps.safetensors"), "--eval", "dro", "--workers",
            str(cfg.workers), "--steps", str(cfg.sample_steps), "--seed", str(cfg.seed),
        ]  # fmt: skip
        if cfg.test_objects:
            argv += ["--max-objects", str(cfg.test_objects)]
        printed = run_command(argv)
        res[h] = json.loads(printed[printed.index("{") :])
    return res


def _stage_pictures(cfg: QuickstartConfig, out: Path) -> dict:
    from intermash_core import create, load_grasps
    from intermash_core.files import read_jsonl
    from intermash_core.interfaces import resolve_object_set

    from .render import render_evaluated

    pics = {}
    for h in cfg.hands:
        g = load_grasps(out / "samples" / f"{h}.grasps.safetensors")
        rows = {r["index"]: r for r in read_jsonl(out / "samples" / f"{h}.eval_dro" / "results.jsonl")}
        hand = create("hands", h, {"dtype": "float64"})
        objects = resolve_object_set(None, g.meta)
        ok = [i for i in range(len(g)) if rows.get(i, {}).get("success")]
        bad = [i for i in range(len(g)) if not rows.get(i, {}).get("success")]
        # the best: successes with the least displacement; the failed: the first few failures
        ok.sort(key=lambda i: sum(rows[i]["displacement_m"]) if rows[i]["displacement_m"] else 1e9)
        for kind, idx in (("best", ok[:3]), ("failed", bad[:3])):
            if not idx:
                continue
            path = out / "pictures" / f"{h}_{kind}.png"
            render_evaluated(hand, g, rows, idx, objects, path)
            pics[f"{h}_{kind}"] = str(path.relative_to(out))
    return pics


def _report(cfg: QuickstartConfig, out: Path, report: dict) -> None:
    st = report["stages"]
    lines = [
        "# intermash quickstart",
        "",
        "Sampled grasps on the held-out test objects, simulated under `dro`:",
        "",
    ]
    cols = ["hand", "grasps", "success", "Suc.6", "Suc.1", "penetration (mm)", "diversity", "s / grasp"]
    lines += ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    rows_html = []
    for h, r in st.get("sample", {}).get("result", {}).items():
        e = r["eval"]
        vals = [
            h, str(r["grasps"]), f"{e['success_rate']:.1%}", f"{e['suc6']:.1%}", f"{e['suc1']:.1%}",
            f"{e['penetration_mm_mean']:.2f}", f"{e['diversity']:.3f}", f"{r['seconds']['per_grasp']:.3f}",
        ]  # fmt: skip
        lines.append("| " + " | ".join(vals) + " |")
        rows_html.append("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in vals) + "</tr>")
    lines += ["", "Stage times:", ""]
    for name, s in st.items():
        lines.append(f"- {name}: {s['seconds']:.1f} s")
    pics = st.get("pictures", {}).get("result", {})
    lines += ["", "Pictures (three views each):", ""]
    for k, p in pics.items():
        lines += [f"**{k.replace('_', ' ')}**", "", f"![{k}]({p})", ""]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    import base64

    imgs = "".join(
        f"<h3>{html.escape(k.replace('_', ' '))}</h3><img src='data:image/png;base64,"
        f"{base64.b64encode((out / p).read_bytes()).decode()}'/>"
        for k, p in pics.items()
    )
    times = "".join(f"<li>{html.escape(n)}: {s['seconds']:.1f} s</li>" for n, s in st.items())
    page = (
        "<!doctype html><meta charset='utf-8'><title>intermash quickstart</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}td,th{padding:4px 10px;"
        "border-bottom:1px solid #ddd}img{max-width:100%}</style><h1>intermash quickstart</h1>"
        "<p>Sampled grasps on the held-out test objects, simulated under <code>dro</code>.</p><table><tr>"
        + "".join(f"<th>{html.escape(c)}</th>" for c in cols)
        + "</tr>"
        + "".join(rows_html)
        + f"</table><h2>Stage times</h2><ul>{times}</ul><h2>Pictures</h2>{imgs}"
    )
    atomic_write_text(out / "report.html", page)


def run_quickstart(cfg: QuickstartConfig, progress=None) -> dict:
    """Run every stage; returns the report (also ``out/report.json``, ``report.md``, ``report.html``).

    ``progress(message)`` hears a line per stage (``intermash quickstart`` prints them); default: silent.
    """
    from intermash_core.config import save_resolved

    if progress is None:  # library code does not print; the CLI passes a callback that does
        progress = lambda message: None  # noqa: E731

    from intermash_core.files import check_output_folder

    out = check_output_folder(Path(cfg.out), "out")  # a file or an unwritable place: before any stage
    out.mkdir(parents=True, exist_ok=True)
    save_resolved(cfg, out)
    path = out / "report.json"
    report = json.loads(path.read_text()) if path.is_file() else {"stages": {}}
    stages = [
        ("tokens", _stage_tokens),
        ("finetune", _stage_finetune),
        ("sample", _stage_sample),
        ("pictures", _stage_pictures),
    ]
    for name, fn in stages:
        if name in report["stages"]:
            progress(f"[{name}] done earlier (resuming)")
            continue
        progress(f"[{name}] running")
        t = time.perf_counter()
        report["stages"][name] = {"result": fn(cfg, out), "seconds": round(time.perf_counter() - t, 2)}
        atomic_write_json(path, report)
    _report(cfg, out, report)
    return report
