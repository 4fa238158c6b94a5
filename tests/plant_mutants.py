"""Plant each mutation below, run the test meant to catch it, restore the file; then run those tests on the real code.

    .venv/bin/python tests/plant_mutants.py [--json OUT.json]

Every mutation must make its test fail (rc 1); the rows go to docs/test-mutations.md ("Own round ...").
A file whose text no longer holds the mutation's original line is reported ("0 matches") instead of planted.
"""

import json
import subprocess
import sys
from pathlib import Path

R = str(Path(__file__).resolve().parents[1])
# (file, original text, mutated text, test, what the mutation does)
M = [
    (
        "plugins/intermash_dit/diffusion.py",
        "clipped = snr.clamp(max=self.cfg.min_snr_gamma)",
        "clipped = snr",
        "tests/generator/test_diffusion.py::test_min_snr_weights_equal_the_x0_error_weight",
        "min-SNR clamp removed (plain SNR weights)",
    ),
    (
        "plugins/intermash_dit/diffusion.py",
        "            return clipped / (snr + 1)",
        "            return clipped / snr",
        "tests/generator/test_diffusion.py::test_min_snr_weights_equal_the_x0_error_weight",
        "v-prediction's min-SNR weight divided by SNR instead of SNR + 1",
    ),
    (
        "plugins/intermash_dit/diffusion.py",
        "mse = (err * c).flatten(1).sum(dim=1) / c.sum()",
        "mse = err.flatten(1).mean(dim=1)",
        "tests/generator/test_diffusion.py::test_channel_weights_average_the_squared_error",
        "channel weights ignored (plain mean)",
    ),
    (
        "plugins/intermash_dit/diffusion.py",
        "disp = -guidance.scale * math.sqrt(dim) * sigma * _unit(grad)",
        "disp = -guidance.scale * sigma * _unit(grad)",
        "tests/generator/test_diffusion.py::test_normalized_guidance_moves_a_fixed_length_along_the_gradient",
        "normalised guidance step without its sqrt(d) length",
    ),
    (
        "plugins/intermash_dit/diffusion.py",
        "            s = 0.008\n",
        "            s = 0.0\n",
        "tests/generator/test_diffusion.py::test_cosine_schedule_matches_formula",
        "cosine schedule offset s = 0.008 -> 0",
    ),
    (
        "plugins/intermash_dit/diffusion.py",
        "            prev = step.pred_original_sample.detach()",
        "            prev = torch.zeros_like(x)",
        "tests/generator/test_quality_levers.py::test_sampling_feeds_each_step_the_previous_clean_estimate",
        "self-conditioned sampling always feeds zeros",
    ),
    (
        "plugins/intermash_dit/model.py",
        "obj = torch.where(drop[:, None, None], self.null_object + self.type_embed[0], obj)",
        "obj = torch.where(drop[:1, None, None], self.null_object + self.type_embed[0], obj)",
        "tests/generator/test_quality_levers.py::test_drop_object_per_sample_and_without_a_null_object",
        "drop_object: the first sample's flag applied to the whole batch",
    ),
    (
        "plugins/intermash_dit/model.py",
        "anchor = self.anchor_proj(torch.cat([ctx[:, :n], ctx[:, n:]], dim=-1))",
        "anchor = self.anchor_proj(torch.cat([ctx[:, :n].roll(1, 1), ctx[:, n:]], dim=-1))",
        "tests/generator/test_quality_levers.py::test_anchor_condition_starts_as_the_identity_and_then_reads_its_own_anchor",
        "anchor condition reads the object token of the neighbouring anchor (roll by 1)",
    ),
    (
        "intermash_core/tokens.py",
        "std = torch.maximum(t.std(0), floor * pooled).clamp_min(min_std)",
        "std = t.std(0).clamp_min(min_std)",
        "tests/generator/test_quality_levers.py::test_per_token_statistics_standardise_each_anchor_and_the_codec_inverts_them",
        "per-token std without its floor",
    ),
    (
        "intermash_core/registry.py",
        "                if name in found:\n                    prev = found[name]\n",
        "                if False:\n                    prev = found[name]\n",
        "tests/core/test_registry.py::test_duplicate_name_names_both_sources",
        "duplicate plugin names no longer detected",
    ),
]
out = []
for f, old, new, test, what in M:
    p = f"{R}/{f}"
    s = open(p).read()
    n = s.count(old)
    if n != 1:
        out.append({"what": what, "error": f"{n} matches"})
        continue
    open(p, "w").write(s.replace(old, new))
    try:
        r = subprocess.run(
            [f"{R}/.venv/bin/python", "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", test],
            cwd=R,
            capture_output=True,
            text=True,
            timeout=600,
        )
    finally:
        open(p, "w").write(s)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("E ")][:2]
    out.append(
        {
            "what": what,
            "file": f,
            "test": test,
            "rc": r.returncode,
            "msg": " | ".join(ln[2:].strip() for ln in lines)[:300],
            "summary": r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-300:],
        }
    )
    print(json.dumps(out[-1]), flush=True)
# after: every test on the real code
tests = sorted({m[3] for m in M})
r = subprocess.run(
    [f"{R}/.venv/bin/python", "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
    cwd=R,
    capture_output=True,
    text=True,
)
print("REAL:", r.stdout.strip().splitlines()[-1])
if "--json" in sys.argv:
    json.dump(out, open(sys.argv[sys.argv.index("--json") + 1], "w"), indent=1)
caught = sum(1 for o in out if o.get("rc") == 1)
print(f"{caught} of {len(M)} mutations caught")
sys.exit(0 if caught == len(M) else 1)
