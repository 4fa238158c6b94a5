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
    """
    if num < 1:
        raise UsageError(f"sample: --num must be >= 1, got {num}")
    s = sampling or gen.sampling
    rep = gen.representation
    hand = create("hands", hand_name, {"dtype": "float32"})
    tpl, zero_shot = hand_template(gen, hand)
    init = s.init
    if init == "retrieval" and gen.bank is None:
        raise UsageError(
            "sampling.init=retrieval: this checkpoint has no retrieval bank (add one with `intermash "
            "retrieval-bank`, or sample with --sampling init=noise)"
        )
    if init == "retrieval" and hand_name not in gen.bank.hands:
        init = "noise"  # a zero-shot hand: no training grasps to start from
    t0 = time.perf_counter()
    conds = torch.stack([rep.condition_tokens(objects[o], 1.0).float() for o in object_ids])  # (K, n, Dc)
    t_cond = time.perf_counter() - t0
    guidance = None
    fields = None
    if s.guidance:
        pcfg = guidance_physics(gen, s)
        fields = SdfBank(objects, object_ids, pcfg.sdf_resolution)
        phys = PhysicsLoss(rep, pcfg)
        tc = centres(rep, gen.codec.template_tokens(tpl[None]), "hand")  # (1, n, 3)
    toks = []
    neighbours = {}
    t1 = time.perf_counter()
    for a in range(0, len(object_ids), batch_objects):
        ids = object_ids[a : a + batch_objects]
        part = []
        for k, oid in enumerate(ids):
            g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, a + k]).generate_state(1)[0]))
            if s.guidance:
                sdf = fields.stack([oid] * num, dtype=torch.float64)

                def guidance(raw, _sdf=sdf):
                    return phys(raw.double(), _sdf, tc.expand(raw.shape[0], -1, -1).double()).float()

            start = None
            if init == "retrieval":
                start, neighbours[oid] = gen.bank.draw(hand_name, conds[a + k], num, s.init_neighbours, g)
                start = start[None]  # (1, num, n, Dg)
            part.append(
                gen.sample(
                    conds[a + k : a + k + 1], tpl, num, g, sampling=s, guidance_loss=guidance, init=start
                )[0]
            )
        toks += part
        if progress is not None:
            progress(min(len(object_ids), a + batch_objects), len(object_ids))
    tokens = torch.cat(toks)  # (K num, n, D)
    t_sample = time.perf_counter() - t1
    ik_opts = {**DEFAULT_IK, **dict(ik_config or {})}
    ik = create("ik_solvers", "patch", ik_opts)
    t2 = time.perf_counter()
    ids_rep = [o for o in object_ids for _ in range(num)]
    meta = {
        "source": "intermash sample",
        "objects": objects.reference(),
        "zero_shot": zero_shot,
        "checkpoint_hands": gen.hands,
        "seed": seed,
        "sampling": dataclasses.asdict(s),
        "init": init,
        "ik": ik_opts,
    }
    grasps = ik.solve(hand, rep, tokens.double(), ids_rep, np.ones(len(ids_rep)), meta, objects=objects)
    t_ik = time.perf_counter() - t2
    secs = {
        "condition": t_cond,
        "sample": t_sample,
        "ik": t_ik,
        "per_grasp": (t_sample + t_ik) / len(ids_rep),
    }
    return SampleResult(grasps, tokens, zero_shot, secs, init, neighbours)
