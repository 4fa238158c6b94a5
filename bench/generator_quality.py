"""Generator quality on the built-in test objects (never seen in training), against the baselines.

    python bench/generator_quality.py --ckpt runs/train/cpu/model.ckpt [--hands allegro,barrett,shadow]
        [--samples 16] [--out runs/generator_quality] [--rows trained,guided,untrained,random,synth]
        [--label NAME]   # an ablation's checkpoint: its rows are named NAME (and NAME guided)
        [--ddim-steps N] # sample with N DDIM steps instead of the checkpoint's (name the rows with --label)
        [--refine-iterations 200]  # for the rows trained+refine and random+refine
        [--sampling cfg_scale=2]   # a sampling setting of the generator rows over the checkpoint's (repeatable)
        [--ik penetration=30]      # a patch-IK option for the generator rows (repeatable; names the rows
                                   # "... + IK penetration=30": the IK's object-aware phase)
        [--tokens runs/tok/intermash]  # encode folders <DIR>/<hand> of the dataset, for the encoded and
                                       # retrieval rows

For each hand, ``--samples`` grasps per test object of the ``primitives`` set (11 objects), all simulated under
``dro`` (the figures of docs/evaluation.md: success rate, Suc.6, Suc.1, penetration, joint diversity):

* ``trained``: the checkpoint, DDIM (its sampling config), patch IK;
* ``guided``: the same with physics-guided sampling;
* ``untrained``: the same architecture and config with freshly initialised weights (seed 0);
* ``random``: random valid hand poses near the object (the synthesizer's initialisation: palm towards the object
  from a random direction 1-4 cm off its hull, joints at the recipe's initial pose plus noise, within limits;
  no optimisation);
* ``trained+refine``, ``random+refine``: the ``trained`` / ``random`` grasps optimised further by
  ``intermash data refine`` (the synthesis energy with the hand's recipe, ``--refine-iterations`` steps from the
  grasps' own poses); the pair tells how much of a refined result the generator's starting poses contribute;
* ``encoded`` (the ceiling): dataset grasps of 11 train objects (one per kind, ``--samples`` grasps each where
  there are that many), encoded (``--tokens``), solved by the patch IK with the sampling defaults (the same
  options as the generator rows) and simulated: what the representation and the IK keep of real grasps, so what
  a perfect generator could reach;
* ``retrieval`` (a memoriser): for each test object, the encoded grasps of the train object whose condition
  tokens are nearest, with their object channels replaced by the test object's, solved by the same IK on the
  test object: what a generator that returns the grasps of the closest training object would reach;
* ``bank`` (the memoriser of retrieval-seeded sampling): the checkpoint's retrieval bank draws, i.e. exactly the
  training grasps that ``sampling.init=retrieval`` starts from (``init_neighbours`` nearest training objects, the
  same seeds), not denoised, with the test object's condition channels, solved by the same IK: what the
  denoising adds over them;
* ``synth``: the optimisation synthesizer (``intermash data synth``, the hand's recipe in
  ``data/recipes/intermash-synth-v1``) with its iterations cut so that it spends the trained generator's seconds
  per grasp (measured in this run): a 20-iteration calibration run at the row's own batch gives the seconds per
  iteration (calibrating at 2 per object, as before 2026-12-20, left the row about half the generator's time).

Every row is written to ``OUT/<hand>/<row>.json`` when done (a rerun skips finished rows), the table to
``OUT/table.md`` and ``OUT/table.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from common import print_table, write_json

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = [
    "hand",
    "row",
    "n",
    "success_rate",
    "suc6",
    "suc1",
    "penetration_mm_mean",
    "diversity",
    "s_per_grasp",
]


def _evaluate(hand_name, grasps, objects, out_dir, workers):
    from intermash_core import create

    hand = create("hands", hand_name, {"dtype": "float64"})
    with create("evaluators", "sapien", {"protocol": "dro", "workers": workers, "seed": 0}) as ev:
        return ev.evaluate(hand, grasps, objects, out_dir=out_dir).summary


def _generator_row(gen, hand, objects, ids, n, seed, guidance, out_dir, workers, steps=0, ik=None, over=None):
    from intermash_core import save_grasps
    from intermash_dit.pipeline import sample_grasps

    over = {
        **dict(over or {}),
        **({"guidance": True} if guidance else {}),
        **({"steps": steps} if steps else {}),
    }
    sampling = gen.sampling.replace(over)
    res = sample_grasps(gen, hand, objects, ids, n, seed=seed, sampling=sampling, ik_config=ik)
    save_grasps(out_dir / "grasps.grasps.safetensors", res.grasps)
    s = _evaluate(hand, res.grasps, objects, out_dir / "eval", workers)
    return s, res.seconds["per_grasp"]


def _tokens_row(hand, tokens, ids, objects, out_dir, workers, ik):
    """Raw (N, n, D) tokens for ``ids`` solved by the patch IK with the sampling defaults and simulated."""
    import numpy as np

    from intermash_core import create, save_grasps
    from intermash_dit.pipeline import DEFAULT_IK

    rep = create("representations", "intermash")
    h = create("hands", hand, {"dtype": "float32"})
    opts = {**DEFAULT_IK, **dict(ik or {})}
    t = time.perf_counter()
    grasps = create("ik_solvers", "patch", opts).solve(
        h, rep, tokens.double(), ids, np.ones(len(ids)), {"source": "generator_quality", "ik": opts},
        objects=objects,
    )  # fmt: skip
    secs = (time.perf_counter() - t) / len(ids)
    save_grasps(out_dir / "grasps.grasps.safetensors", grasps)
    return _evaluate(hand, grasps, objects, out_dir / "eval", workers), secs


def _dataset_tokens(folder):
    from intermash_core.token_data import open_token_folder

    shards = open_token_folder(folder).shards()
    return torch.cat([s.tokens for s in shards]), [o for s in shards for o in s.object_ids]


def _encoded_row(hand, folder, objects, n, out_dir, workers, ik):
    """The ceiling: ``n`` encoded dataset grasps on each of 11 train objects (one per kind)."""
    tokens, oids = _dataset_tokens(folder)
    train = [o for o in objects.ids("train") if o in set(oids)]
    kinds: dict[str, str] = {}
    for o in train:  # the first train object of each kind (ids are KIND_NN)
        kinds.setdefault(o.rsplit("_", 1)[0], o)
    pick = []
    for o in kinds.values():
        pick += [i for i, x in enumerate(oids) if x == o][:n]
    return _tokens_row(hand, tokens[pick], [oids[i] for i in pick], objects, out_dir, workers, ik)


def _retrieval_row(hand, folder, objects, test_ids, n, out_dir, workers, ik):
    """A memoriser: the nearest train object's encoded grasps (by condition tokens), on each test object."""
    from intermash_core import create

    rep = create("representations", "intermash")
    cond = rep.layout.indices("condition")
    tokens, oids = _dataset_tokens(folder)
    train = sorted(set(oids) & set(objects.ids("train")))
    ct = {o: rep.condition_tokens(objects[o], 1.0).float() for o in train + list(test_ids)}
    out_tok, out_ids, nearest = [], [], {}
    for o in test_ids:
        near = min(train, key=lambda x: float((ct[x] - ct[o]).pow(2).mean()))
        nearest[o] = near
        sel = [i for i, x in enumerate(oids) if x == near]
        sel = [sel[k % len(sel)] for k in range(n)]
        tok = tokens[sel].clone()
        tok[..., cond] = ct[o].to(tok)
        out_tok.append(tok)
        out_ids += [o] * n
    print(json.dumps({"hand": hand, "retrieval_nearest": nearest}), flush=True)
    return _tokens_row(hand, torch.cat(out_tok), out_ids, objects, out_dir, workers, ik)


def _bank_row(gen, hand, objects, test_ids, n, seed, sampling_over, out_dir, workers, ik):
    """The memoriser of retrieval-seeded sampling: the very grasps ``sampling.init=retrieval`` starts from (the
    checkpoint's bank, the same per-object generators), not denoised, on the test objects' condition channels,
    solved by the same IK: ``intermash sample --sampling init=bank``."""
    over = {**dict(sampling_over or {}), "init": "bank"}
    return _generator_row(gen, hand, objects, test_ids, n, seed, False, out_dir, workers, 0, ik, over)


def _recipe_synthesis(hand) -> dict:
    import yaml

    recipe = yaml.safe_load((ROOT / "data" / "recipes" / "intermash-synth-v1" / f"{hand}.yaml").read_text())
    return dict(recipe.get("synthesis", {}))


def _refine_row(hand, grasps, objects, iterations, out_dir, workers, seed):
    """``grasps`` refined with the hand's recipe energy for ``iterations`` steps, then simulated."""
    from intermash_core import save_grasps
    from intermash_synth.refine import RefineConfig, refine_grasps
    from intermash_synth.synthesis import SynthesisConfig

    syn = {k: v for k, v in _recipe_synthesis(hand).items() if k != "iterations"}
    cfg = RefineConfig(iterations=iterations, seed=seed, threads=1, synthesis=SynthesisConfig(**syn))
    t = time.perf_counter()
    ref = refine_grasps(grasps, objects, cfg)
    secs = (time.perf_counter() - t) / len(ref)
    save_grasps(out_dir / "grasps.grasps.safetensors", ref)
    return _evaluate(hand, ref, objects, out_dir / "eval", workers), secs


def _raw_grasps(out_dir):
    from intermash_core import load_grasps
    from intermash_core.types import GraspBatch

    return GraspBatch.concatenate(
        [load_grasps(f) for f in sorted((out_dir / "raw").glob("chunk_*.grasps.safetensors"))]
    )


def _synth_row(hand, n, iterations, out_dir, workers, seed):
    """The synthesizer on the test split (``iterations=0``: its random initial poses), all candidates evaluated."""
    from intermash_core import load_grasps
    from intermash_core.types import GraspBatch, GraspResult
    from intermash_sapien.metrics import summarize
    from intermash_sapien.spec import load_spec, spec_hash
    from intermash_synth.job import SynthJobConfig, run_synthesis
    from intermash_synth.synthesis import SynthesisConfig

    syn = {**_recipe_synthesis(hand), "iterations": int(iterations)}
    cfg = SynthJobConfig(
        hand=hand, split="test", per_object=n, seed=seed, workers=workers, threads=1, recheck=False,
        batch_objects=11, synthesis=SynthesisConfig(**syn),
    )  # fmt: skip
    t = time.perf_counter()
    run_synthesis(cfg, out_dir)
    wall = time.perf_counter() - t
    raws, results = [], []
    for f in sorted((out_dir / "raw").glob("chunk_*.grasps.safetensors")):
        g = load_grasps(f)
        rows = [
            json.loads(x)
            for x in (out_dir / "eval" / f.name.split(".")[0] / "results.jsonl").read_text().split("\n")
            if x
        ]
        rows = sorted({r["index"]: r for r in rows}.values(), key=lambda r: r["index"])
        off = sum(len(r) for r in raws)
        for r in rows:
            r["index"] += off
        raws.append(g)
        results += [GraspResult.from_json(r) for r in rows]
    grasps = GraspBatch.concatenate(raws)
    s = summarize(results, grasps, "dro", spec_hash(load_spec("dro")))
    synth_s = (
        float(np.sum(grasps.extras["synthesis_seconds"])) if "synthesis_seconds" in grasps.extras else wall
    )
    return s, synth_s / len(grasps)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--hands", default="allegro,barrett,shadow")
    ap.add_argument("--samples", type=int, default=16, help="grasps per test object and hand")
    ap.add_argument("--rows", default="trained,guided,untrained,random,synth")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "generator_quality")
    ap.add_argument("--workers", type=int, default=2, help="simulation workers")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the rows here")
    ap.add_argument(
        "--label",
        default="",
        help="name the checkpoint's rows LABEL and LABEL+guided (an ablation's checkpoint: --label 'nea off')",
    )
    ap.add_argument("--ddim-steps", type=int, default=0, help="sampling steps (default: the checkpoint's)")
    ap.add_argument("--refine-iterations", type=int, default=200, help="steps of the +refine rows")
    ap.add_argument(
        "--tokens",
        type=Path,
        default=ROOT / "runs" / "tok" / "intermash",
        help="folder of `intermash encode` folders <hand>/ of the dataset (encoded and retrieval rows)",
    )
    ap.add_argument(
        "--ik",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a patch-IK option of the trained, guided and untrained rows (repeatable), e.g. penetration=30",
    )
    ap.add_argument(
        "--sampling", action="append", default=[], metavar="KEY=VALUE",
        help="a sampling setting (SamplingConfig field) of the trained and guided rows over the checkpoint's",
    )  # fmt: skip
    args = ap.parse_args(argv)
    from intermash_core.cli import key_values

    sampling_over = key_values(args.sampling, "--sampling")
    ik = key_values(args.ik, "--ik")
    ik_suffix = (" + IK " + " ".join(args.ik)) if ik else ""

    from intermash_core import create
    from intermash_dit.generator import DiTGenerator

    torch.set_num_threads(1)
    objects = create("object_sets", "primitives")
    ids = objects.ids("test")
    gen = DiTGenerator.from_checkpoint(args.ckpt)
    table = []
    for hand in args.hands.split(","):
        per_grasp = None
        for row in args.rows.split(","):
            d = args.out / hand / row
            done = args.out / hand / f"{row}.json"
            if done.is_file():
                r = json.loads(done.read_text())
            else:
                d.mkdir(parents=True, exist_ok=True)
                if row in ("trained", "guided"):
                    s, spg = _generator_row(
                        gen,
                        hand,
                        objects,
                        ids,
                        args.samples,
                        args.seed,
                        row == "guided",
                        d,
                        args.workers,
                        args.ddim_steps,
                        ik or None,
                        sampling_over,
                    )
                elif row == "untrained":
                    fresh = DiTGenerator(
                        gen.layout, gen.stats, gen.config, gen.hands, gen.templates, gen.representation_name,
                        gen.representation_config,
                    )  # fmt: skip
                    s, spg = _generator_row(
                        fresh,
                        hand,
                        objects,
                        ids,
                        args.samples,
                        args.seed,
                        False,
                        d,
                        args.workers,
                        args.ddim_steps,
                        ik or None,
                    )
                elif row == "random":
                    s, spg = _synth_row(hand, args.samples, 0, d, args.workers, args.seed)
                elif row == "encoded":
                    s, spg = _encoded_row(
                        hand, args.tokens / hand, objects, args.samples, d, args.workers, ik
                    )
                elif row == "retrieval":
                    s, spg = _retrieval_row(
                        hand, args.tokens / hand, objects, ids, args.samples, d, args.workers, ik
                    )
                elif row == "bank":
                    s, spg = _bank_row(
                        gen, hand, objects, ids, args.samples, args.seed, sampling_over, d, args.workers, ik
                    )
                elif row in ("trained+refine", "random+refine"):
                    from intermash_core import load_grasps

                    base = row.split("+")[0]
                    src = args.out / hand / base
                    if not (args.out / hand / f"{base}.json").is_file():
                        raise SystemExit(f"the {row} row needs the {base} row first (its grasps)")
                    g = (
                        load_grasps(src / "grasps.grasps.safetensors")
                        if base == "trained"
                        else _raw_grasps(src)
                    )
                    s, spg = _refine_row(hand, g, objects, args.refine_iterations, d, args.workers, args.seed)
                    spg += json.loads((args.out / hand / f"{base}.json").read_text())["s_per_grasp"]
                    row = f"{row} ({args.refine_iterations} it.)"
                elif row == "synth":
                    if per_grasp is None:
                        trained = args.out / hand / "trained.json"
                        if not trained.is_file():
                            raise SystemExit(
                                "the synth row needs the trained row first (its seconds per grasp)"
                            )
                        per_grasp = json.loads(trained.read_text())["s_per_grasp"]
                    # calibrate: seconds per candidate-iteration of this hand, from a 20-iteration run at the
                    # row's own batch (a smaller batch costs more per grasp, and gave the row half the budget)
                    cal = args.out / hand / "synth_calibration"
                    _, s20 = _synth_row(hand, args.samples, 20, cal, args.workers, args.seed + 1)
                    iters = max(1, int(round(20 * per_grasp / s20)))
                    s, spg = _synth_row(hand, args.samples, iters, d, args.workers, args.seed)
                    row = f"synth ({iters} it.)"
                else:
                    raise SystemExit(f"unknown row {row!r}")
                if args.label and row in ("trained", "guided"):
                    row = args.label + (" guided" if row == "guided" else "")
                if row in ("trained", "guided", "untrained", "encoded", "retrieval", "bank") or (
                    args.label and row.startswith(args.label)
                ):
                    row += ik_suffix
                r = {"hand": hand, "row": row, "n": s.n, "success_rate": s.success_rate, "suc6": s.suc6,
                     "suc1": s.suc1, "penetration_mm_mean": s.penetration_mm_mean, "diversity": s.diversity,
                     "s_per_grasp": spg}  # fmt: skip
                from intermash_core.files import atomic_write_json

                atomic_write_json(done, r)
            if r["row"] == (args.label or "trained") + ik_suffix:
                per_grasp = r["s_per_grasp"]
            table.append(r)
            print(json.dumps(r), flush=True)
    print_table(table, COLUMNS, f"generator quality ({args.ckpt}, {args.samples} per test object, dro)")
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in table:
        lines.append(
            "| " + " | ".join(f"{r[c]:.3f}" if isinstance(r[c], float) else str(r[c]) for c in COLUMNS) + " |"
        )
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    write_json(str(args.out / "table.json"), table, checkpoint=str(args.ckpt), samples=args.samples)
    write_json(args.json, table, checkpoint=str(args.ckpt), samples=args.samples)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
