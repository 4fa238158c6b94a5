#!/usr/bin/env python
"""Why DexGraspNet's released (Isaac-validated) grasps fail our ``dexgraspnet`` protocol: per rule and constant.

    python bench/dexgraspnet_diagnosis.py [--every 1] [--shard 0/1] [--json PATH]

Runs the ``dexgraspnet`` protocol (or ``--spec FILE``) on DexGraspNet's released grasps of
../shared/assets/grasps/dexgraspnet_samples (the MJCF Shadow they were made for, added with ``hand add``) and
records, per gravity environment, what the contact rule sees at the end: the hand links with a contact point
within 2 mm (our rule), the links with any contact PhysX reports (DexGraspNet's rule: Isaac's
``get_env_rigid_contacts`` returns every contact pair inside the contact offset), the smallest separation, and
the object's displacement; per grasp the penetration depth and the scale. It then prints the pass rate under
each rule alone and together, and the failures split by mode. ``--shard K/N`` evaluates every N-th grasp from
K (run N of them side by side, then ``--merge`` their JSON files).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from common import dexgraspnet_released  # the script's folder is on sys.path

from intermash_core import create


def _inputs():
    """(hand, grasps, objects) of DexGraspNet's released samples (``INTERMASH_SHARED_ASSETS``)."""
    from intermash_core.errors import UsageError

    try:
        return dexgraspnet_released("diag_shadow_mjcf")
    except UsageError as exc:
        raise SystemExit(str(exc)) from None


def run(spec_name: str, indices: list[int]) -> list[dict]:
    """Evaluate ``indices`` in this process, recording the contact statistics of every environment."""
    from intermash_sapien import protocols

    hand, grasps, objects = _inputs()
    seen: list[dict] = []
    original = protocols.count_contact_links

    def recording(handles, max_separation):
        links = {id(c): i for i, c in enumerate(handles.link_bodies)}
        obj = handles.object_body
        any_links, near, min_sep = set(), set(), np.inf
        for c in handles.scene.get_contacts():
            b0, b1 = c.bodies
            other = b1 if b0 is obj else (b0 if b1 is obj else None)
            if other is None or id(other) not in links:
                continue
            for pt in c.points:
                any_links.add(links[id(other)])
                min_sep = min(min_sep, float(pt.separation))
                if pt.separation <= max_separation:
                    near.add(links[id(other)])
        seen.append({"links_near": len(near), "links_any": len(any_links), "min_separation": min_sep})
        return original(handles, max_separation)

    protocols.count_contact_links = recording
    ev = create("evaluators", "sapien", {"protocol": spec_name, "workers": 0})
    sub = grasps.select(np.asarray(indices))
    try:
        results = ev.evaluate(hand, sub, objects).results
    finally:
        protocols.count_contact_links = original
    # in this process the grasps are simulated grouped by (object, scale, index): the recorded environments
    # come in that order, one per gravity direction
    n_env = len(protocols_spec(ev)["gravity"]["directions"])
    order = sorted(range(len(sub)), key=lambda k: (sub.object_ids[k], float(sub.object_scales[k]), k))
    envs = {k: seen[j * n_env : (j + 1) * n_env] for j, k in enumerate(order)}
    rows = []
    for k, i in enumerate(indices):
        r = results[k]
        rows.append(
            {
                "index": int(i),
                "object": grasps.object_ids[i],
                "scale": float(grasps.object_scales[i]),
                "success": bool(r.success),
                "env_ok": list(r.per_direction_ok or []),
                "displacement_m": list(r.displacement_m or []),
                "penetration_mm": float(r.penetration_mm),
                "presqueeze_contacts": r.timing_s.get("presqueeze_contacts"),
                "envs": envs[k],
                "error": r.error,
            }
        )
    return rows


def protocols_spec(ev) -> dict:
    return ev.spec


def report(rows: list[dict], max_pen_mm: float = 10.0) -> dict:
    """Pass rates under the contact rules, with and without the penetration rule, and the failure modes."""
    n = len(rows)
    ok = [r for r in rows if r["error"] is None]
    pen_ok = np.array([r["penetration_mm"] <= max_pen_mm for r in ok])
    near = np.array([all(e["links_near"] >= 1 for e in r["envs"]) for r in ok])
    anyc = np.array([all(e["links_any"] >= 1 for e in r["envs"]) for r in ok])
    out = {
        "grasps": n,
        "errors": n - len(ok),
        "ours (near 2 mm + penetration rule)": float((near & pen_ok).mean()),
        "near 2 mm, no penetration rule": float(near.mean()),
        "any PhysX contact + penetration rule": float((anyc & pen_ok).mean()),
        "any PhysX contact, no penetration rule (DexGraspNet's rule)": float(anyc.mean()),
    }
    fail = ~(near & pen_ok)
    modes = {
        "penetration rule only (simulated contacts kept)": int((fail & near & ~pen_ok).sum()),
        "contact lost beyond 2 mm but PhysX still reports a contact": int(
            (fail & pen_ok & ~near & anyc).sum()
        ),
        "no contact at all in some environment": int((fail & ~anyc).sum()),
        "penetration rule and contact lost": int((fail & ~pen_ok & ~near & anyc).sum()),
    }
    out["failures"] = int(fail.sum())
    out["failure_modes"] = modes
    seps = [
        e["min_separation"]
        for r in ok
        for e in r["envs"]
        if e["links_near"] == 0 and e["links_any"] > 0 and np.isfinite(e["min_separation"])
    ]
    if seps:
        out["separation_mm_of_envs_lost_beyond_2mm (median, p90, max)"] = [
            float(np.median(seps) * 1000),
            float(np.percentile(seps, 90) * 1000),
            float(np.max(seps) * 1000),
        ]
    by_scale = {}
    for s in sorted({r["scale"] for r in ok}):
        m = np.array([r["scale"] == s for r in ok])
        by_scale[f"{s:g}"] = [float((near & pen_ok)[m].mean()), float(anyc[m].mean()), int(m.sum())]
    out["by_scale (ours, DexGraspNet's rule, n)"] = by_scale
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="dexgraspnet", help="protocol name or spec file")
    ap.add_argument("--every", type=int, default=1, help="every k-th released grasp")
    ap.add_argument(
        "--shard", default="0/1", help="K/N: this process evaluates every N-th selected grasp from K"
    )
    ap.add_argument("--json", default=None, help="write the rows (and the report) here")
    ap.add_argument("--merge", nargs="*", default=None, help="JSON files of shards: merge and report only")
    args = ap.parse_args(argv)
    if args.merge:
        rows = [r for f in args.merge for r in json.loads(Path(f).read_text())["rows"]]
        rows.sort(key=lambda r: r["index"])
    else:
        k, n = (int(x) for x in args.shard.split("/"))
        _, grasps, _ = _inputs()
        sel = list(range(0, len(grasps), args.every))[k::n]
        t = time.perf_counter()
        rows = run(args.spec, sel)
        print(f"{len(rows)} grasps in {time.perf_counter() - t:.0f} s", file=sys.stderr)
    rep = report(rows)
    print(json.dumps(rep, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps({"report": rep, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
