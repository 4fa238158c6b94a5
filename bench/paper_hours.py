#!/usr/bin/env python
"""Expected GPU hours of each experiment design at the ``paper`` preset, from FLOPs (not measured on a GPU).

    python bench/paper_hours.py [--tflops 100,300] [--json PATH]

Training FLOPs per step are estimated by the 6 N T rule: 6 x the parameters a token passes through x the tokens
per sample x the batch. The hand tokens (the layout's n) pass through the denoiser's blocks; the condition
encoder's blocks see 2n tokens (object and template). Attention's own FLOPs (about 4 n^2 D per layer) are added.
Each design's steps are ``PRESETS["paper"].steps x its step factor x each arm's steps_factor``, summed over arms.
The hours are at the given effective throughputs (TFLOP/s actually reached, not the card's peak: a 27 M
parameter model at batch 256 keeps a GPU far from its peak). Sampling and the CPU simulation are left out (at
64 samples x 11 test objects per hand they are minutes, not hours).
"""

from __future__ import annotations

import argparse

import torch
from common import print_table, write_json

from intermash_core import create


def flops_per_step(batch: int) -> tuple[float, dict]:
    """(training FLOPs of one step at ``batch``, the counts it was made from).

    Per sample: the blocks' per-token weights (self-attention, cross-attention queries and output, MLP) on the n
    hand tokens; the cross-attention keys and values and the condition encoder on the 2n condition tokens; the
    adaLN modulations once per sample; x 6 for forward and backward; plus the attention products."""
    from intermash_dit.model import PRESETS, GraspDiT

    lay = create("representations", "intermash").layout
    cfg = PRESETS["base"]
    m = GraspDiT(lay, cfg, generator=torch.Generator().manual_seed(0))
    n, c = lay.n_tokens, 2 * lay.n_tokens
    hand_w = cond_w = once_w = 0
    for name, p in m.named_parameters():
        k = p.numel()
        if "adaLN" in name or name.startswith(("t_embedder", "pool_proj")):
            once_w += k
        elif name.startswith(("cond", "tmpl_embed", "type_embed")) or ".cross.kv." in name:
            cond_w += k
        else:
            hand_w += k
    attn = cfg.depth * (4 * n * n + 4 * n * c) * cfg.hidden + max(1, cfg.cond_layers) * 4 * c * c * cfg.hidden
    per_sample = 6 * (hand_w * n + cond_w * c + once_w) + 3 * attn
    counts = {"params": hand_w + cond_w + once_w, "per_hand_token": hand_w, "per_condition_token": cond_w,
              "per_sample": once_w, "hand_tokens": n, "condition_tokens": c}  # fmt: skip
    return per_sample * batch, counts


def main(argv=None) -> int:
    from intermash_pipeline.experiments import EXPERIMENTS, PRESETS, _arm_steps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tflops", default="100,300", help="effective TFLOP/s to convert at")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rates = [float(x) for x in args.tflops.split(",")]
    p = PRESETS["paper"]
    f_step, counts = flops_per_step(p.batch_size)
    rows = []
    for name, (_, arms, factor) in EXPERIMENTS.items():
        steps = sum(_arm_steps(p, factor, a) for a in arms)
        row = {
            "design": name,
            "arms": len(arms),
            "train_steps": steps,
            "pflop": round(f_step * steps / 1e15, 1),
        }
        for r in rates:
            row[f"hours_at_{r:g}_tflops"] = round(f_step * steps / (r * 1e12) / 3600, 2)
        rows.append(row)
    cols = ["design", "arms", "train_steps", "pflop", *(f"hours_at_{r:g}_tflops" for r in rates)]
    print_table(
        rows,
        cols,
        f"paper preset, FLOPs estimate ({f_step / 1e12:.2f} TFLOP per step at batch {p.batch_size})",
    )
    write_json(args.json, rows, flops_per_step=f_step, counts=counts, method="6NT estimate, not measured")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
