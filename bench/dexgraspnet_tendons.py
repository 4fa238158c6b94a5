#!/usr/bin/env python
"""A/B: DexGraspNet's released grasps under ``dexgraspnet`` with and without the MJCF's fixed tendons.

    INTERMASH_SHARED_ASSETS=../shared/assets python bench/dexgraspnet_tendons.py EVERY VARIANTS

``EVERY``: every k-th released grasp; ``VARIANTS``: comma-separated, ``none`` (no tendon, the evaluator as it is)
or a tendon limit stiffness (damping 0.1, Isaac Gym's ShadowHand values). The tendons are the MJCF's own
(``shadow_hand_wrist_free.xml``: J0-J1 of FF, MF, RF, LF, 0.00705 q0 - 0.00805 q1 in [-0.001, 0.001]), which the
MJCF loader ignores; they are added to the articulation with PhysX fixed tendons after each scene is built (a
diagnosis, not a protocol option). With zero tendon damping the simulation diverges (joints at -4 pi).
"""

import json
import sys
import time

import numpy as np
from common import dexgraspnet_released

from intermash_core import create
from intermash_sapien import protocols

every, variants = int(sys.argv[1]), sys.argv[2].split(",")
hand, grasps, objects = dexgraspnet_released("tendon_shadow_mjcf")
sub = grasps.select(np.arange(0, len(grasps), every))
orig = protocols.build_scene
TENDONS = [(f"robot0:{f}J0", f"robot0:{f}J1") for f in ("FF", "MF", "RF", "LF")]


def with_tendons(limit_stiffness, damping=0.1):
    def build(hp, root, parts, spec, *a, **k):
        hs = orig(hp, root, parts, spec, *a, **k)
        by_joint = {hp.joint_names[i]: i for i in range(len(hp.links)) if hp.joint_names[i]}
        for j0, j1 in TENDONS:
            i0, i1 = by_joint[j0], by_joint[j1]
            root_i = hp.parents[i1]
            assert hp.parents[i0] == i1
            chain = [hs.link_bodies[root_i], hs.link_bodies[i1], hs.link_bodies[i0]]
            hs.articulation.create_fixed_tendon(
                chain,
                [0.0, -0.00805, 0.00705],
                [0.0, 1 / -0.00805, 1 / 0.00705],
                stiffness=0.0,
                damping=damping,
                low=-0.001,
                high=0.001,
                limit_stiffness=limit_stiffness,
            )  # damping below
        return hs

    return build


out = {}
for v in variants:
    protocols.build_scene = orig if v == "none" else with_tendons(float(v))
    ev = create("evaluators", "sapien", {"protocol": "dexgraspnet", "workers": 0})
    t = time.perf_counter()
    r = ev.evaluate(hand, sub, objects)
    ok = [bool(x.success) for x in r.results]
    out[v] = ok
    secs = time.perf_counter() - t
    print(
        f"{v} pass {sum(ok)} / {len(ok)} = {100 * np.mean(ok):.1f}% errors {r.summary.errors} {secs:.0f} s",
        flush=True,
    )
base = np.array(out[variants[0]])
for v in variants[1:]:
    o = np.array(out[v])
    print(f"{variants[0]} -> {v}: fail->pass {int((~base & o).sum())}, pass->fail {int((base & ~o).sum())}")
print(json.dumps({v: int(sum(o)) for v, o in out.items()}))
