#!/usr/bin/env python
"""Patch-wise IK from InterMASH tokens back to joint angles, clean and with generator-sized noise.

    python bench/ik.py [--grasps 256] [--hands allegro,barrett,shadow,human] [--noise 0.05]
                       [--global-hand shadow] [--global-grasps 64] [--json PATH]

Per hand: ``--grasps`` synthesized grasps (``runs/synth/<hand>``, accepted first) are encoded with InterMASH
(default config), decoded, and solved with :class:`intermash_ik.PatchIK`. ``noisy`` adds Gaussian noise of
``--noise`` per-channel standard deviations (statistics of these tokens) to the generated channels (hand
patches and contact) before decoding: the size of the residual a well-trained generator leaves on normalised
tokens (an assumption until the generator is measured). Figures: mean total L1 Chamfer between the solved hand
surface and the decoded points (the solver's residual, metres), success rate (residual under 0.1 m), mean
absolute joint-angle error against the ground truth (radians, every joint), the L1 Chamfer of the solved
hand against the ground-truth hand surface, and seconds per sample at batch 1 (mean over the first 16
grasps, one call each) and batch 64. ``global`` rows: plain global-Chamfer IK (no correspondence), one hand,
batch 64.
"""

from __future__ import annotations

import argparse
import time

import numpy as np  # noqa: E402
import torch  # noqa: E402
from common import (
    add_data_arguments,
    chamfer_l1,
    data_hands,
    print_table,
    synth_grasps,
    write_json,
)

from intermash_core import create  # noqa: E402
from intermash_core.tokens import TokenStats  # noqa: E402

BATCH1_SAMPLES = 16


def noisy(rep, tokens: torch.Tensor, scale: float, seed: int) -> torch.Tensor:
    """Tokens with N(0, scale * std) added to every generated channel."""
    stats = TokenStats.fit(tokens)
    idx = rep.layout.indices("generated")
    g = torch.Generator().manual_seed(seed)
    out = tokens.clone()
    std = torch.as_tensor(stats.std, dtype=tokens.dtype)[idx]
    out[..., idx] += scale * std * torch.randn(out[..., idx].shape, generator=g, dtype=tokens.dtype)
    return out


def gt_chamfer(hand64, res, grasps, samples) -> float:
    with torch.no_grad():
        a = hand64.surface_points(torch.as_tensor(res.joints), samples, torch.as_tensor(res.root_pose))
        b = hand64.surface_points(torch.as_tensor(grasps.joints), samples, torch.as_tensor(grasps.root_pose))
    return float(np.mean([chamfer_l1(x, y) for x, y in zip(a.numpy(), b.numpy())]))


def run_ik(ik, tokens, grasps, batch):
    """Solve in chunks of ``batch``; returns (joints, root, residual, success, seconds)."""
    parts, secs = [], 0.0
    for i in range(0, len(tokens), batch):
        t = time.perf_counter()
        r = ik.solve(tokens[i : i + batch])
        secs += time.perf_counter() - t
        parts.append(r)
    cat = type(parts[0])(
        np.concatenate([p.root_pose for p in parts]),
        np.concatenate([p.joints for p in parts]),
        np.concatenate([p.residual_m for p in parts]),
        np.concatenate([p.success for p in parts]),
        secs,
    )
    return cat


def main(argv=None) -> int:
    from intermash_ik.ik import IKConfig, PatchIK

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_arguments(ap, grasps=256)
    ap.add_argument("--hands", default=None, help="comma-separated (default: every hand the data holds)")
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--global-hand", default="shadow")
    ap.add_argument("--global-grasps", type=int, default=64)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    objects = create("object_sets", "primitives")
    rows = []
    for h in data_hands(args.hands, args.runs):
        grasps, _, info = synth_grasps(h, args.grasps, args.runs)
        hand = create("hands", h, {"dtype": "float32"})
        hand64 = create("hands", h, {"dtype": "float64"})
        samples = hand64.surface_samples(20_000, seed=11)
        rep = create("representations", "intermash")
        t = time.perf_counter()
        enc = rep.encode(hand, grasps, objects)
        print(f"{h}: encoded {len(grasps)} grasps in {time.perf_counter() - t:.0f} s", flush=True)
        inputs = {"clean": enc.tokens, "noisy": noisy(rep, enc.tokens, args.noise, seed=0)}
        for name, tokens in inputs.items():
            methods = ["patch"] + (["global"] if h == args.global_hand else [])
            for method in methods:
                ik = PatchIK(hand, rep, IKConfig(method=method))
                n = len(grasps) if method == "patch" else min(args.global_grasps, len(grasps))
                sel = grasps.select(range(n))
                for batch in (64, 1) if method == "patch" else (64,):
                    m = n if batch == 64 else BATCH1_SAMPLES
                    res = run_ik(ik, tokens[:m], sel, batch)
                    sub = sel.select(range(m))
                    rows.append(
                        {
                            "hand": h,
                            "input": name,
                            "method": method,
                            "batch": batch,
                            "cd_l1_m": float(res.residual_m.mean()),
                            "success_rate": float(res.success.mean()),
                            "joint_err_rad": float(np.abs(res.joints - sub.joints).mean()),
                            "gt_hand_cd_l1_m": gt_chamfer(hand64, res, sub, samples),
                            "seconds_per_sample": res.seconds / m,
                            "samples": m,
                        }
                    )
                    r = rows[-1]
                    print(
                        f"{h:8s} {name:6s} {method:6s} batch {batch:3d}: CD {r['cd_l1_m'] * 1e3:.2f} mm, "
                        f"success {r['success_rate']:.3f}, joint err {r['joint_err_rad']:.3f} rad, "
                        f"{r['seconds_per_sample']:.3f} s/sample",
                        flush=True,
                    )
    print_table(
        rows,
        [
            "hand",
            "input",
            "method",
            "batch",
            "samples",
            "cd_l1_m",
            "success_rate",
            "joint_err_rad",
            "gt_hand_cd_l1_m",
            "seconds_per_sample",
        ],
        f"IK from InterMASH tokens ({args.grasps} grasps per hand; noisy = {args.noise} std on generated channels)",
    )
    write_json(args.json, rows, noise_std=args.noise)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
