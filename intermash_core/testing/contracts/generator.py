"""``GeneratorContract``: the contract of :mod:`intermash_core.interfaces.generator`."""

from __future__ import annotations

import pytest

__all__ = ["GeneratorContract"]


class GeneratorContract:
    """What every :class:`~intermash_core.interfaces.Generator` guarantees.

    Provide :meth:`make_generator` (a small trained or untrained instance) and :meth:`make_condition` returning
    ``(condition (B, n, Dc), hand_condition (n, Dt))`` in raw units for that generator's layout.
    :meth:`reference_stats` gives the per-channel statistics of the tokens it models (default: the generator's
    ``stats``); samples must be in those raw units: every generated channel spreads by about the same number of
    its own standard deviations (``spread_ratio_tol``, the largest over the smallest such spread).
    """

    #: largest / smallest per-channel sample spread, each in units of its channel's std (1 when every channel
    #: is scaled by its own statistics; a generated channel left normalised or scaled by another channel's
    #: statistics gives hundreds)
    spread_ratio_tol = 4.0

    def make_generator(self):
        raise NotImplementedError

    def make_condition(self):
        raise NotImplementedError

    def reference_stats(self, gen):
        """``(mean, std)``, (D,) or (n, D), in raw units of the tokens ``gen`` models; default: ``gen.stats``."""
        stats = getattr(gen, "stats", None)
        if stats is None:
            pytest.skip(f"{type(gen).__name__} has no stats: override reference_stats to check sample units")
        return stats.mean, stats.std

    def _sample(self, gen, seed, s=2):
        import torch

        cond, tpl = self.make_condition()
        return cond, gen.sample(cond, tpl, s, generator=torch.Generator().manual_seed(seed))

    def test_sample_layout_determinism_and_seed(self):
        import torch

        gen = self.make_generator()
        lay = gen.layout
        cond, a = self._sample(gen, 0)
        _, b = self._sample(gen, 0)
        _, c = self._sample(gen, 1)
        assert a.shape == (cond.shape[0], 2, lay.n_tokens, lay.dim)
        assert torch.equal(a, b), "equal generator states must give bit-identical samples"
        gi = lay.indices("generated")
        assert not torch.allclose(a[..., gi], c[..., gi]), "a different seed must give a different sample"
        # two samples of one condition differ; the condition groups are the condition, copied
        assert not torch.allclose(a[:, 0][..., gi], a[:, 1][..., gi])
        ci = lay.indices("condition")
        torch.testing.assert_close(a[..., ci], cond[:, None].expand(-1, 2, -1, -1).to(a), rtol=0, atol=1e-5)
        assert torch.isfinite(a).all()

    def test_samples_are_in_the_raw_units_of_each_channel(self):
        """Sampled generated channels are scaled by their own statistics: measured over every sample and token,
        each channel's spread in units of its std is the same within ``spread_ratio_tol``."""
        import torch

        gen = self.make_generator()
        gi = gen.layout.indices("generated")
        mean, std = (torch.as_tensor(v, dtype=torch.float64) for v in self.reference_stats(gen))
        # (D,) pooled per channel, or (n, D) per token and channel
        assert mean.shape == std.shape and mean.shape[-1] == gen.layout.dim and torch.all(std > 0)
        _, a = self._sample(gen, 5)
        z = ((a.double().cpu() - mean) / std)[..., gi].reshape(-1, len(gi))  # (B S n, Dg) in channel stds
        assert torch.isfinite(z).all()
        spread = z.std(0)
        ratio = float(spread.max() / spread.min())
        names = [g.name for g in gen.layout.groups for _ in range(g.start, g.stop)]
        lo, hi = (names[gi[int(i)]] for i in (spread.argmin(), spread.argmax()))
        assert ratio < self.spread_ratio_tol, (
            f"channel spreads differ {ratio:.3g}x in units of their std (smallest in {lo}, largest in {hi}): "
            f"are the samples denormalised with their own channels' statistics?"
        )

    def test_checkpoint_round_trip_reproduces_samples(self, tmp_path):
        import torch

        gen = self.make_generator()
        path = gen.save(tmp_path / "gen.ckpt")
        again = type(gen).from_checkpoint(path)
        _, a = self._sample(gen, 3)
        _, b = self._sample(again, 3)
        assert torch.equal(a, b), "a saved and reopened generator must sample bit for bit the same"
        assert again.layout == gen.layout and again.hands == gen.hands

    def test_damaged_checkpoint_is_a_clear_error(self, tmp_path):
        import pytest

        from intermash_core.errors import DataFormatError

        gen = self.make_generator()
        bad = tmp_path / "bad.ckpt"
        bad.write_bytes(b"not a checkpoint")
        with pytest.raises(DataFormatError, match="bad.ckpt"):
            type(gen).from_checkpoint(bad)
        with pytest.raises(DataFormatError, match="missing.ckpt"):
            type(gen).from_checkpoint(tmp_path / "missing.ckpt")
