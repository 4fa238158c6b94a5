"""A Lightning DataModule over token datasets, mixing several hands at set ratios."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from intermash_core.errors import DataFormatError
from intermash_core.token_file import load_tokens

__all__ = ["TokenDataset", "TokenDataModule"]


class TokenDataset(torch.utils.data.Dataset):
    """All token shards of one or more ``intermash encode`` folders, normalised per channel.

    Parameters
    ----------
    folders : list of path
        ``intermash encode`` output folders (same token layout).
    normalize : bool
        Standardise every channel.
    stats : TokenStats or path, optional
        The statistics to normalise with (e.g. the ones a trained model was trained with); default: pooled
        over every token of ``folders`` (each folder's ``stats.json`` describes that folder alone).

    Items: ``{"tokens": (n, D) normalised, "hand": hand index, "source": folder index, "object_id": str}``.
    """

    def __init__(self, folders: list[str | Path], normalize: bool = True, stats=None):
        from intermash_core.tokens import TokenStats

        self.folders = [Path(f) for f in folders]
        self.hands: list[str] = []
        toks, hand_idx, src_idx, objs = [], [], [], []
        layout = None
        for k, d in enumerate(self.folders):
            idx = d / "index.json"
            if not idx.is_file():
                raise DataFormatError(f"{d}: no index.json; run `intermash encode` to completion first")
            index = json.loads(idx.read_text())
            if layout is None:
                layout = index["layout"]
            elif index["layout"] != layout:
                raise DataFormatError(
                    f"{d}: its token layout differs from {self.folders[0]}'s; encode both with the "
                    f"same representation config"
                )
            for rel in index["shards"]:
                sh = load_tokens(d / rel)
                if sh.hand not in self.hands:
                    self.hands.append(sh.hand)
                toks.append(sh.tokens)
                hand_idx += [self.hands.index(sh.hand)] * len(sh)
                src_idx += [k] * len(sh)
                objs += sh.object_ids
        self.layout = layout
        self.tokens = torch.cat(toks) if toks else torch.zeros(0)
        if not normalize:
            self.stats = None
        elif stats is None:
            self.stats = TokenStats.fit(self.tokens)
        else:
            self.stats = stats if isinstance(stats, TokenStats) else TokenStats.load(stats)
        if self.stats is not None:
            self.tokens = self.stats.normalize(self.tokens)
        self.hand_index = torch.as_tensor(hand_idx, dtype=torch.long)
        self.source_index = torch.as_tensor(src_idx, dtype=torch.long)
        self.object_ids = objs

    def __len__(self) -> int:
        return int(self.tokens.shape[0])

    def __getitem__(self, i):
        return {
            "tokens": self.tokens[i],
            "hand": self.hand_index[i],
            "source": self.source_index[i],
            "object_id": self.object_ids[i],
        }


def _base():
    import lightning as L

    return L.LightningDataModule


class TokenDataModule(_base()):
    """Batches from several token folders (e.g. one per hand), sampled at ``ratios`` (default: equal).

    Each epoch draws ``epoch_size`` items (default: the dataset size) with replacement so that folder ``k``
    contributes ``ratios[k] / sum(ratios)`` of them, whatever its size. Deterministic given ``seed``.
    """

    def __init__(
        self,
        folders,
        ratios=None,
        batch_size: int = 64,
        epoch_size: int | None = None,
        seed: int = 0,
        val_fraction: float = 0.0,
        num_workers: int = 0,
    ):
        super().__init__()
        self.folders = list(folders)
        self.ratios = list(ratios) if ratios is not None else [1.0] * len(self.folders)
        if len(self.ratios) != len(self.folders):
            raise DataFormatError(f"{len(self.ratios)} ratios for {len(self.folders)} folders")
        self.batch_size, self.epoch_size, self.seed = batch_size, epoch_size, seed
        self.val_fraction, self.num_workers = val_fraction, num_workers
        self.dataset = None

    def setup(self, stage=None):
        if self.dataset is None:
            self.dataset = TokenDataset(self.folders)
            n = len(self.dataset)
            g = torch.Generator().manual_seed(self.seed)
            perm = torch.randperm(n, generator=g)
            n_val = int(round(n * self.val_fraction))
            self.val_idx, self.train_idx = perm[:n_val], perm[n_val:]

    def sample_weights(self) -> torch.Tensor:
        src = self.dataset.source_index[self.train_idx]
        counts = torch.bincount(src, minlength=len(self.folders)).clamp_min(1).double()
        r = torch.as_tensor(self.ratios, dtype=torch.float64)
        return (r / r.sum())[src] / counts[src]

    def train_dataloader(self):
        w = self.sample_weights()
        n = self.epoch_size or len(self.train_idx)
        sampler = torch.utils.data.WeightedRandomSampler(
            w, n, replacement=True, generator=torch.Generator().manual_seed(self.seed)
        )
        sub = torch.utils.data.Subset(self.dataset, self.train_idx.tolist())
        return torch.utils.data.DataLoader(
            sub, batch_size=self.batch_size, sampler=sampler, num_workers=self.num_workers
        )

    def val_dataloader(self):
        sub = torch.utils.data.Subset(self.dataset, self.val_idx.tolist())
        return torch.utils.data.DataLoader(
            sub, batch_size=self.batch_size, shuffle=False, num_workers=self.num_workers
        )
