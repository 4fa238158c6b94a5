"""Generator ablation at equal training time: each arm trained for the same minutes, then sampled and simulated.

    python bench/generator_ablation.py --plan docs/experiments/generator-ablation.yaml --out runs/ablation \\
        [--arms full,eps] [--seeds 0,1] [--minutes 20] [--hands allegro,shadow] [--samples 16] [--threads 1]
    python bench/generator_ablation.py --plan ... --out runs/ablation --report   # the table of what is done

The plan (YAML) names the common training overrides and the arms::

    train: [cpu, "data=[runs/tok/intermash/allegro,...]", diffusion.prediction=v, ...]   # preset + overrides
    reference: full                      # the arm every other arm is compared with
    arms:
      full: {}                           # the reference recipe
      eps_linear: {train: [diffusion.prediction=epsilon, diffusion.beta_schedule=linear]}
      cfg_off: {from: full, sampling: {cfg_scale: 1.0}}      # a sampling-time arm: full's checkpoints
      long_cfg2: {ckpt: runs/train/v1/model_step003000.ckpt, sampling: {cfg_scale: 2.0}}  # a given checkpoint

A training arm runs ``intermash train`` with ``max_minutes`` (``--minutes``; its schedule's ``max_steps`` from the
plan) for each seed into ``OUT/<arm>/s<seed>``; a sampling arm (``from``) reuses another arm's checkpoints with
other sampling settings (equal training time by construction; its seconds per grasp differ and are reported).
Each checkpoint is sampled with ``intermash sample``'s defaults (plus the arm's ``sampling``) on the 11 test
objects, ``--samples`` per object and hand, and simulated under ``dro``. Every finished step is written to disk
(``OUT/<arm>/s<seed>/<hand>.json``), so a rerun resumes.

The report pools each arm's successes over seeds (a Wilson 95 % interval on the pooled rate), lists the per-seed
rates, and compares each arm with the reference by a two-proportion z-test on the pooled counts; an arm whose
difference is inside the test's 95 % range is "inconclusive", with the smallest difference the design could have
detected (80 % power).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import yaml
from common import print_table, write_json

from intermash_core.stats import detectable, two_proportion, wilson

ROOT = Path(__file__).resolve().parents[1]


def _train(plan, arm, seed, out: Path, minutes: float, threads: int) -> Path:
    run = out / arm / f"s{seed}"
    ck = run / "model.ckpt"
    done = run / "train.json"
    if done.is_file():
        return ck
    args = [*plan["train"], *plan["arms"][arm].get("train", [])]
    args += [f"out={run}", f"seed={seed}", f"max_minutes={minutes}", f"threads={threads}", "progress=false"]
    t = time.time()
    subprocess.run([sys.executable, "-m", "intermash_core.cli", "train", *args], check=True)
    from intermash_core.files import atomic_write_json

    atomic_write_json(done, {"args": args, "wall_s": time.time() - t})
    return ck


def _evaluate(ck: Path, hand: str, sampling: dict, n: int, seed: int, out: Path, workers: int) -> dict:
    res = out / f"{hand}.json"
    if res.is_file():
        return json.loads(res.read_text())
    from intermash_core import create
    from intermash_dit.generator import DiTGenerator
    from intermash_dit.pipeline import sample_grasps

    gen = DiTGenerator.from_checkpoint(ck)
    objects = create("object_sets", "primitives")
    ids = objects.ids("test")
    s = gen.sampling.replace(sampling or {})
    r = sample_grasps(gen, hand, objects, ids, n, seed=seed, sampling=s)
    h = create("hands", hand, {"dtype": "float64"})
    with create("evaluators", "sapien", {"protocol": "dro", "workers": workers, "seed": 0}) as ev:
        summ = ev.evaluate(h, r.grasps, objects, out_dir=out / f"{hand}_eval").summary
    row = {
        "hand": hand, "n": summ.n, "successes": int(round(summ.success_rate * summ.n)),
        "success_rate": summ.success_rate, "suc6": summ.suc6, "suc1": summ.suc1,
        "penetration_mm_mean": summ.penetration_mm_mean, "diversity": summ.diversity,
        "s_per_grasp": r.seconds["per_grasp"], "sampling": dict(sampling or {}), "train_step": gen.train_info.get("step"),
    }  # fmt: skip
    from intermash_core.files import atomic_write_json

    atomic_write_json(res, row)
    return row


def _train_minutes(out: Path, arm: str, plan, seed: int) -> str:
    """The wall minutes the arm's training took (its ``train.json``); "-" for a given checkpoint."""
    f = out / plan["arms"][arm].get("from", arm) / f"s{seed}" / "train.json"
    return f"{json.loads(f.read_text())['wall_s'] / 60:.0f}" if f.is_file() else "-"


def report(plan, out: Path, hands, seeds) -> list[dict]:
    ref = plan.get("reference")
    rows = []
    pooled = {}
    for arm in plan["arms"]:
        for hand in hands:
            per = []
            for seed in seeds:
                f = out / arm / f"s{seed}" / f"{hand}.json"
                if f.is_file():
                    per.append(json.loads(f.read_text()))
            if not per:
                continue
            k, n = sum(p["successes"] for p in per), sum(p["n"] for p in per)
            pooled[(arm, hand)] = (k, n)
            lo, hi = wilson(k, n)
            rows.append({
                "arm": arm, "hand": hand, "seeds": len(per), "n": n, "success": k / n, "ci95": f"[{lo:.3f}, {hi:.3f}]",
                "per_seed": " ".join(f"{p['success_rate']:.3f}" for p in per),
                "pen_mm": sum(p["penetration_mm_mean"] * p["n"] for p in per) / n,
                "s_per_grasp": sum(p["s_per_grasp"] for p in per) / len(per),
                "steps": " ".join(str(p.get("train_step")) for p in per),
                "train_min": " ".join(_train_minutes(out, arm, plan, seed) for seed in seeds
                                      if (out / arm / f"s{seed}" / f"{hand}.json").is_file()),
            })  # fmt: skip
    for r in rows:
        if ref and r["arm"] != ref and (ref, r["hand"]) in pooled:
            k1, n1 = pooled[(r["arm"], r["hand"])]
            k2, n2 = pooled[(ref, r["hand"])]
            diff, z = two_proportion(k1, n1, k2, n2)
            mde = detectable((k1 + k2) / (n1 + n2), n1, n2)
            r["vs_ref"] = f"{diff:+.3f} (z {z:+.1f})"
            r["verdict"] = (
                ("better" if diff > 0 else "worse")
                if abs(z) >= 1.96
                else f"inconclusive (detectable {mde:.3f})"
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--arms", default="", help="comma-separated arms to run (default: all)")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--minutes", type=float, default=20.0, help="training minutes per arm and seed")
    ap.add_argument("--hands", default="allegro,shadow")
    ap.add_argument("--samples", type=int, default=16, help="grasps per test object and hand")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1, help="simulation workers")
    ap.add_argument("--report", action="store_true", help="only print the table of what is done")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    plan = yaml.safe_load(args.plan.read_text())
    seeds = [int(s) for s in args.seeds.split(",")]
    hands = args.hands.split(",")
    if not args.report:
        import torch

        torch.set_num_threads(args.threads)
        for arm in args.arms.split(",") if args.arms else list(plan["arms"]):
            spec = plan["arms"][arm]
            for seed in seeds:
                if spec.get("ckpt"):
                    ck = ROOT / spec["ckpt"] if not Path(spec["ckpt"]).is_absolute() else Path(spec["ckpt"])
                else:
                    ck = _train(plan, spec.get("from", arm), seed, args.out, args.minutes, args.threads)
                d = args.out / arm / f"s{seed}"
                d.mkdir(parents=True, exist_ok=True)
                for hand in hands:
                    row = _evaluate(ck, hand, spec.get("sampling"), args.samples, seed, d, args.workers)
                    print(json.dumps({"arm": arm, "seed": seed, **row}), flush=True)
    rows = report(plan, args.out, hands, seeds)
    cols = [
        "arm",
        "hand",
        "seeds",
        "n",
        "success",
        "ci95",
        "per_seed",
        "vs_ref",
        "verdict",
        "pen_mm",
        "s_per_grasp",
        "steps",
        "train_min",
    ]
    print_table(
        rows,
        cols,
        f"generator ablation (at most {args.minutes} min per arm and seed: steps and minutes per row; dro, "
        f"{args.samples} per object)",
    )
    write_json(args.json, rows, plan=str(args.plan), minutes=args.minutes, samples=args.samples)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
