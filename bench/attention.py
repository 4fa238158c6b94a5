#!/usr/bin/env python
"""Attention with an additive logit bias: logits formed explicitly vs ``F.scaled_dot_product_attention`` with the
bias as its float mask (the DiT's ``attention``), forward and forward + backward, at the ``cpu`` preset's shapes.

    python bench/attention.py [--batch 64] [--heads 4] [--head-dim 24] [--tokens 128] [--json PATH]

Rows: self-attention (``tokens`` x ``tokens`` logits, the NEA bias) and cross-attention (``tokens`` x
``2 tokens``, NEA on cross-attention), each timed as the median of 10 calls after a warm-up. ``bias``
``contiguous`` is one (B, H, Lq, Lk) tensor, as the DiT builds it (``Context.expand`` materialises it per sample);
``broadcast`` is one (1, H, Lq, Lk) tensor expanded to the batch (stride 0), which SDPA's CPU path handles
slowly. ``ratio`` is
explicit / SDPA (above 1: SDPA is faster). ``max_abs_diff`` compares the two outputs in float32.
"""

from __future__ import annotations

import argparse

from common import machine, print_table, timeit, write_json

COLUMNS = ["attention", "pass", "logits", "bias", "explicit_ms", "sdpa_ms", "ratio", "max_abs_diff"]


def _measure(name, kind, q, k, v, w, explicit, sdpa) -> list[dict]:
    """Forward and forward + backward rows of one attention shape and bias layout."""
    import torch

    b, n, m = q.shape[0], q.shape[2], k.shape[2]

    def bias():
        e = w.expand(b, -1, -1, -1)
        return e.contiguous() if kind == "contiguous" else e  # (B, H, n, m)

    def fwd(f):
        with torch.no_grad():
            return f(q, k, v, bias())

    def fwd_bwd(f):
        qq = q.clone().requires_grad_(True)
        return torch.autograd.grad(f(qq, k, v, bias()).square().sum(), (qq, w))

    diff = float((fwd(explicit) - fwd(sdpa)).abs().max())
    rows = []
    for pass_, run in (("forward", fwd), ("forward+backward", fwd_bwd)):
        te = timeit(lambda run=run: run(explicit), repeats=10)
        ts = timeit(lambda run=run: run(sdpa), repeats=10)
        rows.append(
            {
                "attention": name,
                "pass": pass_,
                "logits": f"{n}x{m}",
                "bias": kind,
                "explicit_ms": te * 1e3,
                "sdpa_ms": ts * 1e3,
                "ratio": te / ts,
                "max_abs_diff": diff,
            }
        )
    return rows


def main(argv=None) -> int:
    import torch
    import torch.nn.functional as F

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--head-dim", type=int, default=24)
    ap.add_argument("--tokens", type=int, default=128)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    def explicit(q, k, v, bias):
        logits = torch.matmul(q, k.transpose(-1, -2)) * (q.shape[-1] ** -0.5) + bias  # (B, H, Lq, Lk)
        return torch.matmul(torch.softmax(logits, dim=-1), v)  # (B, H, Lq, h_d)

    def sdpa(q, k, v, bias):
        return F.scaled_dot_product_attention(q, k, v, attn_mask=bias)

    g = torch.Generator().manual_seed(0)
    b, h, d, n = args.batch, args.heads, args.head_dim, args.tokens
    rows = []
    for name, m in (("self", n), ("cross", 2 * n)):
        q = torch.randn(b, h, n, d, generator=g)
        k, v = torch.randn(b, h, m, d, generator=g), torch.randn(b, h, m, d, generator=g)
        w = torch.randn(1, h, n, m, generator=g, requires_grad=True)  # learned NEA weights -> bias
        for kind in ("contiguous", "broadcast"):
            rows += _measure(name, kind, q, k, v, w, explicit, sdpa)
    print_table(rows, COLUMNS, f"Biased attention, batch {b}, {h} heads x {d} ({machine()['cpu']})")
    write_json(args.json, rows, torch=torch.__version__, threads=torch.get_num_threads())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
