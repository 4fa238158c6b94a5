#!/usr/bin/env python
"""Representation accuracy and fitting speed: InterMASH against BPS and the patch VAE, plus design variants.

    python bench/representation.py [--grasps 200] [--hands allegro,barrett,shadow,human]
                                   [--variant-hand allegro] [--vae-steps 2000] [--json PATH]

Inputs: synthesized grasps from ``runs/synth/<hand>`` (``intermash data synth``; accepted grasps first, then
the other optimised candidates, spread over the objects). Per representation and hand: the mean L1 Chamfer
distance (mean nearest-neighbour distance in each direction, summed, metres) between the decoded hand
surface and 50 000 float64 samples of the posed hand, the same for the object surface, floats per grasp, and
fitting throughput (grasps per second, batch encode on this machine; the per-object patches are fitted and
cached once per object before timing). InterMASH decodes 400 points per patch (51 200 per grasp); BPS decodes
its 128 points and the VAE its 64 points per patch (8 192), their native output. The VAE is trained here, with
Lightning, on patches of grasps not in the evaluation set (all hands together).

Variant rows (one hand): fitting schedule, inversion, rotation parameterisation, object patch construction,
closed-form only, the normal weight of the hand patch partition, more refinement iterations.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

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

GT_POINTS = 50_000
VARIANTS = [
    ("schedule=direct", {"schedule": "direct"}),
    ("inversion=on", {"inversion": True}),
    ("rotation=axis_angle", {"rotation": "axis_angle"}),
    ("object_patches=visible", {"object_patches": "visible"}),
    ("closed_form_only", {"refine": False}),
    ("patch_normal_weight=0", {"patch_normal_weight": 0.0}),
    ("iterations=60", {"iterations": 60}),
]


class GroundTruth:
    """Dense float64 hand and object surfaces of a grasp set."""

    def __init__(self, hand_name: str, grasps, objects):

        h = create("hands", hand_name, {"dtype": "float64"})
        s = h.surface_samples(GT_POINTS, seed=7)
        self.hand = []
        for i in range(0, len(grasps), 32):
            sl = slice(i, min(len(grasps), i + 32))
            with torch.no_grad():
                p = h.surface_points(
                    torch.as_tensor(grasps.joints[sl]), s, torch.as_tensor(grasps.root_pose[sl])
                )
            self.hand += list(p.numpy())
        cache = {}
        self.object = []
        for oid, sc in zip(grasps.object_ids, grasps.object_scales):
            key = (oid, float(sc))
            if key not in cache:
                cache[key] = objects[oid].sample_points(GT_POINTS, seed=7, scale=float(sc))[0]
            self.object.append(cache[key])


def measure(rep, name, hand_name, variant, grasps, objects, gt: GroundTruth, resolution=400) -> dict:
    hand = create("hands", hand_name, {"dtype": "float32"})
    if hasattr(rep, "object_patches"):  # per-object fits are cached once per object, outside the timing
        for key in sorted({(o, float(s)) for o, s in zip(grasps.object_ids, grasps.object_scales)}):
            rep.object_patches(objects[key[0]], key[1])
        rep.correspondence(hand)
    rep.encode(hand, grasps.select([0, 1]), objects)  # first-call costs (grids, kernels) outside the timing
    t = time.perf_counter()
    enc = rep.encode(hand, grasps, objects)
    dt = time.perf_counter() - t
    hcd, ocd, npts = [], [], 0
    for i in range(0, len(grasps), 16):
        dec = rep.decode(enc.tokens[i : i + 16].float(), resolution=resolution)
        for b in range(dec.hand_points.shape[0]):
            hp = dec.hand_points[b][dec.hand_valid[b]].double().numpy()
            op = dec.object_points[b][dec.object_valid[b]].double().numpy()
            npts = len(hp)
            hcd.append(chamfer_l1(hp, gt.hand[i + b]))
            ocd.append(chamfer_l1(op, gt.object[i + b]))
    return {
        "representation": name,
        "hand": hand_name,
        "variant": variant,
        "hand_cd_l1_m": float(np.mean(hcd)),
        "object_cd_l1_m": float(np.mean(ocd)),
        "floats_per_grasp": rep.floats_per_grasp(),
        "fit_grasps_per_s": len(grasps) / dt,
        "final_loss_m": float(enc.loss.mean()),
        "failures": len(enc.failed),
        "grasps": len(grasps),
        "decoded_points": npts,
        "hand_cd_p95_m": float(np.percentile(hcd, 95)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_arguments(ap, grasps=200)
    ap.add_argument("--hands", default=None, help="comma-separated (default: every hand the data holds)")
    ap.add_argument("--variant-hand", default="allegro")
    ap.add_argument("--vae-steps", type=int, default=2000)
    ap.add_argument("--vae-weights", default=None, help="use these VAE weights instead of training")
    ap.add_argument("--skip-variants", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    hands = data_hands(args.hands, args.runs)
    objects = create("object_sets", "primitives")
    data = {h: synth_grasps(h, args.grasps, args.runs) for h in hands}
    gts = {h: GroundTruth(h, data[h][0], objects) for h in hands}

    vae_weights = args.vae_weights
    vae_info = {}
    if vae_weights is None:
        from intermash_vae.representation import VAEConfig, VAERepresentation, collect_patches, train_vae

        vrep = VAERepresentation(VAEConfig())
        sets = []
        for h in hands:
            rest = data[h][1]
            if rest is not None:
                sets.append(
                    (create("hands", h, {"dtype": "float32"}), rest.select(range(min(len(rest), 300))))
                )
        patches = collect_patches(vrep, sets, objects)
        t = time.perf_counter()
        vae_weights = str(Path(tempfile.mkdtemp(prefix="intermash-bench-vae-")) / "vae.safetensors")
        train_vae(patches, vae_weights, vrep.cfg, max_steps=args.vae_steps)
        vae_info = {
            "train_patches": len(patches),
            "steps": args.vae_steps,
            "train_s": time.perf_counter() - t,
        }
        print(f"VAE trained on {len(patches)} patches, {args.vae_steps} steps, {vae_info['train_s']:.0f} s")

    rows = []
    for h in hands:
        grasps = data[h][0]
        for name, rep in [
            ("intermash", create("representations", "intermash")),
            ("bps", create("representations", "bps")),
            ("vae", create("representations", "vae", {"weights": vae_weights})),
        ]:
            rows.append(measure(rep, name, h, "default", grasps, objects, gts[h]))
            print(
                f"{h:8s} {name:10s} hand CD {rows[-1]['hand_cd_l1_m'] * 1e3:.2f} mm, "
                f"{rows[-1]['fit_grasps_per_s']:.1f} grasps/s",
                flush=True,
            )
    if not args.skip_variants and args.variant_hand in hands:
        h = args.variant_hand
        for variant, opts in VARIANTS:
            rep = create("representations", "intermash", opts)
            rows.append(measure(rep, "intermash", h, variant, data[h][0], objects, gts[h]))
            print(f"{h:8s} {variant:24s} hand CD {rows[-1]['hand_cd_l1_m'] * 1e3:.2f} mm", flush=True)
    print_table(
        rows,
        [
            "representation",
            "hand",
            "variant",
            "hand_cd_l1_m",
            "object_cd_l1_m",
            "floats_per_grasp",
            "fit_grasps_per_s",
            "final_loss_m",
            "failures",
            "decoded_points",
        ],
        f"Representations ({args.grasps} grasps per hand, {GT_POINTS} ground-truth points per surface)",
    )
    for h in hands:
        by = {r["representation"]: r for r in rows if r["hand"] == h and r["variant"] == "default"}
        print(
            f"{h}: InterMASH hand CD / BPS {by['intermash']['hand_cd_l1_m'] / by['bps']['hand_cd_l1_m']:.2f}, "
            f"/ VAE {by['intermash']['hand_cd_l1_m'] / by['vae']['hand_cd_l1_m']:.2f}"
        )
    write_json(
        args.json,
        rows,
        data={h: data[h][2] for h in hands},
        vae=vae_info,
        gt_points=GT_POINTS,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
