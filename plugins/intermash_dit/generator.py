"""The ``dit`` generator: a trained :class:`~.model.GraspDiT` with its layout, statistics, hands and templates.

Checkpoint format (``torch.save`` of plain containers and tensors, read with ``weights_only=True``, so loading
runs no code)::

    {"format": "intermash.dit", "version": 1,
     "config": {...}          # the resolved training config (model, diffusion, sampling, physics)
     "layout": {...}          # TokenLayout.to_json() (anchor positions included)
     "stats": {"mean", "std", "count"},
     "hands": [names],        # the hand vocabulary (sorted names)
     "templates": {hand: (n, Dt) tensor},    # raw template tokens of the training hands
     "representation": name, "representation_config": {...},
     "weights": state_dict,   # the EMA weights of the denoiser
     "weights_sha256": hex,   # over the weights' names, dtypes, shapes and bytes (checked on load)
     "train": {"step", ...},
     "retrieval": {...}}      # optional: the training grasps for retrieval-seeded sampling (.retrieval)

Loading checks the format, version and fields, the weights' checksum (when the file has one; checkpoints written
before it was added have none), that every weight is finite, and that the weights fit the model, and raises one
:class:`DataFormatError` naming the file and what is wrong.

A Lightning checkpoint (``*.ckpt`` of ``intermash train``) carries the same dictionary under ``"intermash"``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import torch

from intermash_core.errors import ConfigError, DataFormatError
from intermash_core.interfaces import Generator, TokenLayout
from intermash_core.tokens import TokenStats

from .diffusion import (
    DDIMScheduler,
    DDPMScheduler,
    DiffusionConfig,
    Guidance,
    NoiseSchedule,
    classifier_free,
    sample,
)
from .model import PRESETS, Context, DiTConfig, GraspDiT
from .retrieval import RetrievalBank

__all__ = [
    "FORMAT",
    "TokenCodec",
    "SamplingConfig",
    "DiTGenerator",
    "read_checkpoint",
    "weights_checksum",
    "denoiser",
]

FORMAT, VERSION = "intermash.dit", 1


@dataclasses.dataclass
class SamplingConfig:
    """How the generator samples (stored in the checkpoint; every field can be overridden at sampling time)."""

    sampler: Literal["ddim", "ddpm"] = "ddim"
    steps: int = 50  # reverse steps (ddim); ddpm uses every training step when steps <= 0
    eta: float = 0.0  # ddim stochasticity
    guidance: bool = False  # physics-guided sampling
    guidance_scale: float = 1.0  # posterior: s; normalized: the step length factor k
    guidance_t_min: int = 0
    guidance_t_max: int = 400  # guidance acts at low-noise steps only
    # posterior: mean - s Sigma_t grad; normalized: DGA's fixed-length step
    guidance_mode: Literal["posterior", "normalized"] = "posterior"
    # normalized: the gradient w.r.t. x0_hat (cheap) or x_t (through the network)
    guidance_grad: Literal["x0", "x_t"] = "x0"
    cfg_scale: float = (
        1.0  # classifier-free guidance weight on the object (1: conditional only; 0: no object)
    )
    guidance_weights: dict = dataclasses.field(default_factory=dict)  # PhysicsConfig overrides for guidance
    # retrieval: start from the nearest training objects' grasps (SDEdit); bank: return those very grasps, not
    # denoised (the floor retrieval-seeded sampling must beat; no network call)
    init: Literal["noise", "retrieval", "bank"] = "noise"
    init_t: int = 300  # retrieval: the timestep the retrieved grasps are noised to
    init_neighbours: int = 3  # retrieval: how many nearest training objects the grasps are drawn from

    def validate(self, where: str = "sampling") -> SamplingConfig:
        """Raise a :class:`ConfigError` naming the first bad field (``where.field``); returns ``self``.

        The ``Literal`` fields (``sampler``, ``guidance_mode``, ``guidance_grad``, ``init``) are checked by the
        core's :func:`~intermash_core.config.check_choices`; the ranges here.
        """
        from intermash_core.config import check_choices

        check_choices(self, where)
        checks = [
            ("steps", self.steps >= 1 or self.sampler == "ddpm" and self.steps == 0,
             "must be >= 1 (ddpm: 0 runs every training step)"),
            ("eta", self.eta >= 0, "must be >= 0"),
            ("guidance_t_min", 0 <= self.guidance_t_min <= self.guidance_t_max,
             "must satisfy 0 <= guidance_t_min <= guidance_t_max"),
            ("cfg_scale", self.cfg_scale >= 0, "must be >= 0 (1: conditional only)"),
            ("init_t", self.init_t >= 0, "must be >= 0 (a training timestep)"),
            ("init_neighbours", self.init_neighbours >= 1, "must be >= 1"),
        ]  # fmt: skip
        for key, ok, why in checks:
            if not ok:
                raise ConfigError(f"{where}.{key} = {getattr(self, key)!r} {why}")
        return self

    def replace(self, overrides: dict, where: str = "sampling") -> SamplingConfig:
        """A validated copy with ``overrides`` (field -> value; ``guidance_weights.KEY`` sets one entry of that
        dict); unknown fields are refused, listing the known."""
        known = [f.name for f in dataclasses.fields(self)]
        overrides = dict(overrides)
        for key in [k for k in overrides if k.startswith("guidance_weights.")]:
            weights = dict(overrides.get("guidance_weights", self.guidance_weights))
            weights[key.split(".", 1)[1]] = overrides.pop(key)
            overrides["guidance_weights"] = weights
        bad = sorted(set(overrides) - set(known))
        if bad:
            raise ConfigError(f"{where}: unknown keys {bad}; known: {known}")
        from intermash_core.config import typed_replace

        weights = overrides.pop("guidance_weights", self.guidance_weights)
        if not isinstance(weights, dict):
            raise ConfigError(
                f"{where}.guidance_weights must be a mapping of loss names to weights, got {weights!r}"
            )
        out = typed_replace(self, overrides, where)  # typed: "5" becomes 5, "abc" for an int is refused
        return dataclasses.replace(out, guidance_weights=dict(weights)).validate(where)


def denoiser(model: GraspDiT, context: Context, null_context: Context | None = None, cfg_scale: float = 1.0):
    """The network bound to its condition as ``model_fn(x_t, t)`` for :mod:`.diffusion`.

    With ``cfg_scale != 1`` (and ``null_context``, the same condition with the object dropped) the output is the
    classifier-free combination :func:`~.diffusion.classifier_free`; both halves run as one batch.
    """
    if cfg_scale == 1.0:
        return lambda x_t, t, x_self=None: model(x_t, t, context, x_self)
    if null_context is None:
        raise ValueError("cfg_scale != 1 needs the null-object context")
    if cfg_scale == 0.0:  # the unconditional model alone
        return lambda x_t, t, x_self=None: model(x_t, t, null_context, x_self)
    both = None

    def fn(x_t, t, x_self=None):
        nonlocal both
        b = x_t.shape[0]
        if both is None:
            both = Context.cat([context.expand(b), null_context.expand(b)])
        t = torch.as_tensor(t, device=x_t.device)
        t = t.expand(b) if t.ndim == 0 else t
        xs = None if x_self is None else torch.cat([x_self, x_self])
        out = model(torch.cat([x_t, x_t]), torch.cat([t, t]), both, xs)  # (2 B, ...)
        return classifier_free(out[:b], out[b:], cfg_scale)

    return fn


class TokenCodec:
    """Raw full tokens <-> the network's normalised packed inputs, from a layout and channel statistics
    (pooled per channel, or per anchor and channel: :class:`~intermash_core.tokens.TokenStats`).

    ``x`` (…, n, Dg): the generated groups; ``cond`` (…, n, Dc): the condition groups; ``template`` (…, n, Dt):
    the template groups (a subset of the generated channels, normalised with the same statistics).
    """

    def __init__(self, layout: TokenLayout, stats: TokenStats):
        self.layout = layout
        self.stats = stats
        self.gen = torch.as_tensor(layout.indices("generated"), dtype=torch.long)
        self.cond = torch.as_tensor(layout.indices("condition"), dtype=torch.long)
        self.tpl = torch.as_tensor([i for g in layout.template_groups() for i in range(g.start, g.stop)])
        self.mean = torch.as_tensor(stats.mean, dtype=torch.float64)  # (D,) pooled or (n, D) per anchor
        self.std = torch.as_tensor(stats.std, dtype=torch.float64)
        if self.mean.shape[-1] != layout.dim:
            raise DataFormatError(f"statistics have {self.mean.shape[-1]} channels, the layout {layout.dim}")
        if self.mean.ndim == 2 and self.mean.shape[0] != layout.n_tokens:
            raise DataFormatError(
                f"per-token statistics have {self.mean.shape[0]} tokens, the layout {layout.n_tokens}"
            )

    def _ms(self, idx, like):
        """Mean and std of channels ``idx``: (k,) pooled or (n, k) per token, in ``like``'s dtype and device."""
        return self.mean[..., idx].to(like), self.std[..., idx].to(like)

    def encode_x(self, tokens: torch.Tensor) -> torch.Tensor:
        """(…, n, D) raw -> (…, n, Dg) normalised generated features."""
        m, s = self._ms(self.gen, tokens)
        return (tokens[..., self.gen.to(tokens.device)] - m) / s

    def encode_gen(self, gen_raw: torch.Tensor) -> torch.Tensor:
        """(…, n, Dg) raw generated channels -> normalised (what :meth:`encode_x` gives of full tokens)."""
        m, s = self._ms(self.gen, gen_raw)
        return (gen_raw - m) / s

    def encode_cond(self, cond_raw: torch.Tensor) -> torch.Tensor:
        """(…, n, Dc) raw condition features -> normalised."""
        m, s = self._ms(self.cond, cond_raw)
        return (cond_raw - m) / s

    def decode_cond(self, cond_norm: torch.Tensor) -> torch.Tensor:
        """(…, n, Dc) normalised condition features -> raw (the inverse of :meth:`encode_cond`)."""
        m, s = self._ms(self.cond, cond_norm)
        return cond_norm * s + m

    def condition_of(self, tokens: torch.Tensor) -> torch.Tensor:
        """(…, n, D) raw tokens -> (…, n, Dc) raw condition features."""
        return tokens[..., self.cond.to(tokens.device)]

    def encode_template(self, tpl_raw: torch.Tensor) -> torch.Tensor:
        """(…, n, Dt) raw template tokens -> normalised."""
        m, s = self._ms(self.tpl, tpl_raw)
        return (tpl_raw - m) / s

    def decode(self, x: torch.Tensor, cond_raw: torch.Tensor) -> torch.Tensor:
        """Normalised generated (…, n, Dg) and raw condition (…, n, Dc) -> raw full tokens (…, n, D)."""
        m, s = self._ms(self.gen, x)
        out = x.new_zeros(*x.shape[:-1], self.layout.dim)
        out[..., self.gen.to(x.device)] = x * s + m
        out[..., self.cond.to(x.device)] = cond_raw.to(x)
        return out

    def template_tokens(self, tpl_raw: torch.Tensor) -> torch.Tensor:
        """(…, n, Dt) raw template -> (…, n, D) raw full tokens with only the template channels set."""
        out = tpl_raw.new_zeros(*tpl_raw.shape[:-1], self.layout.dim)
        out[..., self.tpl.to(tpl_raw.device)] = tpl_raw
        return out


def model_config(cfg: dict) -> DiTConfig:
    """The denoiser config of a training config: the preset with ``model`` overrides applied."""
    preset = cfg.get("preset", "cpu")
    if preset not in PRESETS:
        raise DataFormatError(f"model preset {preset!r} is not one of {sorted(PRESETS)}")
    over = dict(cfg.get("model") or {})
    known = {f.name for f in dataclasses.fields(DiTConfig)}
    bad = sorted(set(over) - known)
    if bad:
        raise DataFormatError(f"model: unknown keys {bad}; known: {sorted(known)}")
    from intermash_core.config import typed_replace

    try:  # typed: "4" becomes 4, "two" for an int field is refused
        out = typed_replace(PRESETS[preset], over, "model")
    except ConfigError as exc:
        raise DataFormatError(str(exc)) from None
    problems = model_problems(out)
    if problems:
        raise DataFormatError(f"model (preset {preset!r} with {over}): {'; '.join(problems)}")
    return out


def model_problems(c: DiTConfig) -> list[str]:
    """What makes ``c`` unbuildable, one ``"key ... got value"`` string each (empty: none).

    The sizes :class:`GraspDiT` needs, checked before training starts so that a bad value is a config error
    naming the key, not a traceback from the network's constructor.
    """
    out = [
        f"{key} {why}, got {getattr(c, key)!r}"
        for key, ok, why in (
            ("hidden", c.hidden >= 1, "must be >= 1"),
            ("depth", c.depth >= 1, "must be >= 1"),
            ("heads", c.heads >= 1, "must be >= 1"),
            ("mlp_ratio", c.mlp_ratio > 0, "must be > 0"),
            ("cond_layers", c.cond_layers >= 0, "must be >= 0 (0: no condition encoder)"),
            ("dropout", 0 <= c.dropout < 1, "must be in [0, 1)"),
            ("rope_scale", c.rope_scale > 0, "must be > 0"),
            ("rope_base", c.rope_base > 1, "must be > 1"),
            ("nea_k", c.nea_k >= 1, "must be >= 1"),
            ("nea_graphs", c.nea_graphs >= 1, "must be >= 1"),
        )
        if not ok
    ]
    if not out and c.hidden % c.heads:
        out.append(f"hidden = {c.hidden} is not divisible by heads = {c.heads}")
    elif not out and c.rope and (c.hidden // c.heads) % 6:
        out.append(
            f"rope needs hidden / heads divisible by 6 (3 axes x rotary pairs); hidden = {c.hidden}, "
            f"heads = {c.heads} give {c.hidden // c.heads}"
        )
    return out


def centres(rep, tokens: torch.Tensor, side: str, resolution: int = 16) -> torch.Tensor:
    """(…, n, D) raw tokens -> (…, n, 3) decoded patch centres of the ``"hand"`` or ``"object"`` side."""
    with torch.no_grad():
        dec = rep.decode(tokens.double(), resolution=resolution)
        pts = dec.hand_points if side == "hand" else dec.object_points
        return pts.mean(-2).to(tokens.dtype)


def weights_checksum(weights: dict) -> str:
    """SHA-256 over a state dict's names, dtypes, shapes and bytes, in sorted name order."""
    import hashlib

    h = hashlib.sha256()
    for k in sorted(weights):
        v = weights[k].detach().cpu().contiguous()
        h.update(f"{k}|{v.dtype}|{tuple(v.shape)}|".encode())
        h.update(v.view(torch.uint8).numpy().tobytes() if v.numel() else b"")
    return h.hexdigest()


def read_checkpoint(path: str | Path) -> dict:
    """The generator dictionary of a compact or Lightning checkpoint (see the module docstring), validated."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"checkpoint {str(path)!r} does not exist")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise DataFormatError(
            f"{path}: not a readable checkpoint ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})"
        ) from None
    if isinstance(obj, dict) and "intermash" in obj and isinstance(obj["intermash"], dict):
        obj = obj["intermash"]
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        got = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise DataFormatError(
            f"{path}: field 'format' is {got!r}, expected {FORMAT!r} (not an intermash DiT)"
        )
    if obj.get("version") != VERSION:
        raise DataFormatError(
            f"{path}: field 'version' is {obj.get('version')!r}; this intermash reads {VERSION}"
        )
    for key in ("config", "layout", "stats", "hands", "templates", "representation", "weights"):
        if key not in obj:
            raise DataFormatError(f"{path}: field {key!r} is missing")
    w = obj["weights"]
    if not isinstance(w, dict) or not all(isinstance(v, torch.Tensor) for v in w.values()):
        raise DataFormatError(f"{path}: field 'weights' is not a state dict of tensors")
    want = obj.get("weights_sha256")
    if want is not None and weights_checksum(w) != want:
        raise DataFormatError(
            f"{path}: the weights' checksum does not match the one stored with them: the file is corrupted "
            f"(copy it again, or use another checkpoint)"
        )
    bad = [k for k, v in w.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise DataFormatError(
            f"{path}: weights {bad[:4]} hold non-finite values (NaN or inf): the checkpoint is unusable"
        )
    return obj


class DiTGenerator(Generator):
    """The conditional DiT behind the :class:`~intermash_core.interfaces.Generator` interface.

    Parameters
    ----------
    layout : TokenLayout
    stats : TokenStats
        Channel statistics of the training tokens (raw <-> normalised).
    config : dict
        Training config as a plain dict (``preset``, ``model``, ``diffusion``, ``sampling``, ``guidance_physics``).
    hands, templates
        The hand vocabulary and its raw template tokens ``{hand: (n, Dt)}``.
    representation, representation_config
        The registered representation the tokens belong to (for decoding, physics and NEA centres).
    weights : dict, optional
        Denoiser state dict (EMA weights); default: the deterministic initialisation (an untrained model).
    """

    name = "dit"

    def __init__(
        self,
        layout: TokenLayout,
        stats: TokenStats,
        config: dict,
        hands: list[str] | None = None,
        templates: dict[str, torch.Tensor] | None = None,
        representation: str = "intermash",
        representation_config: dict | None = None,
        weights: dict | None = None,
        train: dict | None = None,
        bank: RetrievalBank | None = None,
    ):
        self._layout = layout
        self.stats = stats
        self.config = dict(config)
        self._hands = list(hands or [])
        self.templates = dict(templates or {})
        self.representation_name = representation
        self.representation_config = dict(representation_config or {})
        self.train_info = dict(train or {})
        self.bank = bank  # the training grasps for sampling.init = "retrieval" (optional)
        self.codec = TokenCodec(layout, stats)
        if bank is not None:
            n, dg, dc = layout.n_tokens, len(self.codec.gen), len(self.codec.cond)
            bad = [h for h, b in bank.hands.items() if tuple(b.codes.shape[1:]) != (n, dg)]
            if bad or tuple(bank.object_condition.shape[1:]) != (n, dc):
                raise DataFormatError(
                    f"the retrieval bank does not fit the token layout ({n} tokens, {dg} generated and {dc} "
                    f"condition channels){f': hands {bad}' if bad else ''}"
                )
        self.model = GraspDiT(layout, model_config(self.config), generator=torch.Generator().manual_seed(0))
        if weights is not None:
            missing, unexpected = self.model.load_state_dict(weights, strict=False)
            if missing or unexpected:
                raise DataFormatError(
                    f"checkpoint weights do not fit the model: missing {list(missing)[:4]}, unexpected "
                    f"{list(unexpected)[:4]}"
                )
        self.model.eval()
        self.schedule = NoiseSchedule(DiffusionConfig(**(self.config.get("diffusion") or {})))
        self.sampling = SamplingConfig(**(self.config.get("sampling") or {}))
        self._rep = None
        self.device = torch.device("cpu")

    # -- interface ----------------------------------------------------------------------------------------
    @property
    def layout(self) -> TokenLayout:
        return self._layout

    @property
    def hands(self) -> list[str]:
        return list(self._hands)

    @property
    def training_preset(self) -> str | None:
        return self.config.get("preset")

    @property
    def retrieval_hands(self) -> list[str]:
        return sorted(self.bank.hands) if self.bank is not None else []

    @property
    def sampling_defaults(self) -> dict:
        return dataclasses.asdict(self.sampling)

    @property
    def representation(self):
        if self._rep is None:
            from intermash_core import create

            self._rep = create(
                "representations", self.representation_name, self.representation_config or None
            )
        return self._rep

    def to(self, device) -> DiTGenerator:
        self.device = torch.device(device)
        self.model.to(self.device)
        self.schedule = self.schedule.to(self.device)
        return self

    def scheduler(self, sampling: SamplingConfig | None = None):
        s = sampling or self.sampling
        if s.sampler == "ddpm":
            sch = DDPMScheduler(self.schedule)
            sch.set_timesteps(s.steps if s.steps > 0 else self.schedule.num_train_timesteps)
        elif s.sampler == "ddim":
            sch = DDIMScheduler(self.schedule, eta=s.eta)
            sch.set_timesteps(s.steps)
        else:
            raise DataFormatError(f"sampling.sampler must be ddim or ddpm, got {s.sampler!r}")
        return sch

    def sample(
        self,
        condition: torch.Tensor,
        hand_condition: torch.Tensor,
        num_samples: int,
        generator: torch.Generator | None = None,
        *,
        sampling: SamplingConfig | None = None,
        guidance_loss=None,
        init: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """See :meth:`Generator.sample`. ``guidance_loss(raw_tokens (B S, n, D)) -> (B S,)`` switches
        physics-guided sampling on (with ``sampling.guidance_*``); :meth:`sample_grasps` builds it.

        ``init`` (B, S, n, Dg) raw generated channels (:attr:`TokenCodec.gen`; e.g. a
        :class:`~.retrieval.RetrievalBank` draw): each sample starts from these, noised to ``sampling.init_t``
        (SDEdit, :func:`~.diffusion.sample`). With ``sampling.init = "bank"`` the samples are ``init`` itself, on
        ``condition``'s channels: no noise, no network call (the floor retrieval-seeded sampling must beat)."""
        s = sampling or self.sampling
        if s.init == "bank":
            if init is None:
                raise ValueError("sampling.init = 'bank' needs init (the retrieval bank's draw)")
            B, n = condition.shape[:2]
            if tuple(init.shape[:3]) != (B, num_samples, n):
                raise ValueError(
                    f"init has shape {tuple(init.shape)}; expected ({B}, {num_samples}, {n}, Dg)"
                )
            x = self.codec.encode_gen(init.to(self.device, torch.float32).reshape(B * num_samples, n, -1))
            cond_rep = condition.to(self.device, torch.float32).repeat_interleave(num_samples, dim=0)
            return self.codec.decode(x, cond_rep).reshape(B, num_samples, n, self.layout.dim)  # (B, S, n, D)
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        dev = self.device
        cond_raw = condition.to(dev, torch.float32)  # (B, n, Dc)
        B, n = cond_raw.shape[:2]
        tpl = hand_condition.to(dev, torch.float32)
        if tpl.ndim == 2:
            tpl = tpl[None].expand(B, -1, -1)  # (B, n, Dt)
        rep = self.representation
        nea = None
        if self.model.cfg.nea:
            cond_full = self.codec.decode(torch.zeros(B, n, len(self.codec.gen), device=dev), cond_raw)
            nea = [centres(rep, self.codec.template_tokens(tpl), "hand"), centres(rep, cond_full, "object")]
        null = None
        with torch.no_grad():
            cond_n, tpl_n = self.codec.encode_cond(cond_raw), self.codec.encode_template(tpl)
            ctx = self.model.encode_condition(cond_n, tpl_n, nea).expand(B * num_samples)
            if s.cfg_scale != 1.0:
                if not self.model.cfg.null_object:
                    raise DataFormatError(
                        f"sampling.cfg_scale = {s.cfg_scale} needs a model trained with a null object "
                        "(model.null_object=true and cond_dropout > 0); this checkpoint has none: use cfg_scale=1"
                    )
                null = self.model.encode_condition(cond_n, tpl_n, nea, drop_object=True).expand(
                    B * num_samples
                )
        cond_rep = cond_raw.repeat_interleave(num_samples, dim=0)  # (B S, n, Dc)
        model_fn = denoiser(self.model, ctx, null, s.cfg_scale)

        guidance = None
        if guidance_loss is not None and s.guidance:
            guidance = Guidance(
                lambda x0, t: guidance_loss(self.codec.decode(x0, cond_rep)),
                s.guidance_scale,
                s.guidance_t_min,
                s.guidance_t_max,
                mode=s.guidance_mode,
                grad=s.guidance_grad,
            )
        shape = (B * num_samples, n, len(self.codec.gen))
        x_start = None
        if init is not None:
            if tuple(init.shape) != (B, num_samples, *shape[1:]):
                raise ValueError(
                    f"init has shape {tuple(init.shape)}; expected {(B, num_samples, *shape[1:])}"
                )
            x_start = self.codec.encode_gen(init.to(dev, torch.float32).reshape(shape))  # (B S, n, Dg)
        scheduler = self.scheduler(s)
        T = self.schedule.num_train_timesteps
        if init is not None and s.init_t >= T:
            raise ConfigError(f"sampling.init_t = {s.init_t} must be below the {T} training timesteps")
        if init is not None and int(scheduler.timesteps.min()) > s.init_t:
            raise ConfigError(
                f"sampling.init_t = {s.init_t} is below every sampling timestep (the lowest of the {s.steps} "
                f"{s.sampler} steps is {int(scheduler.timesteps.min())}): raise init_t or the number of steps"
            )
        x = sample(
            model_fn, shape, scheduler, gen, guidance, device=dev,
            self_condition=self.model.cfg.self_condition, x_start=x_start,
            t_start=s.init_t if init is not None else None,
        )  # fmt: skip
        return self.codec.decode(x, cond_rep).reshape(B, num_samples, n, self.layout.dim)

    # -- checkpoints --------------------------------------------------------------------------------------
    def state(self) -> dict:
        """The checkpoint dictionary (module docstring)."""
        weights = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        return {
            "format": FORMAT,
            "version": VERSION,
            "config": self.config,
            "layout": self.layout.to_json(),
            "stats": dataclasses.asdict(self.stats),
            "hands": self.hands,
            "templates": {h: t.float().cpu().contiguous() for h, t in self.templates.items()},
            "representation": self.representation_name,
            "representation_config": self.representation_config,
            "weights": weights,
            "weights_sha256": weights_checksum(weights),
            "train": self.train_info,
            **({"retrieval": self.bank.state()} if self.bank is not None else {}),
        }

    def save(self, path: str | Path) -> Path:
        import io

        from intermash_core.files import atomic_write_bytes

        buf = io.BytesIO()
        torch.save(self.state(), buf)
        return atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def from_state(cls, d: dict) -> DiTGenerator:
        return cls(
            TokenLayout.from_json(d["layout"]),
            TokenStats(**d["stats"]),
            d["config"],
            d["hands"],
            d["templates"],
            d["representation"],
            d.get("representation_config"),
            d["weights"],
            d.get("train"),
            RetrievalBank.from_state(d["retrieval"]) if d.get("retrieval") is not None else None,
        )

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> DiTGenerator:
        d = read_checkpoint(path)
        try:
            return cls.from_state(d)
        except DataFormatError as exc:
            raise DataFormatError(f"{path}: {exc}") from None
