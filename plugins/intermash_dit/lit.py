"""Training the DiT with Lightning: the run config, the token DataModule, the LightningModule, ``train``.

* Data: one or more ``intermash encode`` folders (e.g. one per hand), mixed at set ratios (a weighted sampler
  draws folder ``k`` with probability ``ratios[k] / sum(ratios)``); the validation split follows the objects
  (:mod:`intermash_core.token_data`). The hand enters only through its template tokens.
* Optimisers: Muon (``torch.optim.Muon``) for the 2-D weights of the DiT blocks, AdamW for everything else
  (embeddings, output projections, biases, norms, NEA weights); manual optimisation steps both. EMA weights are
  kept and used for sampling and saved.
* Loss: the prediction MSE of ``diffusion.prediction`` (epsilon, v or x0) with its timestep weighting
  (``diffusion.loss_weighting``) and per-group channel weights (``group_weights``), plus, on the predicted clean
  tokens, ``geometry_weight`` x the mean squared distance (in ``geometry_scale`` units) between the decoded hand
  points of the prediction and of the truth (for ``t <= geometry_t_max``) and ``physics_weight * L_phys``
  (physics-guided training, for ``t <= physics_t_max``). Each term's share of the loss is logged.
* Condition dropout (``cond_dropout``): the object of a training sample is replaced by the model's learned null
  object with that probability, so classifier-free guidance can sample (``sampling.cfg_scale``).
* Validation (every ``val_every``, EMA weights, the held-out objects): the prediction MSE and the epsilon MSE,
  and the decoded geometry (:mod:`.geometry_metrics`) of one-step predictions at ``val_t`` (radius bias, inside
  fraction, object sensitivity) and of short DDIM samples (``val_sample_steps``): radius bias, inside fraction,
  deepest point and the distance to the nearest held-out grasp of the same object and hand. ``model_best.ckpt``
  keeps the weights with the lowest ``select`` metric.
* Checkpoints carry the generator dictionary (:mod:`.generator`) under ``"intermash"``: the resolved config,
  layout, statistics, hand vocabulary, templates and EMA weights, so sampling needs the checkpoint alone.
  ``last.ckpt`` resumes training; ``model.ckpt`` is the compact sampling checkpoint.
* Scale: ``accelerator=auto``; ``devices`` / ``num_nodes`` run DDP (gloo on CPU, NCCL on GPU) through
  Lightning's cluster environments (torchrun, SLURM).
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import itertools
import math
from pathlib import Path
from typing import Literal

import torch

from intermash_core.errors import ConfigError, DataFormatError
from intermash_core.geometry.sdf_grid import SdfBank

from .diffusion import DDIMScheduler, DiffusionConfig, NoiseSchedule, randn, sample, training_loss
from .generator import DiTGenerator, SamplingConfig, TokenCodec, centres, denoiser, model_config
from .geometry_metrics import decoded_hand, hand_geometry, nearest_grasp, sensitivity
from .physics import PhysicsConfig, PhysicsLoss

__all__ = ["TrainConfig", "GraspDataModule", "GraspDiffusionModule", "train"]


def _lightning():
    import lightning as L

    return L


@dataclasses.dataclass
class TrainConfig:
    """``intermash train CONFIG.yaml [key=value ...]`` (presets in ``plugins/intermash_dit/configs``)."""

    data: list[str] = dataclasses.field(default_factory=list)  # encode folders (one per hand, say)
    ratios: list[float] = dataclasses.field(default_factory=list)  # per folder; empty: equal
    out: str = "runs/train"
    seed: int = 0
    preset: Literal["tiny", "cpu", "base"] = "cpu"  # model sizes (plugins/intermash_dit/model.py PRESETS)
    model: dict = dataclasses.field(default_factory=dict)  # DiTConfig overrides, e.g. {nea: false}
    diffusion: DiffusionConfig = dataclasses.field(default_factory=DiffusionConfig)
    sampling: SamplingConfig = dataclasses.field(default_factory=SamplingConfig)
    batch_size: int = 64
    max_steps: int = 2000
    max_minutes: float = 0.0  # also stop after this many minutes of training (0: no time limit)
    stop_at_step: int = 0  # also stop at this step; the lr schedule still follows max_steps (0: off)
    keep_steps: list[int] = dataclasses.field(default_factory=list)  # also write model_step<N>.ckpt at these
    lr: float = 1e-3  # AdamW
    muon_lr: float = 0.02  # Muon (2-D block weights)
    muon: bool = True  # False: AdamW for everything
    weight_decay: float = 0.01
    warmup_steps: int = 100
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    cond_dropout: float = (
        0.0  # P(object condition replaced by the null object) per sample (needs model.null_object)
    )
    # generated group -> loss weight (default 1)
    group_weights: dict = dataclasses.field(default_factory=dict)
    # token statistics pooled per channel ("channel"), or per anchor and channel ("anchor")
    normalization: Literal["channel", "anchor"] = "channel"
    geometry_weight: float = 0.0  # decoded hand points of x0_hat against the truth's
    geometry_t_max: int = 1000  # ... for t <= this
    geometry_points: int = 8  # decoded points per anchor for the geometry loss
    geometry_scale: float = 0.01  # m: squared distances are in units of this length squared
    physics_train: bool = False  # physics-guided training
    physics_weight: float = 0.1
    physics_t_max: int = 400
    physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)  # training weights
    guidance_physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)  # sampling weights
    holdout: int = 10  # every k-th object is validation when the data has no test-split objects (0: none)
    val_every: int = 250
    val_geometry: bool = True  # the decoded-geometry validation metrics (needs the objects' SDFs)
    val_t: list[int] = dataclasses.field(default_factory=lambda: [200, 500, 800])  # one-step x0_hat metrics
    val_sample_steps: int = 8  # DDIM steps of the validation samples (0: no samples)
    select: str = "val/sample/nearest_mm"  # lower is better; model_best.ckpt keeps the best ("" : off)
    checkpoint_every: int = 250
    init_from: str = ""  # a checkpoint to start from (fine-tuning, e.g. the human prior)
    # store every grasp of `data` (8-bit) in the checkpoint for sampling.init=retrieval (intermash_dit/retrieval.py)
    retrieval_bank: bool = True
    # hands whose retrieval grasps are init_from's bank (kept whole) instead of this run's data (e.g. a replay
    # subset of them; `intermash adapt`)
    bank_keep: list[str] = dataclasses.field(default_factory=list)
    accelerator: str = "auto"
    devices: int = 1
    num_nodes: int = 1
    strategy: str = "auto"  # "ddp" when devices * num_nodes > 1
    num_workers: int = 0
    threads: int = 0  # torch threads per process (0: torch's default)
    progress: bool = True

    def validate(self) -> None:
        from intermash_core.config import check_choices

        check_choices(self, "train")  # preset, normalization, the sampling and diffusion choices
        checks = [
            ("data", bool(self.data), "lists no token folders (data: [tokens/allegro, ...])"),
            (
                "ratios",
                not self.ratios or len(self.ratios) == len(self.data),
                "needs one ratio per data folder",
            ),
            (
                "ratios",
                not self.ratios
                or all(float(r) >= 0 for r in self.ratios)
                and sum(map(float, self.ratios)) > 0,
                "must be >= 0 with a positive sum",
            ),
            ("batch_size", self.batch_size >= 1, "must be >= 1"),
            ("lr", self.lr > 0, "must be > 0"),
            ("muon_lr", self.muon_lr > 0, "must be > 0"),
            ("weight_decay", self.weight_decay >= 0, "must be >= 0"),
            ("warmup_steps", self.warmup_steps >= 0, "must be >= 0"),
            ("grad_clip", self.grad_clip >= 0, "must be >= 0 (0: no clipping)"),
            ("seed", self.seed >= 0, "must be >= 0"),
            ("holdout", self.holdout >= 0, "must be >= 0 (0: no held-out objects)"),
            ("val_every", self.val_every >= 1, "must be >= 1"),
            ("checkpoint_every", self.checkpoint_every >= 0, "must be >= 0 (0: last.ckpt only)"),
            ("devices", self.devices >= 1, "must be >= 1"),
            ("num_nodes", self.num_nodes >= 1, "must be >= 1"),
            ("num_workers", self.num_workers >= 0, "must be >= 0"),
            ("threads", self.threads >= 0, "must be >= 0 (0: torch's default)"),
            ("physics_weight", self.physics_weight >= 0, "must be >= 0"),
            ("physics_t_max", self.physics_t_max >= 0, "must be >= 0"),
            ("geometry_t_max", self.geometry_t_max >= 0, "must be >= 0"),
            ("geometry_scale", self.geometry_scale > 0, "must be > 0 (a length in m)"),
            ("max_steps", self.max_steps >= 1, "must be >= 1"),
            ("max_minutes", self.max_minutes >= 0, "must be >= 0 (0: no time limit)"),
            ("stop_at_step", self.stop_at_step >= 0, "must be >= 0 (0: off)"),
            ("keep_steps", all(int(k) >= 1 for k in self.keep_steps), "must list steps >= 1"),
            ("ema_decay", 0 <= self.ema_decay < 1, "must be in [0, 1)"),
            ("cond_dropout", 0 <= self.cond_dropout < 1, "must be in [0, 1)"),
            ("geometry_weight", self.geometry_weight >= 0, "must be >= 0"),
            ("geometry_points", self.geometry_points >= 1, "must be >= 1"),
            ("val_sample_steps", self.val_sample_steps >= 0, "must be >= 0 (0: no validation samples)"),
            (
                "group_weights",
                all(float(w) >= 0 for w in self.group_weights.values()),
                "must map group names to weights >= 0",
            ),
        ]
        for key, ok, why in checks:
            if not ok:
                got = "" if key == "data" else f", got {getattr(self, key)!r}"
                raise ConfigError(f"train: {key} {why}{got}")
        try:
            mcfg = model_config({"preset": self.preset, "model": dict(self.model)})
        except DataFormatError as exc:
            raise ConfigError(f"train: {exc} (DiTConfig in intermash_dit/model.py)") from None
        if (self.cond_dropout > 0 or self.sampling.cfg_scale != 1.0) and not mcfg.null_object:
            raise ConfigError(
                "train: cond_dropout > 0 and sampling.cfg_scale != 1 need model.null_object=true "
                "(the learned null object that classifier-free guidance replaces the object with)"
            )


class GraspDataModule(_lightning().LightningDataModule):
    """Token folders mixed at ratios; train/validation split by object (see the module docstring)."""

    def __init__(self, cfg: TrainConfig, stats=None, hands=None):
        super().__init__()
        self.cfg, self._stats, self._hands = cfg, stats, hands
        self.train_set = self.val_set = self.all_raw = None

    def setup(self, stage=None):
        from intermash_core.token_data import TokenDataset

        if self.train_set is not None:
            return
        c = self.cfg
        full = TokenDataset(c.data, stats=self._stats, normalize=False, hands=self._hands, holdout=c.holdout)
        self.all_raw = full  # every grasp of the folders, raw (the checkpoint's retrieval bank)
        self.stats = full.stats
        if self._stats is None and c.normalization == "anchor":
            from intermash_core.tokens import TokenStats

            self.stats = TokenStats.fit(full.raw, per_token=True)
        self.hands = full.hands
        self.layout = full.layout
        self.representation = full.representation
        self.representation_config = full.representation_config
        self.templates = full.templates()
        self.train_set = TokenDataset(
            c.data, stats=self.stats, split="train", hands=self.hands, holdout=c.holdout
        )
        self.val_set = TokenDataset(
            c.data, stats=self.stats, split="test", hands=self.hands, holdout=c.holdout
        )
        if len(self.train_set) == 0:
            raise ConfigError(f"train: no training grasps in {c.data} (every object is in the test split)")

    def sample_weights(self) -> torch.Tensor:
        src = self.train_set.source_index
        k = len(self.cfg.data)
        counts = torch.bincount(src, minlength=k).clamp_min(1).double()
        r = torch.as_tensor(self.cfg.ratios or [1.0] * k, dtype=torch.float64)
        return (r / r.sum())[src] / counts[src]

    def train_dataloader(self):
        n = max(len(self.train_set), self.cfg.batch_size)
        trainer = self.trainer
        rank, world = (trainer.global_rank, trainer.world_size) if trainer is not None else (0, 1)
        sampler = _ResumableSampler(self.sample_weights(), n, self.cfg.seed, rank, world)
        if trainer is not None:
            # a resumed run: the loops are restored before the loader is asked for, so the batches this rank
            # has trained are known; the sampler replays its stream to there
            done = int(trainer.fit_loop.epoch_loop.batch_progress.total.processed)
            per_epoch = math.ceil(len(sampler) / self.cfg.batch_size)
            sampler.fast_forward(done // per_epoch, (done % per_epoch) * self.cfg.batch_size)
        return torch.utils.data.DataLoader(
            self.train_set, batch_size=self.cfg.batch_size, sampler=sampler, num_workers=self.cfg.num_workers
        )

    def val_dataloader(self):
        trainer = self.trainer
        sampler = None
        # under DDP each rank evaluates its share (the Trainer adds no distributed sampler: see _trainer)
        if trainer is not None and trainer.world_size > 1:
            sampler = torch.utils.data.DistributedSampler(
                self.val_set, trainer.world_size, trainer.global_rank, shuffle=False
            )
        return torch.utils.data.DataLoader(
            self.val_set, batch_size=self.cfg.batch_size, sampler=sampler, num_workers=self.cfg.num_workers
        )


class _ResumableSampler(torch.utils.data.WeightedRandomSampler):
    """Weighted draws with replacement from one seeded generator for the whole run, each epoch the next
    ``world * ceil(num_samples / world)`` draws of it, of which rank ``r`` takes every ``world``-th from ``r``.
    A resumed run fast-forwards it to where the stopped run was, so that a run stopped and resumed trains on the
    same grasps in the same order as one never stopped (on one process the stream is ``WeightedRandomSampler``'s).

    Parameters
    ----------
    weights : torch.Tensor
        (N,) sampling weight of each training item.
    num_samples : int
        Draws per epoch over all ranks (rounded up to a multiple of ``world``).
    seed : int
        The generator's seed (the same on every rank).
    rank, world : int
        This process's rank and the number of processes.
    """

    def __init__(self, weights: torch.Tensor, num_samples: int, seed: int, rank: int = 0, world: int = 1):
        self.rank, self.world, self.per_rank = int(rank), int(world), math.ceil(num_samples / world)
        super().__init__(
            weights,
            self.per_rank * self.world,
            replacement=True,
            generator=torch.Generator().manual_seed(seed),
        )
        self._skip_epochs = self._skip_draws = 0

    def fast_forward(self, epochs: int, draws: int) -> None:
        """The next iteration starts after ``epochs`` whole epochs and ``draws`` of this rank's draws of the
        epoch after them."""
        self._skip_epochs, self._skip_draws = int(epochs), int(draws)

    def __iter__(self):
        for _ in range(self._skip_epochs):  # the same generator calls the skipped epochs made
            torch.multinomial(self.weights, self.num_samples, self.replacement, generator=self.generator)
        skip, self._skip_epochs, self._skip_draws = self._skip_draws, 0, 0
        mine = itertools.islice(super().__iter__(), self.rank, None, self.world)
        yield from itertools.islice(mine, skip, None)

    def __len__(self) -> int:
        return self.per_rank


def _is_muon_param(name: str, p: torch.Tensor) -> bool:
    """Muon for the 2-D hidden weights of the DiT blocks and the condition encoder; AdamW for the rest."""
    return p.ndim == 2 and (name.startswith("blocks.") or name.startswith("cond_layers."))


class GraspDiffusionModule(_lightning().LightningModule):
    """The DiT trained as an epsilon predictor (optionally with the physics loss)."""

    def __init__(self, cfg: TrainConfig, generator: DiTGenerator):
        """``generator``: the network to train with its token codec, hands and templates (built by the caller,
        :func:`_data_and_module`); the module trains ``generator.model`` and keeps an EMA copy of it."""
        super().__init__()
        self.cfg = cfg
        self.automatic_optimization = False
        self.generator_ = generator
        self.model = generator.model  # the trained network
        hands, templates = list(generator.hands), generator.templates
        self.model.train()
        self.ema = copy.deepcopy(self.model).requires_grad_(False)
        self.codec: TokenCodec = self.generator_.codec
        self.schedule = NoiseSchedule(cfg.diffusion)
        self.hand_names = list(hands)
        tpl = torch.stack([templates[h].float() for h in hands])  # (H, n, Dt) raw
        self.register_buffer("templates_raw", tpl, persistent=False)
        self._noise = None
        self._fields = None
        self._val_fields = None
        self._val_reference = None
        self._physics = None
        self._tpl_centres = None
        self._best = None  # (value, step) of the select metric
        weights = {g.name: float(cfg.group_weights.get(g.name, 1.0)) for g in self.model.gen_groups}
        unknown = sorted(set(cfg.group_weights) - set(weights))
        if unknown:
            raise ConfigError(
                f"train: group_weights names {unknown}; the generated groups are {sorted(weights)}"
            )
        cw = torch.cat([torch.full((g.size,), weights[g.name]) for g in self.model.gen_groups])  # (Dg,)
        self.register_buffer("channel_weights", cw, persistent=False)
        self._uniform = bool((cw == 1).all())

    # -- inputs --------------------------------------------------------------------------------------------
    def _rep(self):
        return self.generator_.representation

    def _template_centres(self) -> torch.Tensor:
        if self._tpl_centres is None:
            self._tpl_centres = centres(self._rep(), self.codec.template_tokens(self.templates_raw), "hand")
        return self._tpl_centres.to(self.device)

    def _inputs(self, batch):
        tok = batch["tokens"]  # (B, n, D) normalised
        x0 = tok[..., self.codec.gen.to(tok.device)]  # (B, n, Dg)
        cond_norm = tok[..., self.codec.cond.to(tok.device)]  # (B, n, Dc)
        cond_raw = self.codec.decode_cond(cond_norm)
        h = batch["hand"]
        tpl_raw = self.templates_raw[h]  # (B, n, Dt)
        nea = None
        if self.model.cfg.nea:
            nea = [self._template_centres()[h], self._object_centres(batch["object_id"], cond_raw)]
        return x0, cond_norm, cond_raw, self.codec.encode_template(tpl_raw), nea, h

    def _object_centres(self, object_ids, cond_raw) -> torch.Tensor:
        """(B, n, 3) object patch centres, decoded once per object (objects repeat across batches)."""
        if not hasattr(self, "_obj_centres"):
            self._obj_centres = {}
        todo = [i for i, o in enumerate(object_ids) if o not in self._obj_centres]
        if todo:
            sub = cond_raw[todo]
            full = self.codec.decode(torch.zeros(*sub.shape[:2], len(self.codec.gen), device=sub.device), sub)
            for i, c in zip(todo, centres(self._rep(), full, "object")):
                self._obj_centres[object_ids[i]] = c
        return torch.stack([self._obj_centres[o] for o in object_ids]).to(cond_raw)

    def _physics_fn(self, cond_raw, object_ids, h):
        if self._physics is None:
            self._physics = PhysicsLoss(self._rep(), self.cfg.physics)
        sdf = self._fields.stack(list(object_ids), device=self.device)
        tc = self._template_centres()[h]
        t_max = self.cfg.physics_t_max

        def fn(x0_hat, t):
            raw = self.codec.decode(x0_hat, cond_raw).double()
            loss = self._physics(raw, sdf.to(dtype=torch.float64), tc.double()).to(x0_hat.dtype)
            return loss * (t <= t_max).to(loss.dtype)

        return fn

    # -- training ------------------------------------------------------------------------------------------
    def on_fit_start(self):
        if self._noise is None:  # not restored from last.ckpt by on_load_checkpoint (which runs first)
            self._noise = torch.Generator().manual_seed(int(self.cfg.seed) * 1009 + int(self.global_rank))
        dm = self.trainer.datamodule
        if self.cfg.physics_train and self._fields is None:
            self._fields = _sdf_bank(dm.train_set, self.cfg.physics.sdf_resolution)
        if self.cfg.val_geometry and self._val_fields is None and len(dm.val_set):
            self._val_fields = _sdf_bank(dm.val_set, self.cfg.physics.sdf_resolution)
            self._val_reference = self._reference_centres(dm.val_set)

    def _reference_centres(self, ds) -> dict:
        """``{(object_id, hand index): (G, n, 3)}`` decoded patch centres of the held-out grasps."""
        out: dict = {}
        raw = ds.raw
        for a in range(0, len(ds), 256):
            c = centres(self._rep(), raw[a : a + 256], "hand")  # (b, n, 3)
            for k in range(c.shape[0]):
                key = (ds.object_ids[a + k], int(ds.hand_index[a + k]))
                out.setdefault(key, []).append(c[k])
        return {k: torch.stack(v) for k, v in out.items()}

    def _extra_fn(self, x0, cond_raw, object_ids, h, drop, parts: dict):
        """The loss terms on x0_hat (geometry, physics) as one ``extra_loss``; ``parts`` receives each (B,)."""
        c = self.cfg
        if c.geometry_weight <= 0 and not c.physics_train:
            return None
        truth = None
        if c.geometry_weight > 0:
            with torch.no_grad():
                truth = decoded_hand(self._rep(), self.codec.decode(x0, cond_raw), c.geometry_points)
        physics = self._physics_fn(cond_raw, object_ids, h) if c.physics_train else None

        def fn(x0_hat, t):
            total = x0_hat.new_zeros(x0_hat.shape[0])
            if truth is not None:
                pts = decoded_hand(self._rep(), self.codec.decode(x0_hat, cond_raw), c.geometry_points)
                geo = (pts - truth).pow(2).sum(-1).mean(dim=(1, 2)) / c.geometry_scale**2  # (B,)
                geo = geo * (t <= c.geometry_t_max).to(geo.dtype)
                parts["geometry"] = c.geometry_weight * geo
                total = total + parts["geometry"]
            if physics is not None:
                phys = physics(x0_hat, t)
                if drop is not None:  # without its object the model cannot be asked to avoid it
                    phys = phys * (~drop).to(phys.dtype)
                parts["physics"] = c.physics_weight * phys
                total = total + parts["physics"]
            return total

        return fn

    def training_step(self, batch, batch_idx):
        x0, cond, cond_raw, tpl, nea, h = self._inputs(batch)
        B = x0.shape[0]
        drop = None
        if self.cfg.cond_dropout > 0:
            drop = (torch.rand(B, generator=self._noise) < self.cfg.cond_dropout).to(x0.device)  # (B,)
        ctx = self.model.encode_condition(cond, tpl, nea, drop_object=drop)
        parts: dict = {}
        out = training_loss(
            lambda x_t, t, x_self=None: self.model(x_t, t, ctx, x_self),
            self.schedule.to(x0.device),
            x0,
            generator=self._noise,
            extra_loss=self._extra_fn(x0, cond_raw, batch["object_id"], h, drop, parts),
            extra_weight=1.0,
            channel_weights=None if self._uniform else self.channel_weights,
            self_condition=self.model.cfg.self_condition,
        )
        opts = self.optimizers()
        opts = opts if isinstance(opts, list) else [opts]
        for o in opts:
            o.zero_grad(set_to_none=True)
        self.manual_backward(out.loss)
        if self.cfg.grad_clip > 0:
            for o in opts:
                self.clip_gradients(o, gradient_clip_val=self.cfg.grad_clip, gradient_clip_algorithm="norm")
        # Lightning counts a training step per LightningOptimizer.step(): step the first optimizer through it
        # and the second (Muon) directly, so global_step counts iterations
        opts[0].step()
        for o in opts[1:]:
            o.optimizer.step()
        scheds = self.lr_schedulers()
        for s in scheds if isinstance(scheds, list) else [scheds]:
            if s is not None:
                s.step()
        self._update_ema()
        loss = out.loss.detach()
        self.log("train/loss", loss, prog_bar=True, on_step=True, batch_size=B)
        self.log("train/mse", out.mse.mean().detach(), on_step=True, batch_size=B)
        self.log("train/share_prediction", out.weighted.mean().detach() / loss.clamp_min(1e-12), batch_size=B)
        for name, v in parts.items():
            self.log(f"train/{name}", v.mean().detach(), on_step=True, batch_size=B)
            self.log(f"train/share_{name}", v.mean().detach() / loss.clamp_min(1e-12), batch_size=B)
        return loss

    @torch.no_grad()
    def _update_ema(self):
        d = self.cfg.ema_decay
        # a short warm-up of the decay so early EMA weights are not the initialisation
        d = min(d, (1 + self.global_step) / (10 + self.global_step))
        for pe, p in zip(self.ema.parameters(), self.model.parameters()):
            pe.mul_(d).add_(p.detach(), alpha=1 - d)
        for be, b in zip(self.ema.buffers(), self.model.buffers()):
            be.copy_(b)

    def validation_step(self, batch, batch_idx):
        x0, cond, cond_raw, tpl, nea, h = self._inputs(batch)
        ctx = self.ema.encode_condition(cond, tpl, nea)
        B = x0.shape[0]
        sched = self.schedule.to(x0.device)
        g = torch.Generator().manual_seed(1234 + batch_idx)  # the same noise and timesteps every validation
        t = torch.linspace(0, self.schedule.num_train_timesteps - 1, B).long().to(x0.device)
        noise = randn(x0.shape, g, x0.device, x0.dtype)
        out = training_loss(lambda x_t, tt: self.ema(x_t, tt, ctx), sched, x0, t, noise=noise)
        a = sched.abar(t, x0)
        eps_hat = (sched.q_sample(x0, t, noise) - a.sqrt() * out.x0_hat) / (1 - a).sqrt()
        self.log("val/mse", out.mse.mean(), prog_bar=True, batch_size=B, sync_dist=True)
        self.log("val/eps_mse", (eps_hat - noise).pow(2).mean(), batch_size=B, sync_dist=True)
        if self._val_fields is not None:
            self._validate_geometry(batch, batch_idx, x0, cond, cond_raw, tpl, nea, h, ctx)

    def _validate_geometry(self, batch, batch_idx, x0, cond, cond_raw, tpl, nea, h, ctx):
        c, rep, B = self.cfg, self._rep(), x0.shape[0]
        ids = list(batch["object_id"])
        sdf = self._val_fields.stack(ids, device=self.device)
        sched = self.schedule.to(x0.device)

        def geometry(xn):
            pts = decoded_hand(rep, self.codec.decode(xn, cond_raw).double(), 16)
            return hand_geometry(pts, sdf.to(dtype=torch.float64))

        truth = geometry(x0)
        log = {}
        other = _other_object(ids)  # each item's index of an item with another object (None: one object only)
        ctx_other = None
        if other is not None:
            nea_o = None if nea is None else [nea[0], nea[1][other]]
            ctx_other = self.ema.encode_condition(cond[other], tpl, nea_o)
        g = torch.Generator().manual_seed(4321 + batch_idx)
        for tv in c.val_t:
            t = torch.full((B,), int(tv), dtype=torch.long, device=x0.device)
            noise = torch.randn(x0.shape, generator=g, dtype=x0.dtype).to(x0.device)
            x_t = sched.q_sample(x0, t, noise)
            x0_hat = sched.split_output(self.ema(x_t, t, ctx), x_t, t)[0]
            geo = geometry(x0_hat)
            log[f"val/x0_t{tv}/radius_bias_mm"] = (geo["radius"] - truth["radius"]).mean() * 1e3
            log[f"val/x0_t{tv}/inside"] = geo["inside"].mean()
            if ctx_other is not None:
                x0_o = sched.split_output(self.ema(x_t, t, ctx_other), x_t, t)[0]
                log[f"val/x0_t{tv}/object_sensitivity"] = sensitivity(x0_hat, x0_o)
        if c.val_sample_steps:
            sch = DDIMScheduler(self.schedule.to(x0.device))
            sch.set_timesteps(c.val_sample_steps)
            fn = denoiser(self.ema, ctx, self._null_context(cond, tpl, nea), c.sampling.cfg_scale)
            xs = sample(
                fn, x0.shape, sch, torch.Generator().manual_seed(99 + batch_idx), device=x0.device,
                self_condition=self.ema.cfg.self_condition,
            )  # fmt: skip
            geo = geometry(xs)
            ref = self._val_reference
            near = torch.stack(
                [
                    nearest_grasp(geo["centres"][k : k + 1], ref[(ids[k], int(h[k]))].to(geo["centres"]))[0]
                    for k in range(B)
                ]
            )
            log["val/sample/radius_bias_mm"] = (geo["radius"] - truth["radius"]).mean() * 1e3
            log["val/sample/inside"] = geo["inside"].mean()
            log["val/sample/deepest_mm"] = geo["deepest"].mean() * 1e3
            log["val/sample/nearest_mm"] = near.mean() * 1e3
            log["val/truth/inside"] = truth["inside"].mean()
        for k, v in log.items():
            self.log(k, v.float(), batch_size=B, sync_dist=True)

    def _null_context(self, cond, tpl, nea):
        if self.cfg.sampling.cfg_scale == 1.0:
            return None
        return self.ema.encode_condition(cond, tpl, nea, drop_object=True)

    def on_validation_epoch_end(self):
        key = self.cfg.select
        if not key or self.trainer.sanity_checking:
            return
        v = self.trainer.callback_metrics.get(key)
        if v is None:
            return
        v = float(v)
        if self._best is None or v < self._best[0]:
            self._best = (v, int(self.global_step))
            if self.trainer.global_rank == 0:
                import io

                from intermash_core.files import atomic_write_bytes, atomic_write_json

                buf = io.BytesIO()
                torch.save(self.generator_state(), buf)
                out = Path(self.cfg.out)
                atomic_write_bytes(out / "model_best.ckpt", buf.getvalue())
                atomic_write_json(
                    out / "best.json", {"metric": key, "value": v, "step": int(self.global_step)}
                )

    def configure_optimizers(self):
        c = self.cfg
        muon, adam = [], []
        for name, p in self.model.named_parameters():
            if not p.requires_grad:
                continue
            (muon if c.muon and _is_muon_param(name, p) else adam).append(p)
        opts = [torch.optim.AdamW(adam, lr=c.lr, weight_decay=c.weight_decay)]
        if muon:
            opts.append(
                torch.optim.Muon(muon, lr=c.muon_lr, weight_decay=c.weight_decay, adjust_lr_fn="original")
            )

        def lr_lambda(step):
            if step < c.warmup_steps:
                return (step + 1) / max(1, c.warmup_steps)
            prog = (step - c.warmup_steps) / max(1, c.max_steps - c.warmup_steps)
            return 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, prog)))  # cosine to 10 %

        scheds = [torch.optim.lr_scheduler.LambdaLR(o, lr_lambda) for o in opts]
        return opts, scheds

    # -- checkpoints ---------------------------------------------------------------------------------------
    def generator_state(self) -> dict:
        """The generator dictionary with the EMA weights (what sampling needs)."""
        self.generator_.model = self.ema
        try:
            d = self.generator_.state()
        finally:
            self.generator_.model = self.model
        d["train"] = {"step": int(self.global_step), "max_steps": int(self.cfg.max_steps)}
        return d

    def on_train_end(self):
        """Record this rank's weights hash (``ranks/rank<r>.json``): DDP ranks must end identical."""
        import hashlib

        from intermash_core.files import atomic_write_json

        h = hashlib.sha256()
        for m in (self.model, self.ema):
            for k, v in sorted(m.state_dict().items()):
                h.update(k.encode())
                h.update(v.detach().cpu().contiguous().numpy().tobytes())
        out = Path(self.cfg.out) / "ranks"
        atomic_write_json(
            out / f"rank{self.global_rank}.json",
            {"step": int(self.global_step), "weights_sha256": h.hexdigest()},
        )

    def on_save_checkpoint(self, checkpoint):
        checkpoint["intermash"] = self.generator_state()
        if self._noise is not None:
            state = self._noise.get_state()  # (S,) uint8
            if self.trainer.world_size > 1:  # every rank runs this hook; rank 0 writes the file
                states = self.trainer.strategy.all_gather(state.to(self.device)).cpu()  # (W, S)
            else:
                states = state[None]  # (1, S)
            checkpoint["intermash_noise_states"] = states
        if self._best is not None:
            checkpoint["intermash_best"] = list(self._best)

    def on_load_checkpoint(self, checkpoint):
        # each rank its own stream; a checkpoint of another world size (or from before the per-rank states, which
        # kept rank 0's only) restores it on one process only, else on_fit_start seeds the ranks afresh
        states = checkpoint.get("intermash_noise_states")
        if states is None and checkpoint.get("intermash_noise_state") is not None:
            states = checkpoint["intermash_noise_state"][None]
        world = self.trainer.world_size if self._trainer is not None else 1
        if states is not None and len(states) == world:
            self._noise = torch.Generator()
            self._noise.set_state(states[self.global_rank].clone())
        best = checkpoint.get("intermash_best")
        if best is not None:
            self._best = (float(best[0]), int(best[1]))


def _sdf_bank(ds, resolution: int) -> SdfBank:
    """The SDF grids of a token dataset's objects (built once per object, cached on disk)."""
    from intermash_core.interfaces import resolve_object_set

    ids = sorted(set(ds.object_ids))
    objects = resolve_object_set(None, {"objects": ds.objects_refs[0]})
    return SdfBank(objects, ids, resolution)


def _other_object(ids: list[str]) -> list[int] | None:
    """For each position, the index of an item with a different object id (half a batch away where possible)."""
    n = len(ids)
    if len(set(ids)) < 2:
        return None
    out = []
    for i in range(n):
        for step in range(n // 2, n // 2 + n):
            j = (i + step) % n
            if ids[j] != ids[i]:
                out.append(j)
                break
    return out


def _plain(cfg) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)


class _ExportCallback(_lightning().Callback):
    """Writes the compact sampling checkpoint ``model.ckpt`` beside Lightning's checkpoints (every ``every``
    steps and at the end), ``model_step<N>.ckpt`` at the ``keep`` steps, and stops at ``stop_at`` (0: off)."""

    def __init__(self, out: Path, every: int, keep=(), stop_at: int = 0):
        self.out, self.every, self.keep, self.stop_at = out, every, {int(k) for k in keep}, int(stop_at)

    def _write(self, trainer, module, name="model.ckpt"):
        if trainer.global_rank != 0:
            return
        import io

        from intermash_core.files import atomic_write_bytes

        buf = io.BytesIO()
        torch.save(module.generator_state(), buf)
        atomic_write_bytes(self.out / name, buf.getvalue())

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        step = trainer.global_step
        if self.every and step % self.every == 0:
            self._write(trainer, module)
        if step in self.keep:
            self._write(trainer, module, f"model_step{step:06d}.ckpt")
        if self.stop_at and step >= self.stop_at:
            trainer.should_stop = True

    def on_train_end(self, trainer, module):
        self._write(trainer, module)


def _keep_csv_history(folder: Path) -> None:
    """Lightning's CSV logger rewrites ``metrics.csv`` when a run resumes; move the earlier part aside first
    (``metrics.part01.csv``, ``metrics.part02.csv``, ... in resume order), so no logged row is lost."""
    import os

    current = folder / "metrics.csv"
    if not current.is_file() or int(os.environ.get("RANK", os.environ.get("LOCAL_RANK", "0"))) != 0:
        return
    k = 1
    while (folder / f"metrics.part{k:02d}.csv").exists():
        k += 1
    current.replace(folder / f"metrics.part{k:02d}.csv")


def train(cfg: TrainConfig, resolved=None) -> dict:
    """Run (or resume) training into ``cfg.out``; returns ``{"checkpoint", "last", "steps", "val_mse"}``."""
    L = _lightning()
    from intermash_core.config import save_resolved

    cfg.validate()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    init = None
    if cfg.init_from:
        from .generator import read_checkpoint

        init = read_checkpoint(cfg.init_from)
        _check_init_fits_data(cfg, init)
    _check_run_folder(cfg, out)
    dm, module = _data_and_module(cfg, init)
    save_resolved(resolved if resolved is not None else cfg, out, "config.yaml")
    trainer = _trainer(L, cfg, out, has_val=len(dm.val_set) > 0)
    last = out / "last.ckpt"
    if last.is_file():
        _keep_csv_history(out / "logs")
    import warnings

    # the post-step weights are what a checkpoint of this manual-optimisation loop should hold
    warnings.filterwarnings("ignore", message="Using ModelCheckpoint with manual optimization")
    try:
        trainer.fit(module, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    except SystemExit as exc:
        # Lightning turns Ctrl-C into sys.exit(1) after its shutdown: make it the interrupt it was (exit 130)
        if trainer.interrupted:
            raise KeyboardInterrupt from None
        raise exc
    val = trainer.callback_metrics.get("val/mse")
    return {
        "checkpoint": str(out / "model.ckpt"),
        "last": str(last),
        "steps": int(trainer.global_step),
        "val_mse": float(val) if val is not None else None,
        "hands": dm.hands,
    }


def _data_and_module(cfg: TrainConfig, init: dict | None):
    """The data module (set up) and the Lightning module over its layout, statistics, hands and templates; with
    ``init`` (a checkpoint to fine-tune) its weights, and with ``cfg.retrieval_bank`` the bank of every grasp."""
    dm = GraspDataModule(cfg, stats=_stats(init), hands=_init_hands(init, cfg))
    dm.setup()
    templates = dict(dm.templates)
    if init is not None:
        templates = {**init["templates"], **templates}
    network = DiTGenerator(
        dm.layout, dm.stats, _plain(cfg), dm.hands, templates, dm.representation, dm.representation_config
    )
    module = GraspDiffusionModule(cfg, network)
    if cfg.retrieval_bank:
        from .retrieval import bank_from_dataset

        module.generator_.bank = bank_from_dataset(module.codec, dm.all_raw)
        if cfg.bank_keep:
            module.generator_.bank = _keep_init_bank(cfg, init, module.generator_.bank)
    if init is not None:
        if init["layout"] != dm.layout.to_json():
            raise ConfigError(f"init_from {cfg.init_from}: its token layout differs from the data's")
        module.model.load_state_dict(init["weights"])
        module.ema.load_state_dict(init["weights"])
    return dm, module


def _trainer(L, cfg: TrainConfig, out: Path, has_val: bool):
    """The Lightning ``Trainer``: checkpoints every ``checkpoint_every`` steps (and ``last.ckpt``), the export
    callback, CSV and TensorBoard logs, validation every ``val_every`` batches when there is validation data."""
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    world = cfg.devices * cfg.num_nodes
    strategy = cfg.strategy if cfg.strategy != "auto" or world == 1 else "ddp"
    ckpt = ModelCheckpoint(
        dirpath=out,
        filename="step{step:06d}",
        every_n_train_steps=cfg.checkpoint_every,
        save_last=True,
        save_top_k=1,
        monitor=None,
        auto_insert_metric_name=False,
    )
    return L.Trainer(
        max_steps=cfg.max_steps,
        max_time=datetime.timedelta(minutes=cfg.max_minutes) if cfg.max_minutes else None,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        num_nodes=cfg.num_nodes,
        strategy=strategy,
        use_distributed_sampler=False,  # the loaders split the data over ranks themselves (resumable)
        logger=[CSVLogger(out, name="logs", version=""), TensorBoardLogger(out, name="tb", version="")],
        callbacks=[ckpt, _ExportCallback(out, cfg.checkpoint_every, cfg.keep_steps, cfg.stop_at_step)],
        enable_progress_bar=cfg.progress,
        enable_model_summary=False,
        # check_val_every_n_epoch=None counts val_every in training batches across epochs (it may exceed one epoch)
        val_check_interval=max(1, cfg.val_every) if has_val else None,
        check_val_every_n_epoch=None if has_val else 1,
        limit_val_batches=1.0 if has_val else 0,
        log_every_n_steps=10,
        num_sanity_val_steps=0,
        deterministic=False,
    )


#: settings a resumed run may change (schedule length, stopping, validation, logging, resources, sampling)
RESUMABLE = {
    "out", "max_steps", "max_minutes", "stop_at_step", "keep_steps", "val_every", "val_geometry", "val_t",
    "val_sample_steps", "select", "checkpoint_every", "threads", "progress", "num_workers", "accelerator",
    "devices", "num_nodes", "strategy", "sampling", "data", "retrieval_bank", "bank_keep",
}  # fmt: skip


def run_identity(cfg: TrainConfig) -> dict:
    """What a training run is: every setting outside :data:`RESUMABLE`, the data by content (each folder's
    ``index.json`` hash, so a moved folder is the same data) and the ``init_from`` checkpoint by its hash."""
    from intermash_core.files import sha256_file

    d = _plain(cfg)
    ident = {k: v for k, v in d.items() if k not in RESUMABLE}
    ident["data_index_sha256"] = [
        sha256_file(Path(f) / "index.json") if (Path(f) / "index.json").is_file() else None for f in cfg.data
    ]
    if cfg.init_from:
        ident["init_from"] = sha256_file(cfg.init_from)
    return ident


#: resumable settings that cannot change a finished run's weights: where it is written, how it is shown, how fast
#: the data is read (the data's content is in :func:`run_identity`)
NOT_RESULT = {"out", "data", "progress", "threads", "num_workers"}


def result_identity(cfg: TrainConfig) -> dict:
    """What a finished run's weights are a function of: :func:`run_identity` and every resumable setting that can
    change them (the schedule length and stopping, validation and checkpoint selection, the exported sampling
    options, the devices). Two runs with equal result identities, each trained uninterrupted on one machine, end
    with the same weights; ``intermash train ... --identity`` prints it without training."""
    d = _plain(cfg)
    return {**run_identity(cfg), **{k: d[k] for k in sorted(RESUMABLE - NOT_RESULT)}}


def _check_run_folder(cfg: TrainConfig, out: Path) -> None:
    """Refuse, before anything is written, to continue a run folder of another run or a broken ``last.ckpt``."""
    import json

    from intermash_core.files import atomic_write_json

    ident = run_identity(cfg)
    run_file, last = out / "run.json", out / "last.ckpt"
    if last.is_file():
        try:
            torch.load(last, map_location="cpu", weights_only=False)
        except Exception as exc:
            raise DataFormatError(
                f"train: {last} cannot be read ({type(exc).__name__}: {str(exc).splitlines()[0][:120]}); the "
                f"run cannot resume from it: delete it to restart from step 0 in {out}, or choose another out="
            ) from None
    if run_file.is_file():
        old = json.loads(run_file.read_text()).get("identity", {})
        # a setting added to TrainConfig after the run started is the same run when it has its default value
        defaults = _plain(TrainConfig())
        old = {**{k: defaults[k] for k in ident if k not in old and k in defaults}, **old}
        diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
        if diff and (last.is_file() or (out / "model.ckpt").is_file()):
            shown = "; ".join(f"{k}: {old.get(k)!r} -> {ident.get(k)!r}" for k in diff[:4])
            raise ConfigError(
                f"train: {out} holds another run ({', '.join(diff)} differ: {shown}); resume it with its own "
                f"settings ({run_file}) or choose another out="
            )
    atomic_write_json(run_file, {"identity": ident})


def _check_init_fits_data(cfg: TrainConfig, init: dict) -> None:
    """The checkpoint to fine-tune must have this run's network and diffusion process and the data's tokens."""
    from intermash_core.token_data import open_token_folder

    mine, theirs = model_config(_plain(cfg)), model_config(init["config"])
    diff = [f.name for f in dataclasses.fields(mine) if getattr(mine, f.name) != getattr(theirs, f.name)]
    d_mine, d_theirs = _plain(cfg)["diffusion"], DiffusionConfig(**(init["config"].get("diffusion") or {}))
    diff += [f"diffusion.{k}" for k, v in d_mine.items() if getattr(d_theirs, k) != v]
    if diff:
        shown = ", ".join(
            f"{k}: {getattr(theirs, k) if not k.startswith('diffusion.') else getattr(d_theirs, k[10:])!r}"
            for k in diff[:6]
        )
        raise ConfigError(
            f"train: init_from {cfg.init_from} has another network or diffusion process ({shown} there); "
            f"set them to the checkpoint's (its config.yaml) to fine-tune it"
        )

    folder = open_token_folder(cfg.data[0])
    if init["representation"] != folder.representation or init["layout"] != folder.layout.to_json():
        raise ConfigError(
            f"train: init_from {cfg.init_from} was trained on {init['representation']!r} tokens with another "
            f"token layout than {cfg.data[0]} ({folder.representation!r}); fine-tune on tokens of the same "
            f"representation and config"
        )


def _keep_init_bank(cfg: TrainConfig, init, bank):
    """``bank`` (of this run's data) with the hands of ``cfg.bank_keep`` taken from ``init_from``'s bank."""
    from .retrieval import RetrievalBank, merge_banks

    if init is None or init.get("retrieval") is None:
        raise ConfigError(
            f"train: bank_keep={list(cfg.bank_keep)} keeps hands of init_from's retrieval bank, but "
            f"{cfg.init_from or 'no init_from'} holds none; set bank_keep=[] or give an init_from with a bank"
        )
    base = RetrievalBank.from_state(init["retrieval"], str(cfg.init_from))
    missing = [h for h in cfg.bank_keep if h not in base.hands]
    if missing:
        raise ConfigError(
            f"train: bank_keep names {missing}, which init_from {cfg.init_from}'s bank lacks "
            f"(it holds {sorted(base.hands)})"
        )
    return merge_banks(base, bank, list(cfg.bank_keep))


def _stats(init):
    if init is None:
        return None
    from intermash_core.tokens import TokenStats

    return TokenStats(**init["stats"])


def _init_hands(init, cfg: TrainConfig):
    if init is None:
        return None
    from intermash_core.token_data import open_token_folder

    names = set(init["hands"])
    for d in cfg.data:
        names |= set(open_token_folder(d).hands)
    return sorted(names)
