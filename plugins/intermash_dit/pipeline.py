"""From a checkpoint to grasps: condition tokens -> samples -> IK -> a grasp file (``intermash sample``).

Works for any registered hand: a hand the checkpoint was trained on uses its stored template tokens; any other
hand is described by template tokens computed on the spot (zero-shot), which the result says.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch

from intermash_core import GraspBatch, create
from intermash_core.errors import UsageError
from intermash_core.geometry.sdf_grid import SdfBank

from .generator import DiTGenerator, SamplingConfig, centres
from .physics import PhysicsConfig, PhysicsLoss

__all__ = ["DEFAULT_IK", "SampleResult", "sample_grasps", "hand_template", "guidance_physics"]

#: The ``patch`` IK options :func:`sample_grasps` (and ``intermash sample``) use unless told otherwise: the IK's
#: object-aware phase on (40 more steps pushing hand points out of the object, weight 30; docs/ik.md). Measured on
#: the shipped checkpoint (docs/generator.md, "Object-aware IK"): allegro 5.3 % -> 26.8 % `dro` success, 704
#: grasps. ``ik_config={"penetration": 0}`` (``--ik penetration=0``) gives the plain fit.
DEFAULT_IK: dict = {"penetration": 30.0}


@dataclasses.dataclass
class SampleResult:
    """Sampled grasps (IK applied) and what it took."""

    grasps: GraspBatch
    tokens: torch.Tensor  # (N, n, D) the sampled raw tokens, object-major
    zero_shot: bool
    seconds: dict
    init: str = "noise"  # how the samples started: "noise" or "retrieval" (see .retrieval)
    neighbours: dict = dataclasses.field(
        default_factory=dict
    )  # retrieval: object id -> training objects used


def guidance_physics(gen: DiTGenerator, sampling: SamplingConfig) -> PhysicsConfig:
    """The guidance loss's weights: the checkpoint's ``guidance_physics`` with ``sampling.guidance_weights`` over it."""
    from intermash_core.errors import ConfigError

    merged = {**(gen.config.get("guidance_physics") or {}), **dict(sampling.guidance_weights or {})}
    try:
        return PhysicsConfig(**merged)
    except TypeError:
        known = sorted(f.name for f in dataclasses.fields(PhysicsConfig))
        bad = sorted(set(merged) - set(known))
        raise ConfigError(f"sampling.guidance_weights: unknown keys {bad}; known: {known}") from None


def hand_template(gen: DiTGenerator, hand) -> tuple[torch.Tensor, bool]:
    """``((n, Dt) raw template tokens, zero_shot)``: stored for training hands, computed for others."""
    if hand.name in gen.templates:
        return gen.templates[hand.name].float(), False
    return gen.representation.template_tokens(hand.to(dtype="float64")).float(), True


def sample_grasps(
    gen: DiTGenerator,
    hand_name: str,
    objects,
    object_ids: list[str],
    num: int,
    seed: int = 0,
    sampling: SamplingConfig | None = None,
    ik_config=None,
    batch_objects: int = 8,
    progress=None,
) -> SampleResult:
    """``num`` grasps of ``hand_name`` per object (sampled, then solved by the ``patch`` IK solver).

    Deterministic for a given ``seed``: object ``k`` draws from a generator seeded with ``(seed, k)``.
    ``ik_config`` is merged over :data:`DEFAULT_IK` (pass ``{"penetration": 0}`` for the plain fit).

    With ``sampling.init = "retrieval"`` the samples of each object start from training grasps of the
    ``sampling.init_neighbours`` nearest training objects (:mod:`.retrieval`); a hand the checkpoint's bank holds
    no grasps of (a zero-shot hand) starts from noise instead, which ``SampleResult.init`` and the grasps'
    metadata record.

    The steps: the start (:func:`_initialisation`), the objects' condition tokens, the tokens
    (:func:`_sample_tokens`), then the IK (:func:`_solve`).
    """
    if num < 1:
        raise UsageError(f"sample: --num must be >= 1, got {num}")
    s = sampling or gen.sampling
    hand = create("hands", hand_name, {"dtype": "float32"})
    tpl, zero_shot = hand_template(gen, hand)
    init = _initialisation(gen, hand_name, s)
    t0 = time.perf_counter()
    conds = torch.stack(
        [gen.representation.condition_tokens(objects[o], 1.0).float() for o in object_ids]
    )  # (K, n, Dc)
    t_cond = time.perf_counter() - t0
    t1 = time.perf_counter()
    tokens, neighbours = _sample_tokens(
        gen, hand_name, objects, object_ids, conds, tpl, num, seed, s, init, batch_objects, progress
    )  # (K num, n, D)
    t_sample = time.perf_counter() - t1
    meta = {
        "source": "intermash sample",
        "objects": objects.reference(),
        "zero_shot": zero_shot,
        "checkpoint_hands": gen.hands,
        "seed": seed,
        "sampling": dataclasses.asdict(s),
        "init": init,
    }
    t2 = time.perf_counter()
    grasps = _solve(gen, hand, objects, object_ids, num, tokens, ik_config, meta)
    t_ik = time.perf_counter() - t2
    secs = {
        "condition": t_cond,
        "sample": t_sample,
        "ik": t_ik,
        "per_grasp": (t_sample + t_ik) / len(grasps),
    }
    return SampleResult(grasps, tokens, zero_shot, secs, init, neighbours)


def _initialisation(gen: DiTGenerator, hand_name: str, s: SamplingConfig) -> str:
    """The start the samples take: ``s.init``, except ``noise`` for a hand the retrieval bank has no grasps of;
    a usage error for ``retrieval`` with a checkpoint that has no bank."""
    if s.init in ("retrieval", "bank") and gen.bank is None:
        raise UsageError(
            f"sampling.init={s.init}: this checkpoint has no retrieval bank (add one with `intermash "
            "retrieval-bank`, or sample with --sampling init=noise)"
        )
    if s.init == "bank" and hand_name not in gen.bank.hands:
        raise UsageError(
            f"sampling.init=bank: the checkpoint's retrieval bank has no grasps of {hand_name!r} (it holds "
            f"{sorted(gen.bank.hands)}); the bank floor exists only for a hand trained on"
        )
    if s.init == "retrieval" and hand_name not in gen.bank.hands:
        return "noise"  # a zero-shot hand: no training grasps to start from
    return s.init


def _physics_guidance(gen: DiTGenerator, s: SamplingConfig, objects, object_ids, tpl: torch.Tensor):
    """``guidance(oid, num)``: the physics-guidance loss on object ``oid`` for ``num`` samples (a callable of
    raw tokens), or ``None`` when ``s.guidance`` is off."""
    if not s.guidance:
        return None
    rep = gen.representation
    pcfg = guidance_physics(gen, s)
    fields = SdfBank(objects, object_ids, pcfg.sdf_resolution)
    phys = PhysicsLoss(rep, pcfg)
    tc = centres(rep, gen.codec.template_tokens(tpl[None]), "hand")  # (1, n, 3)

    def for_object(oid: str, num: int):
        sdf = fields.stack([oid] * num, dtype=torch.float64)

        def guidance(raw):
            return phys(raw.double(), sdf, tc.expand(raw.shape[0], -1, -1).double()).float()

        return guidance

    return for_object


def _sample_tokens(
    gen, hand_name, objects, object_ids, conds, tpl, num, seed, s, init, batch_objects, progress
):
    """``(tokens (K num, n, D) raw, neighbours {oid: training objects drawn from})``: ``num`` samples per object,
    object ``k`` from its own generator seeded with ``(seed, k)``; progress after every ``batch_objects``."""
    guidance = None if s.init == "bank" else _physics_guidance(gen, s, objects, object_ids, tpl)
    toks, neighbours = [], {}
    for a in range(0, len(object_ids), batch_objects):
        for k, oid in enumerate(object_ids[a : a + batch_objects]):
            g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, a + k]).generate_state(1)[0]))
            start = None
            if init in ("retrieval", "bank"):
                start, neighbours[oid] = gen.bank.draw(hand_name, conds[a + k], num, s.init_neighbours, g)
                start = start[None]  # (1, num, n, Dg)
            loss = None if guidance is None else guidance(oid, num)
            toks.append(
                gen.sample(conds[a + k : a + k + 1], tpl, num, g, sampling=s, guidance_loss=loss, init=start)[
                    0
                ]
            )  # (num, n, D)
        if progress is not None:
            progress(min(len(object_ids), a + batch_objects), len(object_ids))
    return torch.cat(toks), neighbours


def _solve(gen: DiTGenerator, hand, objects, object_ids, num: int, tokens, ik_config, meta: dict):
    """The grasps of ``tokens`` (K num, n, D) by the ``patch`` IK (``ik_config`` over :data:`DEFAULT_IK`,
    recorded in ``meta["ik"]``). Returns a :class:`GraspBatch` of K num grasps."""
    ik_opts = {**DEFAULT_IK, **dict(ik_config or {})}
    ik = create("ik_solvers", "patch", ik_opts)
    ids_rep = [o for o in object_ids for _ in range(num)]
    meta = {**meta, "ik": ik_opts}
    return ik.solve(
        hand, gen.representation, tokens.double(), ids_rep, np.ones(len(ids_rep)), meta, objects=objects
    )
