"""Retrieval-seeded sampling: the training grasps' tokens kept with a checkpoint, and the nearest-object draw.

With ``sampling.init = "retrieval"`` a sample does not start from pure noise. For the object it is asked for, the
``init_neighbours`` training objects whose condition tokens are nearest (mean squared difference of the raw
condition channels) are looked up in the checkpoint's :class:`RetrievalBank`; one of their training grasps is
drawn per sample, its generated channels are noised to ``init_t`` and the DiT denoises it from there, conditioned
on the new object (SDEdit, Meng et al. 2022). The network adapts a grasp that fitted a similar object instead
of inventing one from the mean: this is what docs/generator.md measures against the plain memoriser
(``retrieval`` row: the same grasps with no denoising).

The bank stores the generated channels of every training grasp quantised to 8 bits per channel (affine,
per hand and channel: ``raw = lo + code / 255 (hi - lo)``), with the raw condition tokens of each training
object in float16. The quantisation error (at most half a step, ``(hi - lo) / 510`` per channel) is reported by
:meth:`HandBank.max_error` and is far below the noise added at any useful ``init_t``.

Checkpoint field (optional; see :mod:`.generator`)::

    "retrieval": {"objects": [ids], "object_condition": (M, n, Dc) float16,
                  "hands": {hand: {"codes": (N, n, Dg) uint8, "lo": (Dg,), "hi": (Dg,), "object_index": (N,)}},
                  "sha256": hex}
"""

from __future__ import annotations

import dataclasses
import hashlib

import torch

from intermash_core.errors import DataFormatError, UsageError

__all__ = ["HandBank", "RetrievalBank", "build_bank", "bank_from_dataset", "attach_bank", "merge_banks"]


@dataclasses.dataclass
class HandBank:
    """One hand's training grasps: quantised generated channels and the training object of each."""

    codes: torch.Tensor  # (N, n, Dg) uint8
    lo: torch.Tensor  # (Dg,) float32
    hi: torch.Tensor  # (Dg,) float32
    object_index: torch.Tensor  # (N,) int64, into RetrievalBank.objects

    @classmethod
    def quantise(cls, gen_raw: torch.Tensor, object_index: torch.Tensor) -> HandBank:
        """(N, n, Dg) raw generated channels, (N,) object indices -> the 8-bit bank."""
        x = gen_raw.double()
        lo = x.amin(dim=(0, 1))  # (Dg,)
        hi = x.amax(dim=(0, 1))
        span = (hi - lo).clamp_min(1e-12)
        codes = torch.round((x - lo) / span * 255).clamp(0, 255).to(torch.uint8)  # (N, n, Dg)
        return cls(codes, lo.float(), hi.float(), object_index.long())

    def tokens(self, idx: torch.Tensor) -> torch.Tensor:
        """(k,) grasp indices -> (k, n, Dg) float32 raw generated channels."""
        c = self.codes[idx].float()  # (k, n, Dg)
        return self.lo + c / 255.0 * (self.hi - self.lo)

    def max_error(self) -> torch.Tensor:
        """(Dg,) the largest dequantisation error per channel (half a quantisation step)."""
        return (self.hi - self.lo) / 510.0


@dataclasses.dataclass
class RetrievalBank:
    """The training grasps of a checkpoint's hands and the condition tokens of their training objects."""

    objects: list[str]
    object_condition: torch.Tensor  # (M, n, Dc) float16
    hands: dict[str, HandBank]

    def neighbours(self, hand: str, condition: torch.Tensor, k: int) -> list[int]:
        """Indices (into :attr:`objects`) of the ``k`` training objects of ``hand`` nearest to ``condition``
        ((n, Dc) raw condition tokens), nearest first."""
        hb = self._hand(hand)
        have = torch.unique(hb.object_index)  # (M',) objects with grasps of this hand
        d = (self.object_condition[have].float() - condition.float().cpu()).pow(2).mean(dim=(1, 2))  # (M',)
        order = torch.argsort(d, stable=True)[: int(k)]
        return [int(have[i]) for i in order]

    def draw(
        self, hand: str, condition: torch.Tensor, num: int, k: int, generator: torch.Generator
    ) -> tuple[torch.Tensor, list[str]]:
        """``num`` training grasps of ``hand`` from the ``k`` objects nearest to ``condition`` ((n, Dc) raw).

        Returns
        -------
        gen_raw : Tensor
            (num, n, Dg) raw generated channels; drawn without replacement while the pool lasts (then again),
            the order a permutation from ``generator``.
        neighbours : list of str
            The objects drawn from, nearest first.
        """
        hb = self._hand(hand)
        near = self.neighbours(hand, condition, k)
        pool = torch.nonzero(torch.isin(hb.object_index, torch.as_tensor(near))).flatten()  # (P,)
        reps = -(-int(num) // len(pool))
        perm = torch.cat([torch.randperm(len(pool), generator=generator) for _ in range(reps)])[:num]
        return hb.tokens(pool[perm]), [self.objects[i] for i in near]

    def _hand(self, hand: str) -> HandBank:
        if hand not in self.hands:
            raise UsageError(
                f"sampling.init=retrieval: the checkpoint's retrieval bank has no grasps of hand {hand!r} "
                f"(it has {sorted(self.hands)}); use sampling.init=noise for this hand"
            )
        return self.hands[hand]

    # -- storage -----------------------------------------------------------------------------------------
    def state(self) -> dict:
        d = {
            "objects": list(self.objects),
            "object_condition": self.object_condition.to(torch.float16).contiguous(),
            "hands": {
                h: {"codes": b.codes.contiguous(), "lo": b.lo, "hi": b.hi, "object_index": b.object_index}
                for h, b in sorted(self.hands.items())
            },
        }
        d["sha256"] = _checksum(d)
        return d

    @classmethod
    def from_state(cls, d: dict, where: str = "checkpoint") -> RetrievalBank:
        """Validate and read a :meth:`state` dictionary; errors name ``where`` and the field."""
        try:
            objects = [str(o) for o in d["objects"]]
            cond = d["object_condition"]
            hands = d["hands"]
        except (KeyError, TypeError) as exc:
            raise DataFormatError(f"{where}: field 'retrieval' lacks {exc}") from None
        if d.get("sha256") is not None and _checksum(d) != d["sha256"]:
            raise DataFormatError(
                f"{where}: the retrieval bank's checksum does not match the one stored with it: the file is "
                "corrupted (copy it again)"
            )
        if not isinstance(cond, torch.Tensor) or cond.ndim != 3 or cond.shape[0] != len(objects):
            raise DataFormatError(f"{where}: retrieval.object_condition must be (objects, n, Dc)")
        out = {}
        for h, b in hands.items():
            hb = HandBank(b["codes"], b["lo"].float(), b["hi"].float(), b["object_index"].long())
            if hb.codes.dtype != torch.uint8 or hb.codes.ndim != 3 or len(hb.object_index) != len(hb.codes):
                raise DataFormatError(f"{where}: retrieval.hands.{h} is not an (N, n, Dg) uint8 bank")
            if len(hb.object_index) and not 0 <= int(hb.object_index.min()) <= int(
                hb.object_index.max()
            ) < len(objects):
                raise DataFormatError(f"{where}: retrieval.hands.{h}.object_index is out of range")
            out[h] = hb
        return cls(objects, cond, out)


def _checksum(d: dict) -> str:
    h = hashlib.sha256("|".join(d["objects"]).encode())
    tensors = [("object_condition", d["object_condition"])]
    for name, b in sorted(d["hands"].items()):
        tensors += [(f"{name}.{k}", b[k]) for k in ("codes", "lo", "hi", "object_index")]
    for k, v in tensors:
        v = v.detach().cpu().contiguous()
        h.update(f"{k}|{v.dtype}|{tuple(v.shape)}|".encode())
        h.update(v.view(torch.uint8).numpy().tobytes() if v.numel() else b"")
    return h.hexdigest()


def build_bank(codec, shards_by_hand: dict, condition_of_object) -> RetrievalBank:
    """A bank from token shards.

    Parameters
    ----------
    codec : TokenCodec
        The checkpoint's codec (which channels are generated and which are the condition).
    shards_by_hand : dict
        ``{hand: [(tokens (N, n, D) raw, object_ids list of str), ...]}``.
    condition_of_object : callable
        ``object_id -> (n, Dc)`` raw condition tokens, called once per object id (the first grasp's condition
        channels serve; tokens of one object share them).

    Returns
    -------
    RetrievalBank
    """
    objects: list[str] = []
    index: dict[str, int] = {}
    conds = []
    hands = {}
    for hand, shards in sorted(shards_by_hand.items()):
        gen_parts, idx_parts = [], []
        for tokens, ids in shards:
            if len(ids) != len(tokens):
                raise DataFormatError(
                    f"retrieval bank of {hand}: {len(tokens)} tokens but {len(ids)} object ids"
                )
            for o in ids:
                if o not in index:
                    index[o] = len(objects)
                    objects.append(o)
                    conds.append(condition_of_object(o).float())
            gen_parts.append(tokens[..., codec.gen].float())  # (N, n, Dg)
            idx_parts.append(torch.as_tensor([index[o] for o in ids]))
        if not gen_parts:
            continue
        hands[hand] = HandBank.quantise(torch.cat(gen_parts), torch.cat(idx_parts))
    if not hands:
        raise UsageError("retrieval bank: no token shards given")
    return RetrievalBank(objects, torch.stack(conds).to(torch.float16), hands)


def merge_banks(base: RetrievalBank, new: RetrievalBank | None, keep: list[str]) -> RetrievalBank:
    """The grasps of hands ``keep`` from ``base`` and of every other hand from ``new``.

    How a fine-tuned checkpoint keeps the full bank of the hands it was trained on while its own data (a
    replay subset of those hands and a new hand's grasps) is banked for the new hand only (``intermash adapt``).
    Objects are the union (``base``'s first); an object in both keeps ``base``'s condition tokens.

    Raises
    ------
    UsageError
        A hand of ``keep`` that ``base`` does not hold.
    """
    missing = [h for h in keep if h not in base.hands]
    if missing:
        raise UsageError(
            f"retrieval bank: the bank to keep hands from holds no grasps of {missing} (it has {sorted(base.hands)})"
        )
    objects = list(base.objects)
    conds = [base.object_condition[i] for i in range(len(objects))]
    hands = {h: base.hands[h] for h in keep}
    if new is not None:
        index = {o: i for i, o in enumerate(objects)}
        remap = []
        for o, c in zip(new.objects, new.object_condition):
            if o not in index:
                index[o] = len(objects)
                objects.append(o)
                conds.append(c)
            remap.append(index[o])
        remap_t = torch.as_tensor(remap, dtype=torch.long)  # (M_new,) new object index -> merged index
        for h, hb in new.hands.items():
            if h not in hands:
                hands[h] = HandBank(hb.codes, hb.lo, hb.hi, remap_t[hb.object_index])
    if not hands:
        raise UsageError("retrieval bank: nothing to merge (no hands kept and no new grasps)")
    return RetrievalBank(objects, torch.stack(conds).to(torch.float16), hands)


def bank_from_dataset(codec, dataset) -> RetrievalBank:
    """A bank of every grasp of a :class:`~intermash_core.token_data.TokenDataset` (read with
    ``normalize=False``; its ``raw`` tokens, ``hand_index``, ``hands`` and ``object_ids``)."""
    raw = dataset.raw  # (N, n, D)
    first: dict[str, int] = {}
    for i, o in enumerate(dataset.object_ids):
        first.setdefault(o, i)
    shards = {}
    for h, name in enumerate(dataset.hands):
        sel = torch.nonzero(dataset.hand_index == h).flatten()
        if len(sel):
            shards[name] = [(raw[sel], [dataset.object_ids[i] for i in sel.tolist()])]
    return build_bank(codec, shards, lambda o: codec.condition_of(raw[first[o]]))


def attach_bank(checkpoint, data: list, out, sampling: dict | None = None) -> dict:
    """Write ``out``: the generator of ``checkpoint`` with a retrieval bank of the token folders ``data``.

    The folders must have the checkpoint's token layout and representation (what ``intermash train`` checks
    for ``init_from``). ``sampling`` (SamplingConfig fields) also changes the sampling defaults stored in the
    checkpoint (what ``intermash sample`` uses unless told otherwise), e.g. ``{"init": "retrieval"}``.
    Returns ``{"out", "hands": {hand: grasps}, "objects", "bytes", "sampling"}``.
    """
    from pathlib import Path

    from intermash_core.token_data import TokenDataset

    from .generator import DiTGenerator

    gen = DiTGenerator.from_checkpoint(checkpoint)
    ds = TokenDataset([str(d) for d in data], normalize=False, stats=gen.stats)
    if ds.layout.to_json() != gen.layout.to_json():
        raise DataFormatError(
            f"retrieval-bank: the token layout of {data[0]} differs from {checkpoint}'s; encode the grasps with "
            "the checkpoint's representation config"
        )
    if ds.representation != gen.representation_name:
        raise DataFormatError(
            f"retrieval-bank: {data[0]} holds {ds.representation!r} tokens, {checkpoint} "
            f"{gen.representation_name!r}"
        )
    gen.bank = bank_from_dataset(gen.codec, ds)
    if sampling:
        gen.sampling = gen.sampling.replace(sampling, "retrieval-bank --sampling")
        gen.config["sampling"] = dataclasses.asdict(gen.sampling)
    path = gen.save(out)
    return {
        "out": str(path),
        "hands": {h: len(b.codes) for h, b in gen.bank.hands.items()},
        "objects": len(gen.bank.objects),
        "bytes": Path(path).stat().st_size,
        "sampling": dataclasses.asdict(gen.sampling),
    }
