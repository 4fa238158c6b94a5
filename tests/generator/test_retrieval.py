"""Retrieval-seeded sampling: SDEdit in the reverse process, the 8-bit bank of training grasps, the pipeline."""

from __future__ import annotations

import math

import pytest
import torch

from intermash_core.errors import DataFormatError, UsageError
from intermash_dit.diffusion import DDIMScheduler, DiffusionConfig, NoiseSchedule, sample
from intermash_dit.retrieval import HandBank, RetrievalBank, build_bank

MU = torch.tensor([1.0, -0.5, 0.0, 2.0], dtype=torch.float64)
S = torch.tensor([0.5, 1.0, 0.7, 1.5], dtype=torch.float64)


def _exact_eps(schedule):
    """The exact noise predictor of N(MU, diag(S^2)) data (tests/generator/test_diffusion.py derives it)."""

    def fn(x, t):
        a = schedule.abar(t, x)  # (B, 1)
        return (1 - a).sqrt() * (x - a.sqrt() * MU) / (a * S**2 + 1 - a)

    return fn


def test_sdedit_runs_only_the_steps_below_t_start_from_the_noised_start():
    """The first model call sees ``sqrt(a) x_start + sqrt(1 - a) z`` at the first timestep <= t_start (z the
    generator's first draw, computed here independently), and no call sees a timestep above it."""
    schedule = NoiseSchedule(DiffusionConfig())
    sch = DDIMScheduler(schedule)
    sch.set_timesteps(50)
    x_start = torch.tensor([[3.0, -2.0, 1.0, 0.5]], dtype=torch.float64).expand(8, 4).contiguous()
    seen = []
    eps = _exact_eps(schedule)

    def fn(x, t):
        seen.append((int(t[0]), x.clone()))
        return eps(x, t)

    sample(
        fn, (8, 4), sch, torch.Generator().manual_seed(3), dtype=torch.float64, x_start=x_start, t_start=300
    )
    ts = [t for t, _ in seen]
    t0 = max(t for t in sch.timesteps.tolist() if t <= 300)
    assert ts[0] == t0 and max(ts) == t0 and ts == sorted(ts, reverse=True)
    assert len(ts) == sum(1 for t in sch.timesteps.tolist() if t <= 300)
    a = float(schedule.alphas_cumprod[t0])
    z = torch.randn((8, 4), generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    torch.testing.assert_close(seen[0][1], math.sqrt(a) * x_start + math.sqrt(1 - a) * z)


def test_sdedit_at_small_t_stays_near_the_start_and_at_large_t_forgets_it():
    """With the exact predictor, starting at t = 19 keeps the sample within 0.15 of ``x_start`` (the noise there
    has std sqrt(1 - abar_19) < 0.1); starting at t = 999 gives the data distribution whatever the start."""
    schedule = NoiseSchedule(DiffusionConfig())
    sch = DDIMScheduler(schedule)
    sch.set_timesteps(50)
    x_start = torch.tensor([3.0, -2.0, 1.0, 0.5], dtype=torch.float64).expand(2000, 4).contiguous()
    g = torch.Generator().manual_seed(0)
    near = sample(_exact_eps(schedule), (2000, 4), sch, g, dtype=torch.float64, x_start=x_start, t_start=19)
    assert (near - x_start).abs().mean() < 0.15
    g = torch.Generator().manual_seed(0)
    far = sample(_exact_eps(schedule), (2000, 4), sch, g, dtype=torch.float64, x_start=x_start, t_start=999)
    assert ((far.mean(0) - MU).abs() < 4 * S / math.sqrt(2000) + 0.02).all(), far.mean(0)
    with pytest.raises(ValueError, match="t_start"):
        sample(_exact_eps(schedule), (2, 4), sch, g, x_start=x_start[:2], t_start=None)
    with pytest.raises(ValueError, match="shape"):
        sample(_exact_eps(schedule), (3, 4), sch, g, x_start=x_start[:2], t_start=100)


class _Codec:
    """The two index sets :func:`build_bank` reads (channels 0-2 generated, 3-4 condition)."""

    gen = torch.tensor([0, 1, 2])
    cond = torch.tensor([3, 4])

    def condition_of(self, tokens):
        return tokens[..., self.cond]


def _bank():
    """Three objects whose condition tokens are 0, 1 and 5 everywhere; grasps 4, 5, 6 of allegro each."""
    g = torch.Generator().manual_seed(0)
    shards, truth = [], {}
    for k, (oid, c) in enumerate([("a", 0.0), ("b", 1.0), ("c", 5.0)]):
        n = 4 + k
        tok = torch.zeros(n, 6, 5)
        tok[..., :3] = torch.randn(n, 6, 3, generator=g) * torch.tensor([0.01, 1.0, 30.0])
        tok[..., 3:] = c
        shards.append((tok, [oid] * n))
        truth[oid] = tok[..., :3]
    bank = build_bank(
        _Codec(), {"allegro": shards}, lambda o: torch.full((6, 2), {"a": 0.0, "b": 1.0, "c": 5.0}[o])
    )
    return bank, truth


def test_the_bank_keeps_every_grasp_within_half_a_quantisation_step():
    bank, truth = _bank()
    hb = bank.hands["allegro"]
    assert hb.codes.dtype == torch.uint8 and len(hb.codes) == 15
    raw = torch.cat([truth[o] for o in "abc"])  # (15, 6, 3), in the order the shards were given
    err = (hb.tokens(torch.arange(15)) - raw).abs().amax(dim=(0, 1))  # (3,)
    span = raw.amax(dim=(0, 1)) - raw.amin(dim=(0, 1))
    assert (err <= span / 510 * 1.001 + 1e-7).all(), (err, span / 510)
    torch.testing.assert_close(hb.max_error(), span / 510)


def test_the_draw_takes_the_nearest_objects_grasps_without_replacement_while_they_last():
    bank, truth = _bank()
    q = torch.full((6, 2), 0.9)
    assert [bank.objects[i] for i in bank.neighbours("allegro", q, 3)] == ["b", "a", "c"]
    toks, near = bank.draw("allegro", q, 5, 1, torch.Generator().manual_seed(1))
    assert near == ["b"] and toks.shape == (5, 6, 3)
    d = torch.cdist(toks.flatten(1), truth["b"].flatten(1))  # (5, 5) each draw against b's grasps
    assert (d.min(1).values < 0.5).all()
    assert len(set(d.argmin(1).tolist())) == 5  # all five of b's grasps, none twice
    again, _ = bank.draw("allegro", q, 5, 1, torch.Generator().manual_seed(1))
    assert torch.equal(toks, again)
    two, near = bank.draw("allegro", q, 9, 2, torch.Generator().manual_seed(1))
    assert near == ["b", "a"]
    pool = torch.cat([truth["b"], truth["a"]]).flatten(1)
    assert len(set(torch.cdist(two.flatten(1), pool).argmin(1).tolist())) == 9
    with pytest.raises(UsageError, match="no grasps of hand 'shadow'.*init=noise"):
        bank.draw("shadow", q, 2, 1, torch.Generator())


def test_the_bank_round_trips_and_a_changed_byte_is_refused():
    bank, _ = _bank()
    state = bank.state()
    back = RetrievalBank.from_state(state)
    assert back.objects == bank.objects and torch.equal(
        back.hands["allegro"].codes, bank.hands["allegro"].codes
    )
    state["hands"]["allegro"]["codes"] = state["hands"]["allegro"]["codes"].clone()
    state["hands"]["allegro"]["codes"][0, 0, 0] ^= 1
    with pytest.raises(DataFormatError, match="checksum"):
        RetrievalBank.from_state(state, "ckpt.pt")
    bad = bank.state()
    bad["hands"]["allegro"]["object_index"] = bad["hands"]["allegro"]["object_index"] + 7
    bad.pop("sha256")
    with pytest.raises(DataFormatError, match="object_index is out of range"):
        RetrievalBank.from_state(bad)


def test_quantise_of_a_constant_channel_is_exact():
    hb = HandBank.quantise(torch.full((3, 2, 1), 0.25), torch.zeros(3))
    assert torch.equal(hb.tokens(torch.arange(3)), torch.full((3, 2, 1), 0.25))


def test_merging_keeps_the_named_hands_whole_and_remaps_the_new_hands_objects():
    """``merge_banks`` (train ``bank_keep``, ``intermash adapt``): the kept hand's codes are the base's bit for bit,
    and each grasp of the new hand still points at its own object (by id, through the merged object list)."""
    from intermash_dit.retrieval import merge_banks

    base, _ = _bank()  # objects a, b, c; allegro
    g = torch.Generator().manual_seed(3)
    tok = torch.zeros(5, 6, 5)
    tok[..., :3] = torch.randn(5, 6, 3, generator=g)
    ids = ["d", "b", "d", "e", "b"]  # two objects the base lacks, one it has
    conds = {"b": 1.0, "d": 2.0, "e": 3.0}
    for i, o in enumerate(ids):
        tok[i, :, 3:] = conds[o]
    new = build_bank(_Codec(), {"new_hand": [(tok, ids)], "allegro": [(tok[:1], ["d"])]},
                     lambda o: torch.full((6, 2), conds[o]))  # fmt: skip
    merged = merge_banks(base, new, ["allegro"])
    assert merged.objects[:3] == base.objects and sorted(merged.objects) == ["a", "b", "c", "d", "e"]
    assert torch.equal(
        merged.hands["allegro"].codes, base.hands["allegro"].codes
    )  # not the new data's one grasp
    hb = merged.hands["new_hand"]
    assert [merged.objects[i] for i in hb.object_index.tolist()] == ids
    for i, o in enumerate(merged.objects):  # every object keeps its own condition tokens
        want = {"a": 0.0, "b": 1.0, "c": 5.0, "d": 2.0, "e": 3.0}[o]
        assert torch.all(merged.object_condition[i].float() == want)
    near = merged.neighbours("new_hand", torch.full((6, 2), 2.9), 1)
    assert merged.objects[near[0]] == "e"
    with pytest.raises(UsageError, match="holds no grasps of \\['shadow'\\]"):
        merge_banks(base, new, ["shadow"])
