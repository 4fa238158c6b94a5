"""Token folders (``intermash encode`` outputs) as training data for any generator.

An encode folder holds ``index.json`` (schema ``intermash.token_index``: shards, the token layout with anchor
positions, the hand vocabulary, the representation and its config), the shards, ``stats.json`` and
``templates.safetensors`` (each hand's template tokens: the generator's hand condition). A folder alone is
enough to train; :class:`TokenDataset` reads several (e.g. one per hand) with one layout.

The split follows the objects, never the grasps: ``split="train"`` / ``"test"`` keep the grasps whose object is
in that split of its object set; when the data has no grasp on a test object (e.g. a dataset synthesised on the
train objects only), ``holdout`` (every k-th object id, sorted) stands in for the test split.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from .errors import DataFormatError, SchemaVersionError
from .interfaces.representation import TokenLayout

__all__ = ["TokenFolder", "open_token_folder", "TokenDataset", "object_split"]

INDEX_SCHEMA, INDEX_VERSION = "intermash.token_index", 2


@dataclasses.dataclass
class TokenFolder:
    """One encode folder (read-only view)."""

    root: Path
    index: dict
    layout: TokenLayout

    @property
    def hands(self) -> list[str]:
        return list(self.index["hands"])

    @property
    def representation(self) -> str:
        return self.index["representation"]

    @property
    def representation_config(self) -> dict:
        return dict(self.index["representation_config"])

    def templates(self) -> dict[str, torch.Tensor]:
        """``{hand: (n, Dt)}`` template tokens (float32)."""
        from safetensors.torch import load_file

        path = self.root / self.index["templates"]
        if not path.is_file():
            raise DataFormatError(f"{path}: missing; rerun `intermash encode` on this folder to finish it")
        return load_file(str(path))

    def shards(self):
        from .token_file import load_tokens

        return [load_tokens(self.root / rel) for rel in self.index["shards"]]


def open_token_folder(path: str | Path) -> TokenFolder:
    """Open an encode folder, checking ``index.json``'s schema and version."""
    root = Path(path)
    idx = root / "index.json"
    if not idx.is_file():
        raise DataFormatError(f"{root}: no index.json; run `intermash encode` to completion first")
    index = json.loads(idx.read_text())
    if index.get("schema") != INDEX_SCHEMA:
        raise DataFormatError(
            f"{idx}: field 'schema' is {index.get('schema')!r}, expected {INDEX_SCHEMA!r} (encode it again)"
        )
    if index.get("schema_version") != INDEX_VERSION:
        raise SchemaVersionError(
            f"{idx}: schema_version {index.get('schema_version')!r} is not supported (reads {INDEX_VERSION}); "
            f"encode the grasps again with this intermash"
        )
    return TokenFolder(root, index, TokenLayout.from_json(index["layout"]))


def object_split(object_ids: list[str], objects_refs: list[dict | None], holdout: int = 10) -> dict[str, str]:
    """``{object id: "train" | "test"}`` for the ids of a dataset (see the module docstring)."""
    from .interfaces.objects import resolve_object_set

    split: dict[str, str] = {}
    for oid, ref in zip(object_ids, objects_refs):
        if oid in split:
            continue
        try:
            split[oid] = resolve_object_set(None, {"objects": ref}).split_of(oid) if ref else "train"
        except Exception:  # an object set that is not installed here: treat as train, hold out below
            split[oid] = "train"
    if "test" not in split.values() and holdout and len(split) > 1:
        ids = sorted(split)
        k = max(1, len(ids) // holdout)  # every holdout-th object, at least one, spread over the sorted ids
        for i in sorted(
            {int(round(x)) for x in np.linspace(holdout - 1, len(ids) - 1, k)}
            if len(ids) >= holdout
            else {len(ids) - 1}
        ):
            split[ids[i]] = "test"
    return split


class TokenDataset(torch.utils.data.Dataset):
    """The token sequences of one or more encode folders, optionally normalised and restricted to a split.

    Parameters
    ----------
    folders : list of path
        Encode folders with one token layout.
    stats : TokenStats or path, optional
        Normalisation statistics (e.g. a trained model's); default: pooled over every token of ``folders``.
    normalize : bool
        Standardise every channel with ``stats``.
    split : {"train", "test", None}
        Keep the grasps of that object split (:func:`object_split`); ``None`` keeps all.
    hands : list of str, optional
        The hand vocabulary (names; default: the sorted names in the data).
    holdout : int
        Without test-split objects in the data, every ``holdout``-th object is the test split (0: none).

    Items: ``{"tokens": (n, D), "hand": index into hands, "source": folder index, "object_id": str}``.
    """

    def __init__(
        self,
        folders,
        stats=None,
        normalize: bool = True,
        split: str | None = None,
        hands=None,
        holdout: int = 10,
    ):
        from .tokens import TokenStats

        self.folders = [open_token_folder(f) for f in folders]
        if not self.folders:
            raise DataFormatError("no token folders given")
        self.layout = self.folders[0].layout
        for f in self.folders[1:]:
            if f.layout != self.layout:
                raise DataFormatError(
                    f"{f.root}: its token layout differs from {self.folders[0].root}'s; encode both with the "
                    f"same representation config"
                )
        self.representation = self.folders[0].representation
        self.representation_config = self.folders[0].representation_config
        toks, names, src, objs, refs = [], [], [], [], []
        for k, f in enumerate(self.folders):
            for sh in f.shards():
                toks.append(sh.tokens)
                names += [sh.hand] * len(sh)
                src += [k] * len(sh)
                objs += list(sh.object_ids)
                refs += [sh.objects] * len(sh)
        tokens = torch.cat(toks) if toks else torch.zeros(0, self.layout.n_tokens, self.layout.dim)
        self.split_of = object_split(objs, refs, holdout)
        keep = [i for i, o in enumerate(objs) if split is None or self.split_of[o] == split]
        self.hands = list(hands) if hands is not None else sorted(set(names))
        unknown = sorted(set(names) - set(self.hands))
        if unknown:
            raise DataFormatError(
                f"hands {unknown} are in the data but not in the hand vocabulary {self.hands}"
            )
        self.raw = tokens[keep]
        if stats is None:
            self.stats = TokenStats.fit(tokens) if len(tokens) else None
        else:
            self.stats = stats if isinstance(stats, TokenStats) else TokenStats.load(stats)
        self.tokens = self.stats.normalize(self.raw) if (normalize and self.stats is not None) else self.raw
        self.hand_index = torch.as_tensor([self.hands.index(names[i]) for i in keep], dtype=torch.long)
        self.source_index = torch.as_tensor([src[i] for i in keep], dtype=torch.long)
        self.object_ids = [objs[i] for i in keep]
        self.objects_refs = [refs[i] for i in keep]

    def templates(self) -> dict[str, torch.Tensor]:
        """``{hand: (n, Dt)}`` raw template tokens of every hand in the folders."""
        out: dict[str, torch.Tensor] = {}
        for f in self.folders:
            out.update(f.templates())
        return out

    def __len__(self) -> int:
        return int(self.tokens.shape[0])

    def __getitem__(self, i):
        return {
            "tokens": self.tokens[i],
            "hand": self.hand_index[i],
            "source": self.source_index[i],
            "object_id": self.object_ids[i],
        }
