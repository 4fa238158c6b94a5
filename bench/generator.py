#!/usr/bin/env python
"""Generator speed: samples per second (the checkpoint's sampling defaults, and DDPM / DDIM with and without
physics guidance and classifier-free guidance), end-to-end seconds per grasp (sample + IK), peak memory.

    python bench/generator.py [--ckpt CKPT] [--batch 64] [--hand allegro] [--json PATH]

``--ckpt`` defaults to the shipped checkpoint (data/checkpoints/intermash-dit-cpu/model.ckpt). Conditions are the
built-in test objects; one object's condition is repeated to fill the batch. Samples per second is the batch
size divided by the wall time of one ``Generator.sample`` call (condition encoding included; the median of
``--repeats`` calls); end-to-end adds the ``patch`` IK of the batch (median of as many calls) with the sampling
pipeline's IK options (``intermash_dit.pipeline.DEFAULT_IK``: the object-aware phase on; one more DDIM row with the
plain fit, ``ik`` = ``plain``). Peak memory is the process's resident-set growth during the call (CPU) or
``torch.cuda.max_memory_allocated`` (GPU).

The first row, ``defaults``, is what ``intermash sample`` runs: the checkpoint's stored sampling settings (its
sampler, steps, classifier-free guidance weight, physics guidance if on, and the retrieval start if
``sampling.init`` is ``retrieval``: the bank draw is timed with the sampling, and only the steps at or below
``init_t`` run) and ``DEFAULT_IK``. The other rows start from noise (``init``: ``noise``).

JSON layout: ``{"rows": [{"row", "init", "sampler", "guidance", "cfg_scale", "ik", "batch", "steps", "samples_per_s",
"end_to_end_seconds_per_grasp", "peak_memory_mb"}], "machine": {...}}``.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from pathlib import Path

from common import machine, print_table, write_json

COLUMNS = [
    "row",
    "init",
    "sampler",
    "guidance",
    "cfg_scale",
    "ik",
    "batch",
    "steps",
    "samples_per_s",
    "end_to_end_seconds_per_grasp",
    "peak_memory_mb",
]


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    import numpy as np
    import torch

    from intermash_core import create
    from intermash_core.geometry.sdf_grid import SdfBank
    from intermash_core.interfaces import resolve_object_set
    from intermash_dit.generator import DiTGenerator, centres
    from intermash_dit.physics import PhysicsLoss
    from intermash_dit.pipeline import DEFAULT_IK, guidance_physics, hand_template
    from intermash_pipeline.quickstart import default_checkpoint

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path, default=default_checkpoint())
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--ddim-steps", type=int, default=0, help="default: the checkpoint's")
    ap.add_argument("--ddpm-steps", type=int, default=1000)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls per row (median reported)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    gen = DiTGenerator.from_checkpoint(args.ckpt).to(args.device)
    rep = gen.representation
    objects = resolve_object_set("primitives")
    oid = objects.ids("test")[0]
    cond = rep.condition_tokens(objects[oid]).float()[None]  # (1, n, Dc)
    hand = create("hands", args.hand, {"dtype": "float32", "device": args.device})
    tpl, _ = hand_template(gen, create("hands", args.hand, {"dtype": "float64"}))
    gcfg = guidance_physics(gen, gen.sampling)
    fields = SdfBank(objects, [oid], gcfg.sdf_resolution)
    phys = PhysicsLoss(rep, gcfg)
    tc = centres(rep, gen.codec.template_tokens(tpl[None]), "hand").double()
    sdf = fields.stack([oid] * args.batch, device=args.device, dtype=torch.float64)

    def guidance(raw):
        return phys(raw.double(), sdf, tc.expand(raw.shape[0], -1, -1).to(sdf.values.device)).float()

    iks = {
        "object-aware": create(
            "ik_solvers", "patch", {**DEFAULT_IK, "device": args.device, "batch_size": args.batch}
        ),
        "plain": create(
            "ik_solvers", "patch", {"device": args.device, "batch_size": args.batch, "penetration": 0}
        ),
    }
    ddim_steps = args.ddim_steps or (gen.sampling.steps if gen.sampling.sampler == "ddim" else 16)
    rows = []
    plain = {"guidance": False, "cfg_scale": 1.0, "init": "noise"}
    configs = [
        ("defaults", {}, "object-aware"),
        ("ddim", {**plain, "sampler": "ddim", "steps": ddim_steps}, "object-aware"),
        (
            "ddim guided",
            {"sampler": "ddim", "steps": ddim_steps, "guidance": True, "cfg_scale": 1.0, "init": "noise"},
            "object-aware",
        ),
        ("ddpm", {**plain, "sampler": "ddpm", "steps": args.ddpm_steps}, "object-aware"),
        (
            "ddpm guided",
            {
                "sampler": "ddpm",
                "steps": args.ddpm_steps,
                "guidance": True,
                "cfg_scale": 1.0,
                "init": "noise",
            },
            "object-aware",
        ),
        ("ddim plain IK", {**plain, "sampler": "ddim", "steps": ddim_steps}, "plain"),
    ]
    if gen.model.cfg.null_object:
        configs.insert(
            2,
            (
                "ddim cfg 2",
                {**plain, "sampler": "ddim", "steps": ddim_steps, "cfg_scale": 2.0},
                "object-aware",
            ),
        )
    # warm-up (first-call allocations, lazily built caches)
    s0 = gen.sampling.replace({"sampler": "ddim", "steps": 2, "guidance": False, "cfg_scale": 1.0})
    warm = gen.sample(cond, tpl, 2, torch.Generator().manual_seed(0), sampling=s0)[0]
    iks["object-aware"].solve(
        hand, rep, warm.double(), [oid] * 2, np.ones(2), objects=objects
    )  # the SDF grid
    for label, over, ik_kind in configs:
        s = gen.sampling.replace(over)
        guided = s.guidance
        if args.device.startswith("cuda"):
            torch.cuda.reset_peak_memory_stats()
        rss0 = _rss_mb()
        t_samples, t_iks = [], []
        retrieval = s.init == "retrieval" and gen.bank is not None and args.hand in gen.bank.hands
        for _ in range(max(1, args.repeats)):  # the same seed each time: the same work, timed again
            t = time.perf_counter()
            g = torch.Generator().manual_seed(1)
            start = None
            if retrieval:  # the bank draw is part of the sampling time
                start = gen.bank.draw(args.hand, cond[0], args.batch, s.init_neighbours, g)[0][None]
            tokens = gen.sample(cond, tpl, args.batch, g, sampling=s, init=start,
                                guidance_loss=guidance if guided else None)[0]  # fmt: skip
            t_samples.append(time.perf_counter() - t)
            t = time.perf_counter()
            iks[ik_kind].solve(
                hand, rep, tokens.double(), [oid] * args.batch, np.ones(args.batch), objects=objects
            )
            t_iks.append(time.perf_counter() - t)
        t_sample, t_ik = statistics.median(t_samples), statistics.median(t_iks)
        mem = (
            (torch.cuda.max_memory_allocated() / 2**20)
            if args.device.startswith("cuda")
            else _rss_mb() - rss0
        )
        rows.append(
            {
                "row": label,
                "init": f"retrieval (t {s.init_t})" if retrieval else "noise",
                "sampler": s.sampler,
                "guidance": guided,
                "cfg_scale": s.cfg_scale,
                "ik": ik_kind,
                "batch": args.batch,
                "steps": s.steps,
                "samples_per_s": args.batch / t_sample,
                "end_to_end_seconds_per_grasp": (t_sample + t_ik) / args.batch,
                "ik_seconds_per_grasp": t_ik / args.batch,
                "peak_memory_mb": mem,
            }
        )
        print_table(rows[-1:], COLUMNS, label)
    print_table(
        rows, COLUMNS, f"Generator ({args.ckpt.name}, {args.hand}, {machine()['cpu']}, device {args.device})"
    )
    write_json(args.json, rows, checkpoint=str(args.ckpt))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
