"""Training the DiT with Lightning: the run config, the token DataModule, the LightningModule, ``train``.

* Data: one or more ``intermash encode`` folders (e.g. one per hand), mixed at set ratios (a weighted sampler
  draws folder ``k`` with probability ``ratios[k] / sum(ratios)``); the validation split follows the objects
  (:mod:`intermash_core.token_data`). The hand enters only through its template tokens.
* Optimisers: Muon (``torch.optim.Muon``) for the 2-D weights of the DiT blocks, AdamW for everything else
  (embeddings, output projections, biases, norms, NEA weights); manual optimisation steps both. EMA weights are
  kept and used for sampling and saved.
* Loss: epsilon MSE, plus ``physics_weight * L_phys`` on the predicted clean tokens (physics-guided training)
  for timesteps up to ``physics_t_max``.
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
import math
from pathlib import Path

import torch

from intermash_core.errors import ConfigError
from intermash_core.geometry.sdf_grid import SdfBank

from .diffusion import DiffusionConfig, NoiseSchedule, training_loss
from .generator import DiTGenerator, SamplingConfig, TokenCodec, centres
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
    preset: str = "cpu"  # tiny | cpu | base (model sizes, plugins/intermash_dit/model.py PRESETS)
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
    physics_train: bool = False  # physics-guided training
    physics_weight: float = 0.1
    physics_t_max: int = 400
    physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)  # training weights
    guidance_physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)  # sampling weights
    holdout: int = 10  # every k-th object is validation when the data has no test-split objects (0: none)
    val_every: int = 250
    checkpoint_every: int = 250
    init_from: str = ""  # a checkpoint to start from (fine-tuning, e.g. the human prior)
    accelerator: str = "auto"
    devices: int = 1
    num_nodes: int = 1
    strategy: str = "auto"  # "ddp" when devices * num_nodes > 1
    num_workers: int = 0
    threads: int = 0  # torch threads per process (0: torch's default)
    progress: bool = True

    def validate(self) -> None:
        checks = [
            ("data", bool(self.data), "lists no token folders (data: [tokens/allegro, ...])"),
            (
                "ratios",
                not self.ratios or len(self.ratios) == len(self.data),
                "needs one ratio per data folder",
            ),
            ("batch_size", self.batch_size >= 1, "must be >= 1"),
            ("max_steps", self.max_steps >= 1, "must be >= 1"),
            ("max_minutes", self.max_minutes >= 0, "must be >= 0 (0: no time limit)"),
            ("stop_at_step", self.stop_at_step >= 0, "must be >= 0 (0: off)"),
            ("keep_steps", all(int(k) >= 1 for k in self.keep_steps), "must list steps >= 1"),
            ("preset", self.preset in ("tiny", "cpu", "base"), "must be tiny, cpu or base"),
            ("ema_decay", 0 <= self.ema_decay < 1, "must be in [0, 1)"),
            ("sampling.sampler", self.sampling.sampler in ("ddim", "ddpm"), "must be ddim or ddpm"),
        ]
        for key, ok, why in checks:
            if not ok:
                raise ConfigError(f"train: {key} {why}")


class GraspDataModule(_lightning().LightningDataModule):
    """Token folders mixed at ratios; train/validation split by object (see the module docstring)."""

    def __init__(self, cfg: TrainConfig, stats=None, hands=None):
        super().__init__()
        self.cfg, self._stats, self._hands = cfg, stats, hands
        self.train_set = self.val_set = None

    def setup(self, stage=None):
        from intermash_core.token_data import TokenDataset

        if self.train_set is not None:
            return
        c = self.cfg
        full = TokenDataset(c.data, stats=self._stats, normalize=False, hands=self._hands, holdout=c.holdout)
        self.stats = full.stats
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
        sampler = torch.utils.data.WeightedRandomSampler(
            self.sample_weights(), n, replacement=True, generator=torch.Generator().manual_seed(self.cfg.seed)
        )
        return torch.utils.data.DataLoader(
            self.train_set, batch_size=self.cfg.batch_size, sampler=sampler, num_workers=self.cfg.num_workers
        )

    def val_dataloader(self):
        return torch.utils.data.DataLoader(
            self.val_set, batch_size=self.cfg.batch_size, shuffle=False, num_workers=self.cfg.num_workers
        )


def _is_muon_param(name: str, p: torch.Tensor) -> bool:
    """Muon for the 2-D hidden weights of the DiT blocks and the condition encoder; AdamW for the rest."""
    return p.ndim == 2 and (name.startswith("blocks.") or name.startswith("cond_layers."))


class GraspDiffusionModule(_lightning().LightningModule):
    """The DiT trained as an epsilon predictor (optionally with the physics loss)."""

    def __init__(
        self, cfg: TrainConfig, layout, stats, hands, templates, representation, representation_config
    ):
        super().__init__()
        self.cfg = cfg
        self.automatic_optimization = False
        cfg_dict = _plain(cfg)
        self.generator_ = DiTGenerator(
            layout, stats, cfg_dict, hands, templates, representation, representation_config
        )
        self.model = self.generator_.model  # the trained network
        self.model.train()
        self.ema = copy.deepcopy(self.model).requires_grad_(False)
        self.codec: TokenCodec = self.generator_.codec
        self.schedule = NoiseSchedule(cfg.diffusion)
        self.hand_names = list(hands)
        tpl = torch.stack([templates[h].float() for h in hands])  # (H, n, Dt) raw
        self.register_buffer("templates_raw", tpl, persistent=False)
        self._noise = None
        self._fields = None
        self._physics = None
        self._tpl_centres = None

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
        m, s = self.codec._ms(self.codec.cond, cond_norm)
        cond_raw = cond_norm * s + m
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
        self._noise = torch.Generator().manual_seed(int(self.cfg.seed) * 1009 + int(self.global_rank))
        if self.cfg.physics_train and self._fields is None:
            dm = self.trainer.datamodule
            from intermash_core.interfaces import resolve_object_set

            ids, refs = dm.train_set.object_ids, dm.train_set.objects_refs
            objects = resolve_object_set(None, {"objects": refs[0]})
            self._fields = SdfBank(objects, ids, self.cfg.physics.sdf_resolution)

    def training_step(self, batch, batch_idx):
        x0, cond, cond_raw, tpl, nea, h = self._inputs(batch)
        ctx = self.model.encode_condition(cond, tpl, nea)
        extra = self._physics_fn(cond_raw, batch["object_id"], h) if self.cfg.physics_train else None
        out = training_loss(
            lambda x_t, t: self.model(x_t, t, ctx),
            self.schedule.to(x0.device),
            x0,
            generator=self._noise,
            extra_loss=extra,
            extra_weight=self.cfg.physics_weight,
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
        self.log("train/loss", out.loss.detach(), prog_bar=True, on_step=True, batch_size=x0.shape[0])
        self.log("train/mse", out.mse.mean().detach(), on_step=True, batch_size=x0.shape[0])
        if out.extra is not None:
            self.log("train/physics", out.extra.mean().detach(), on_step=True, batch_size=x0.shape[0])
        return out.loss.detach()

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
        g = torch.Generator().manual_seed(1234 + batch_idx)  # the same noise and timesteps every validation
        t = torch.linspace(0, self.schedule.num_train_timesteps - 1, B).long().to(x0.device)
        out = training_loss(
            lambda x_t, tt: self.ema(x_t, tt, ctx), self.schedule.to(x0.device), x0, t, generator=g
        )
        self.log("val/mse", out.mse.mean(), prog_bar=True, batch_size=B, sync_dist=True)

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
            checkpoint["intermash_noise_state"] = self._noise.get_state()

    def on_load_checkpoint(self, checkpoint):
        state = checkpoint.get("intermash_noise_state")
        if state is not None:
            self._noise = torch.Generator()
            self._noise.set_state(state)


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


def train(cfg: TrainConfig, resolved=None) -> dict:
    """Run (or resume) training into ``cfg.out``; returns ``{"checkpoint", "last", "steps", "val_mse"}``."""
    L = _lightning()
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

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
    dm = GraspDataModule(cfg, stats=_stats(init), hands=_init_hands(init, cfg))
    dm.setup()
    templates = dict(dm.templates)
    if init is not None:
        templates = {**init["templates"], **templates}
    module = GraspDiffusionModule(
        cfg, dm.layout, dm.stats, dm.hands, templates, dm.representation, dm.representation_config
    )
    if init is not None:
        if init["layout"] != dm.layout.to_json():
            raise ConfigError(f"init_from {cfg.init_from}: its token layout differs from the data's")
        module.model.load_state_dict(init["weights"])
        module.ema.load_state_dict(init["weights"])
    save_resolved(resolved if resolved is not None else cfg, out, "config.yaml")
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
    trainer = L.Trainer(
        max_steps=cfg.max_steps,
        max_time=datetime.timedelta(minutes=cfg.max_minutes) if cfg.max_minutes else None,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        num_nodes=cfg.num_nodes,
        strategy=strategy,
        logger=[CSVLogger(out, name="logs", version=""), TensorBoardLogger(out, name="tb", version="")],
        callbacks=[ckpt, _ExportCallback(out, cfg.checkpoint_every, cfg.keep_steps, cfg.stop_at_step)],
        enable_progress_bar=cfg.progress,
        enable_model_summary=False,
        val_check_interval=min(cfg.val_every, max(1, len(dm.train_dataloader())))
        if len(dm.val_set)
        else None,
        check_val_every_n_epoch=None if len(dm.val_set) else 1,
        limit_val_batches=1.0 if len(dm.val_set) else 0,
        log_every_n_steps=10,
        num_sanity_val_steps=0,
        deterministic=False,
    )
    last = out / "last.ckpt"
    trainer.fit(module, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    val = trainer.callback_metrics.get("val/mse")
    return {
        "checkpoint": str(out / "model.ckpt"),
        "last": str(last),
        "steps": int(trainer.global_step),
        "val_mse": float(val) if val is not None else None,
        "hands": dm.hands,
    }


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
