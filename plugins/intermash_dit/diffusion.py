"""The diffusion process: noise schedule, epsilon loss, DDPM/DDIM schedulers, a guided sampling loop.

The network is passed in as a callable ``model_fn(x_t, t) -> output`` (bind the condition with a closure,
e.g. ``lambda x, t: net(x, t, context)``); nothing here knows its architecture. What the output means is the
config's ``prediction``: the noise (``"epsilon"``), the velocity ``v = sqrt(abar) eps - sqrt(1 - abar) x0``
(``"v"``) or the clean sample (``"x0"``); :meth:`NoiseSchedule.split_output` turns any of them into
``(x0_hat, eps_hat)``, and every sampler and loss goes through it.

Shapes: ``B`` samples, ``...`` any per-sample feature shape (e.g. (n, Dg)), ``T`` training timesteps.

Sources: DDPM (Ho et al. 2020, https://arxiv.org/abs/2006.11239), DDIM (Song et al. 2021,
https://arxiv.org/abs/2010.02502), the cosine schedule (Nichol & Dhariwal 2021,
https://arxiv.org/abs/2102.09672), "trailing" timestep spacing (Lin et al. 2024,
https://arxiv.org/abs/2305.08891), v-prediction (Salimans & Ho 2022, https://arxiv.org/abs/2202.00512),
min-SNR-gamma loss weighting (Hang et al. 2023, https://arxiv.org/abs/2303.09556), classifier-free guidance (Ho &
Salimans 2022, https://arxiv.org/abs/2207.12598), the normalised guidance step (DexGrasp Anything,
protocols.md section 3.3); the scheduler interface follows diffusers
(https://github.com/huggingface/diffusers/blob/main/src/diffusers/schedulers/scheduling_ddpm.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Literal

import torch

__all__ = [
    "DiffusionConfig",
    "NoiseSchedule",
    "LossOutput",
    "training_loss",
    "StepOutput",
    "Scheduler",
    "DDPMScheduler",
    "DDIMScheduler",
    "Guidance",
    "classifier_free",
    "sample",
    "randn",
]

ModelFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


# ----------------------------------------------------------------------------------------------------------
# Config and noise schedule
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class DiffusionConfig:
    """The forward process and what the network predicts.

    Attributes
    ----------
    num_train_timesteps : int
        ``T``; timesteps are integers in ``[0, T)``.
    beta_schedule : {"linear", "cosine"}
        ``"linear"``: betas evenly spaced in ``[beta_start, beta_end]`` (DDPM); ``"cosine"``:
        ``abar(t) = cos^2(((t / T) + 0.008) / 1.008 * pi / 2)``, betas clipped at 0.999 (improved DDPM).
    beta_start, beta_end : float
        Linear-schedule endpoints (ignored by ``"cosine"``).
    prediction : {"epsilon", "v", "x0"}
        What the network predicts: the noise, the velocity ``sqrt(abar) eps - sqrt(1 - abar) x0`` or the clean
        sample.
    loss_weighting : {"none", "min_snr"}
        ``"none"``: the plain mean squared error of the prediction. ``"min_snr"``: each sample's error is
        weighted so that the loss equals ``min(SNR_t, gamma) |x0 - x0_hat|^2`` whatever the prediction
        (epsilon: ``min(SNR, gamma) / SNR``, v: ``min(SNR, gamma) / (SNR + 1)``, x0: ``min(SNR, gamma)``),
        ``SNR_t = abar_t / (1 - abar_t)``.
    min_snr_gamma : float
        ``gamma`` of ``"min_snr"``.
    clip_x0 : float or None
        Schedulers clamp the predicted clean sample to ``[-clip_x0, clip_x0]`` (normalised units) before
        computing the posterior; None: no clamping. Training losses always see the unclamped ``x0_hat``.
    """

    num_train_timesteps: int = 1000
    beta_schedule: Literal["linear", "cosine"] = "linear"
    beta_start: float = 1e-4
    beta_end: float = 0.02
    prediction: Literal["epsilon", "v", "x0"] = "epsilon"
    loss_weighting: Literal["none", "min_snr"] = "none"
    min_snr_gamma: float = 5.0
    clip_x0: float | None = None


PREDICTIONS = ("epsilon", "v", "x0")


def _gather(arr: torch.Tensor, t: torch.Tensor | int, like: torch.Tensor) -> torch.Tensor:
    """Entries ``arr[t]`` of a (T,) float64 table, in ``like``'s dtype and device, shaped (B, 1, ..., 1).

    ``t`` is an int (one value for the batch) or a (B,) tensor. Indexing happens on the table's device in
    float64; the result is cast before it moves, so tables may stay on the CPU (e.g. for MPS).
    """
    if isinstance(t, int):
        out = arr[t].reshape(1)  # (1,)
    else:
        out = arr[t.to(arr.device).long()].reshape(-1)  # (B,)
    out = out.to(like.dtype).to(like.device)
    return out.reshape(-1, *([1] * (like.ndim - 1)))  # (B or 1, 1, ..., 1)


class NoiseSchedule:
    """The tables of a discrete forward process, as float64 tensors.

    Attributes
    ----------
    cfg : DiffusionConfig
    betas, alphas, alphas_cumprod, alphas_cumprod_prev : Tensor
        (T,) each; ``alphas_cumprod_prev[0] = 1``.
    posterior_variance : Tensor
        (T,) variance of ``q(x_{t-1} | x_t, x_0)``: ``beta_t (1 - abar_{t-1}) / (1 - abar_t)`` (0 at t = 0).
    """

    def __init__(self, cfg: DiffusionConfig | None = None):
        self.cfg = cfg = cfg or DiffusionConfig()
        if cfg.prediction not in PREDICTIONS:
            raise ValueError(f"prediction = {cfg.prediction!r} is not one of {list(PREDICTIONS)}")
        if cfg.loss_weighting not in ("none", "min_snr"):
            raise ValueError(f"loss_weighting = {cfg.loss_weighting!r} is not one of ['none', 'min_snr']")
        if cfg.min_snr_gamma <= 0:
            raise ValueError(f"min_snr_gamma must be > 0, got {cfg.min_snr_gamma}")
        T = cfg.num_train_timesteps
        if T < 1:
            raise ValueError(f"num_train_timesteps must be >= 1, got {T}")
        if cfg.beta_schedule == "linear":
            betas = torch.linspace(cfg.beta_start, cfg.beta_end, T, dtype=torch.float64)  # (T,)
        elif cfg.beta_schedule == "cosine":
            s = 0.008
            steps = torch.arange(T + 1, dtype=torch.float64) / T  # (T + 1,)
            abar = torch.cos((steps + s) / (1 + s) * math.pi / 2) ** 2  # (T + 1,)
            betas = (1 - abar[1:] / abar[:-1]).clamp(max=0.999)  # (T,)
        else:
            raise ValueError(f"beta_schedule must be 'linear' or 'cosine', got {cfg.beta_schedule!r}")
        if not bool(((betas > 0) & (betas < 1)).all()):
            raise ValueError(f"betas must lie in (0, 1); got range [{betas.min():.3g}, {betas.max():.3g}]")
        self._set(betas)

    def _set(self, betas: torch.Tensor) -> None:
        self.betas = betas  # (T,)
        self.alphas = 1.0 - betas  # (T,)
        self.alphas_cumprod = torch.cumprod(self.alphas, dim=0)  # (T,)
        one = torch.ones(1, dtype=betas.dtype, device=betas.device)
        self.alphas_cumprod_prev = torch.cat([one, self.alphas_cumprod[:-1]])  # (T,)
        self.posterior_variance = betas * (1 - self.alphas_cumprod_prev) / (1 - self.alphas_cumprod)  # (T,)

    @property
    def num_train_timesteps(self) -> int:
        return self.betas.shape[0]

    @property
    def device(self) -> torch.device:
        return self.betas.device

    def to(self, device: torch.device | str) -> NoiseSchedule:
        """A copy with the tables on ``device`` (still float64; the device must support float64)."""
        out = object.__new__(NoiseSchedule)
        out.cfg = self.cfg
        out._set(self.betas.to(device))
        return out

    def abar(self, t: torch.Tensor | int, like: torch.Tensor) -> torch.Tensor:
        """``abar_t`` for int ``t`` or (B,) ``t``, shaped (B or 1, 1, ..., 1) like ``like``; -1 gives 1."""
        if isinstance(t, int) and t < 0:
            return torch.ones(1, *([1] * (like.ndim - 1)), dtype=like.dtype, device=like.device)
        return _gather(self.alphas_cumprod, t, like)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """(B, ...) clean samples, (B,) timesteps, (B, ...) noise -> (B, ...) ``sqrt(abar) x0 + sqrt(1 - abar) noise``."""
        a = self.abar(t, x0)  # (B, 1, ...)
        return a.sqrt() * x0 + (1 - a).sqrt() * noise

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor | int, eps: torch.Tensor) -> torch.Tensor:
        """(B, ...) noisy samples, timesteps, (B, ...) noise estimate -> (B, ...) ``(x_t - sqrt(1 - abar) eps) / sqrt(abar)``.

        Unclamped (``cfg.clip_x0`` is applied by the schedulers only).
        """
        a = self.abar(t, x_t)  # (B, 1, ...)
        return (x_t - (1 - a).sqrt() * eps) / a.sqrt()

    def snr(self, t: torch.Tensor | int, like: torch.Tensor) -> torch.Tensor:
        """``SNR_t = abar_t / (1 - abar_t)``, shaped (B or 1, 1, ..., 1) like ``like``."""
        a = self.abar(t, like)
        return a / (1 - a)

    def split_output(
        self, output: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor | int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The network's (B, ...) ``output`` at (B, ...) ``x_t`` -> ``(x0_hat, eps_hat)``, (B, ...) each.

        By ``cfg.prediction``: epsilon ``x0 = (x_t - sqrt(1 - a) eps) / sqrt(a)``; v ``x0 = sqrt(a) x_t -
        sqrt(1 - a) v``, ``eps = sqrt(1 - a) x_t + sqrt(a) v``; x0 ``eps = (x_t - sqrt(a) x0) / sqrt(1 - a)``.
        Unclamped.
        """
        a = self.abar(t, x_t)  # (B, 1, ...)
        p = self.cfg.prediction
        if p == "epsilon":
            return (x_t - (1 - a).sqrt() * output) / a.sqrt(), output
        if p == "v":
            return a.sqrt() * x_t - (1 - a).sqrt() * output, (1 - a).sqrt() * x_t + a.sqrt() * output
        return output, (x_t - a.sqrt() * output) / (1 - a).sqrt()

    def target(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """What the network is trained to output for (B, ...) ``x0`` noised by (B, ...) ``noise`` at (B,) ``t``."""
        p = self.cfg.prediction
        if p == "epsilon":
            return noise
        if p == "x0":
            return x0
        a = self.abar(t, x0)
        return a.sqrt() * noise - (1 - a).sqrt() * x0  # v

    def loss_weight(self, t: torch.Tensor) -> torch.Tensor:
        """(B,) per-sample weights of the squared prediction error (see :class:`DiffusionConfig`)."""
        ones = torch.ones(t.shape[0], dtype=torch.float64, device=t.device)
        if self.cfg.loss_weighting == "none":
            return ones
        snr = self.snr(t, ones).reshape(-1)  # (B,)
        clipped = snr.clamp(max=self.cfg.min_snr_gamma)
        p = self.cfg.prediction
        if p == "epsilon":
            return clipped / snr
        if p == "v":
            return clipped / (snr + 1)
        return clipped

    def posterior_mean(self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        """Mean of ``q(x_{t-1} | x_t, x_0)``: (B, ...) -> (B, ...).

        ``sqrt(abar_{t-1}) beta_t / (1 - abar_t) x0 + sqrt(alpha_t) (1 - abar_{t-1}) / (1 - abar_t) x_t``.
        """
        a, a_prev = _gather(self.alphas_cumprod, t, x_t), _gather(self.alphas_cumprod_prev, t, x_t)
        beta, alpha = _gather(self.betas, t, x_t), _gather(self.alphas, t, x_t)
        return (a_prev.sqrt() * beta * x0 + alpha.sqrt() * (1 - a_prev) * x_t) / (1 - a)


def randn(
    shape: Sequence[int],
    generator: torch.Generator,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Standard normal noise of ``shape`` from ``generator``, on ``device`` (default: the generator's).

    A CPU generator serving another device draws on the CPU and moves the result (reproducible across
    devices); a generator on the target device draws there. Other combinations raise.
    """
    if generator is None:
        raise ValueError("a torch.Generator is required (no global RNG); got None")
    device = torch.device(device) if device is not None else generator.device
    gdev = generator.device
    if gdev.type == device.type:
        return torch.randn(tuple(shape), generator=generator, device=device, dtype=dtype)
    if gdev.type == "cpu":
        return torch.randn(tuple(shape), generator=generator, dtype=dtype).to(device)
    raise ValueError(f"cannot draw noise for device {device} from a generator on {gdev}")


def _randint(high: int, size: int, generator: torch.Generator, device: torch.device) -> torch.Tensor:
    """(size,) integers uniform in [0, high) from ``generator``, on ``device`` (same rules as :func:`randn`)."""
    if generator is None:
        raise ValueError("a torch.Generator is required to draw timesteps (no global RNG); got None")
    if generator.device.type == device.type:
        return torch.randint(0, high, (size,), generator=generator, device=device)
    if generator.device.type == "cpu":
        return torch.randint(0, high, (size,), generator=generator).to(device)
    raise ValueError(f"cannot draw timesteps for device {device} from a generator on {generator.device}")


# ----------------------------------------------------------------------------------------------------------
# Training loss
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class LossOutput:
    """The result of :func:`training_loss`.

    Attributes
    ----------
    loss : Tensor
        () scalar to minimise: ``mean(weighted + extra_weight * extra)``.
    mse : Tensor
        (B,) per-sample mean squared error of the prediction (channel weights applied, no timestep weight).
    weighted : Tensor
        (B,) ``mse`` times the timestep weight of ``cfg.loss_weighting`` (equal to ``mse`` for ``"none"``).
    extra : Tensor or None
        (B,) per-sample extra loss on ``x0_hat`` (None without ``extra_loss``).
    t : Tensor
        (B,) int64 timesteps used.
    x0_hat : Tensor
        (B, ...) predicted clean samples (unclamped, differentiable w.r.t. the network).
    """

    loss: torch.Tensor
    mse: torch.Tensor
    extra: torch.Tensor | None
    t: torch.Tensor
    x0_hat: torch.Tensor
    weighted: torch.Tensor | None = None


def training_loss(
    model_fn: ModelFn,
    schedule: NoiseSchedule,
    x0: torch.Tensor,
    t: torch.Tensor | None = None,
    noise: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    extra_loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    extra_weight: float = 0.0,
    channel_weights: torch.Tensor | None = None,
    self_condition: bool = False,
) -> LossOutput:
    """The prediction loss ``w(t) mean(c * (model_fn(x_t, t) - target)^2)`` plus an optional loss on x0_hat.

    The target is the config's ``prediction`` (:meth:`NoiseSchedule.target`), ``w(t)`` its ``loss_weighting``
    (:meth:`NoiseSchedule.loss_weight`) and ``c`` the optional per-channel weights.

    Parameters
    ----------
    model_fn : callable
        ``(x_t (B, ...), t (B,) int64) -> output (B, ...)``.
    schedule : NoiseSchedule
    x0 : Tensor
        (B, ...) clean (normalised) samples.
    t : Tensor, optional
        (B,) timesteps; drawn uniformly in ``[0, T)`` from ``generator`` when None.
    noise : Tensor, optional
        (B, ...) noise; drawn from ``generator`` when None.
    generator : torch.Generator, optional
        Required when ``t`` or ``noise`` is None.
    extra_loss : callable, optional
        ``(x0_hat (B, ...), t (B,)) -> (B,)``, e.g. a physics loss on decoded point clouds, evaluated on the
        predicted clean sample (:meth:`NoiseSchedule.split_output`).
    extra_weight : float
        Weight of ``extra_loss`` in ``loss``.
    channel_weights : Tensor, optional
        Weights broadcast against ``x0``'s trailing dimensions (e.g. (Dg,) per feature channel); the squared
        error is averaged as ``sum(c e^2) / sum(c)``, so uniform weights leave the loss unchanged.
    self_condition : bool
        Self-conditioning: ``model_fn`` takes a third argument, an estimate of the clean sample. For half the
        samples (drawn from ``generator`` after ``t`` and the noise) it is the model's own estimate from a
        first, gradient-free pass; for the others zeros (what sampling passes at its first step).

    Returns
    -------
    LossOutput
        See its fields for shapes.
    """
    b = x0.shape[0]
    if t is None:
        t = _randint(schedule.num_train_timesteps, b, generator, x0.device)  # (B,)
    t = torch.as_tensor(t, device=x0.device).long()
    if t.shape != (b,):
        raise ValueError(f"t has shape {tuple(t.shape)}; expected ({b},)")
    if noise is None:
        noise = randn(x0.shape, generator, x0.device, x0.dtype)  # (B, ...)
    if noise.shape != x0.shape:
        raise ValueError(f"noise has shape {tuple(noise.shape)}; expected {tuple(x0.shape)}")
    x_t = schedule.q_sample(x0, t, noise)  # (B, ...)
    if self_condition:
        if generator is None:
            raise ValueError("self_condition needs a torch.Generator (no global RNG)")
        use = (torch.rand(b, generator=generator) < 0.5).to(x0.device)  # (B,)
        x_self = torch.zeros_like(x0)
        if bool(use.any()):
            with torch.no_grad():
                est = schedule.split_output(model_fn(x_t, t, x_self), x_t, t)[0]  # (B, ...)
            x_self = torch.where(use.reshape(-1, *([1] * (x0.ndim - 1))), est, x_self)
        out = model_fn(x_t, t, x_self)  # (B, ...)
    else:
        out = model_fn(x_t, t)  # (B, ...)
    if out.shape != x0.shape:
        raise ValueError(f"model_fn returned shape {tuple(out.shape)}; expected {tuple(x0.shape)}")
    err = (out - schedule.target(x0, noise, t)).pow(2)  # (B, ...)
    if channel_weights is None:
        mse = err.flatten(1).mean(dim=1)  # (B,)
    else:
        c = torch.as_tensor(channel_weights, dtype=err.dtype, device=err.device).expand_as(err[0])  # (...)
        mse = (err * c).flatten(1).sum(dim=1) / c.sum()  # (B,)
    weighted = mse * schedule.loss_weight(t).to(mse.dtype)  # (B,)
    x0_hat, _ = schedule.split_output(out, x_t, t)  # (B, ...)
    extra = None
    total = weighted
    if extra_loss is not None:
        extra = extra_loss(x0_hat, t)  # (B,)
        if extra.shape != (b,):
            raise ValueError(f"extra_loss returned shape {tuple(extra.shape)}; expected ({b},)")
        total = weighted + extra_weight * extra
    return LossOutput(total.mean(), mse, extra, t, x0_hat, weighted)


# ----------------------------------------------------------------------------------------------------------
# Schedulers
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class StepOutput:
    """The result of :meth:`Scheduler.step`.

    Attributes
    ----------
    prev_sample : Tensor
        (B, ...) ``x_{t_prev}``, the sample for the next (less noisy) timestep.
    pred_original_sample : Tensor
        (B, ...) predicted clean sample ``x0_hat`` from ``x_t`` (clamped if ``cfg.clip_x0`` is set).
    """

    prev_sample: torch.Tensor
    pred_original_sample: torch.Tensor


class Scheduler:
    """Shared interface: ``set_timesteps(n)``, descending ``timesteps``, ``step(...)``.

    Step coefficients are computed in float64 from the schedule's tables (Python floats), so the sample's
    dtype and device only matter for the tensor arithmetic.

    Parameters
    ----------
    schedule : NoiseSchedule
        The forward process the network was trained with.

    Attributes
    ----------
    timesteps : Tensor
        (num_inference_steps,) int64, strictly descending, in ``[0, T)``. "Trailing" spacing:
        ``round(T - i T / S) - 1`` for ``i = 0..S-1``, so sampling always starts at ``T - 1`` (the
        training prior) and, with all ``T`` steps, visits every timestep. Default: all ``T`` steps.
    """

    def __init__(self, schedule: NoiseSchedule):
        self.schedule = schedule
        self.set_timesteps(schedule.num_train_timesteps)

    def set_timesteps(self, num_inference_steps: int) -> None:
        """Choose ``num_inference_steps`` timesteps (see :attr:`timesteps`)."""
        T = self.schedule.num_train_timesteps
        if not 1 <= num_inference_steps <= T:
            raise ValueError(f"num_inference_steps = {num_inference_steps} must be in [1, {T}]")
        i = torch.arange(num_inference_steps, dtype=torch.float64)  # (S,)
        self.timesteps = torch.round(T - i * T / num_inference_steps).long() - 1  # (S,)
        self.num_inference_steps = num_inference_steps
        ts = self.timesteps.tolist()
        self._prev = dict(zip(ts, ts[1:] + [-1]))

    def prev_timestep(self, timestep: int) -> int:
        """The timestep after ``timestep`` in :attr:`timesteps` (-1 after the last: ``abar_{-1} = 1``)."""
        if timestep not in self._prev:
            raise ValueError(
                f"timestep {timestep} is not one of the {self.num_inference_steps} set timesteps"
            )
        return self._prev[timestep]

    def _abar(self, timestep: int) -> float:
        return 1.0 if timestep < 0 else float(self.schedule.alphas_cumprod[timestep])

    def step_variance(self, timestep: int) -> float:
        """DDPM posterior variance of the step ``t -> t_prev``: ``(1 - abar_prev) / (1 - abar_t) (1 - abar_t / abar_prev)``.

        Equals ``schedule.posterior_variance[t]`` when ``t_prev = t - 1``; 0 for the last step.
        """
        a, a_prev = self._abar(timestep), self._abar(self.prev_timestep(timestep))
        return (1 - a_prev) / (1 - a) * (1 - a / a_prev)

    def step(
        self,
        model_output: torch.Tensor,
        timestep: int | torch.Tensor,
        sample: torch.Tensor,
        generator: torch.Generator | None = None,
        guidance_grad: torch.Tensor | None = None,
        guidance_scale: float = 0.0,
        displacement: torch.Tensor | None = None,
    ) -> StepOutput:
        """One reverse step ``x_t -> x_{t_prev}``.

        Parameters
        ----------
        model_output : Tensor
            (B, ...) the network's output at ``x_t`` (its meaning is the schedule's ``prediction``).
        timestep : int or 0-d Tensor
            ``t``, one of :attr:`timesteps`.
        sample : Tensor
            (B, ...) ``x_t``.
        generator : torch.Generator, optional
            Source of the step's noise; required when the step adds noise.
        guidance_grad : Tensor, optional
            (B, ...) gradient of the guidance loss w.r.t. ``x_t`` (computed by the caller). The mean is
            shifted by ``-guidance_scale * Sigma_t * guidance_grad`` with ``Sigma_t`` =
            :meth:`step_variance`, the DDPM posterior variance of this step (for DDIM too).
        guidance_scale : float
        displacement : Tensor, optional
            (B, ...) added to the mean as it is (the normalised guidance step of :func:`sample`).

        Returns
        -------
        StepOutput
            ``prev_sample`` and ``pred_original_sample``, (B, ...) each.
        """
        t = int(timestep)
        a = self._abar(t)
        x0, eps = self.schedule.split_output(model_output, sample, t)  # (B, ...) each
        clip = self.schedule.cfg.clip_x0
        if clip is not None:
            x0 = x0.clamp(-clip, clip)
            eps = (sample - math.sqrt(a) * x0) / math.sqrt(1 - a)  # (B, ...) consistent with the clamped x0
        mean, std = self._mean_std(x0, eps, sample, t)  # (B, ...), float
        if guidance_grad is not None and guidance_scale != 0.0:
            if guidance_grad.shape != mean.shape:
                raise ValueError(
                    f"guidance_grad has shape {tuple(guidance_grad.shape)}; expected {tuple(mean.shape)}"
                )
            mean = mean - guidance_scale * self.step_variance(t) * guidance_grad
        if displacement is not None:
            if displacement.shape != mean.shape:
                raise ValueError(
                    f"displacement has shape {tuple(displacement.shape)}; expected {tuple(mean.shape)}"
                )
            mean = mean + displacement
        if std == 0.0:
            return StepOutput(mean, x0)
        z = randn(sample.shape, generator, sample.device, sample.dtype)  # (B, ...)
        return StepOutput(mean + std * z, x0)

    def _mean_std(
        self, x0: torch.Tensor, eps: torch.Tensor, sample: torch.Tensor, t: int
    ) -> tuple[torch.Tensor, float]:
        """(B, ...) mean of ``x_{t_prev}`` and the scalar standard deviation of its noise."""
        raise NotImplementedError


class DDPMScheduler(Scheduler):
    """Ancestral DDPM sampling with the posterior ("fixed small") variance.

    With fewer than ``T`` steps the step ``t -> t_prev`` uses ``beta' = 1 - abar_t / abar_prev`` (the
    respaced process), so the same code serves both.
    """

    def _mean_std(self, x0, eps, sample, t):
        a, a_prev = self._abar(t), self._abar(self.prev_timestep(t))
        beta = 1 - a / a_prev
        c0 = math.sqrt(a_prev) * beta / (1 - a)
        ct = math.sqrt(1 - beta) * (1 - a_prev) / (1 - a)
        return c0 * x0 + ct * sample, math.sqrt(self.step_variance(t))  # (B, ...), float


class DDIMScheduler(Scheduler):
    """DDIM sampling; ``eta = 0`` is deterministic, ``eta = 1`` has DDPM's step variance.

    Parameters
    ----------
    schedule : NoiseSchedule
    eta : float
        Noise scale: ``sigma_t = eta * sqrt(step_variance)``.

    Guidance uses the DDPM posterior variance of the step (:meth:`Scheduler.step_variance`) as
    ``Sigma_t`` whatever ``eta`` is (with ``eta = 0`` the step itself adds no noise).
    """

    def __init__(self, schedule: NoiseSchedule, eta: float = 0.0):
        if eta < 0:
            raise ValueError(f"eta must be >= 0, got {eta}")
        self.eta = eta
        super().__init__(schedule)

    def _mean_std(self, x0, eps, sample, t):
        a_prev = self._abar(self.prev_timestep(t))
        sigma2 = self.eta**2 * self.step_variance(t)
        mean = math.sqrt(a_prev) * x0 + math.sqrt(max(1 - a_prev - sigma2, 0.0)) * eps  # (B, ...)
        return mean, math.sqrt(sigma2)


# ----------------------------------------------------------------------------------------------------------
# Sampling loop
# ----------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Guidance:
    """Physics guidance for :func:`sample`.

    Attributes
    ----------
    loss_fn : callable
        ``(x0_hat (B, ...), t (B,) int64) -> (B,)`` per-sample loss (or a scalar).
    scale : float
        ``"posterior"``: the guidance scale ``s``; ``"normalized"``: the step length factor ``k``.
    t_min, t_max : int
        Active for timesteps ``t_min <= t <= t_max`` (low-noise steps are where it helps most).
    mode : {"posterior", "normalized"}
        ``"posterior"``: the mean moves by ``-s Sigma_t grad_{x_t} loss`` (``Sigma_t`` the step's DDPM
        posterior variance; the step to ``t = -1`` has none, so the last step is never guided).
        ``"normalized"`` (DexGrasp Anything's form, protocols.md section 3.3): the mean moves a fixed length
        ``k sqrt(d) sigma_t`` along ``-g / |g|`` per sample, ``d`` the sample's dimension and ``sigma_t =
        sqrt(1 - abar_t)`` the noise level of ``x_t`` (positive at every sampled step, the last included);
        a sample whose gradient is 0 does not move.
    grad : {"x0", "x_t"}
        ``"normalized"`` only: ``g`` is the loss gradient w.r.t. ``x0_hat`` (no backward pass through the
        network; the cheap default) or w.r.t. ``x_t`` through the network.
    """

    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
    scale: float
    t_min: int = 0
    t_max: int = 10**9
    mode: Literal["posterior", "normalized"] = "posterior"
    grad: Literal["x0", "x_t"] = "x0"

    def __post_init__(self):
        if self.mode not in ("posterior", "normalized"):
            raise ValueError(f"guidance mode must be 'posterior' or 'normalized', got {self.mode!r}")
        if self.grad not in ("x0", "x_t"):
            raise ValueError(f"guidance grad must be 'x0' or 'x_t', got {self.grad!r}")

    def active(self, timestep: int) -> bool:
        return self.scale != 0 and self.t_min <= timestep <= self.t_max


def classifier_free(conditional: torch.Tensor, unconditional: torch.Tensor, weight: float) -> torch.Tensor:
    """Classifier-free guidance: ``u + w (c - u)``, (B, ...) each -> (B, ...).

    ``w = 1`` is the conditional output, ``w = 0`` the unconditional one, ``w > 1`` extrapolates away from
    the unconditional prediction. Linear in the outputs, so it serves every ``prediction`` type.
    """
    if weight == 1.0:
        return conditional
    if weight == 0.0:
        return unconditional
    return unconditional + weight * (conditional - unconditional)


def _unit(g: torch.Tensor) -> torch.Tensor:
    """(B, ...) -> (B, ...) each sample divided by its norm (zero where the norm is 0)."""
    norm = g.flatten(1).norm(dim=1).reshape(-1, *([1] * (g.ndim - 1)))  # (B, 1, ...)
    return torch.where(norm > 0, g / norm.clamp_min(1e-30), torch.zeros_like(g))


def sample(
    model_fn: ModelFn,
    shape: Sequence[int],
    scheduler: Scheduler,
    generator: torch.Generator,
    guidance: Guidance | None = None,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
    self_condition: bool = False,
    x_start: torch.Tensor | None = None,
    t_start: int | None = None,
) -> torch.Tensor:
    """Run the reverse process from ``N(0, I)`` over ``scheduler.timesteps`` (or, with ``x_start``, from
    ``x_start`` noised to the first of them at or below ``t_start``: SDEdit).

    Parameters
    ----------
    model_fn : callable
        ``(x_t (B, ...), t (B,) int64) -> output (B, ...)`` (what it predicts is the schedule's config).
    shape : sequence of int
        ``(B, ...)``.
    scheduler : Scheduler
        With its timesteps set.
    generator : torch.Generator
        Source of all noise (initial and per step); the result is a deterministic function of its state.
    guidance : Guidance, optional
        Where active, the step is shifted (:class:`Guidance`); the model runs with gradients only when the
        gradient is taken w.r.t. ``x_t``, elsewhere under ``torch.no_grad()``.
    device : torch.device or str, optional
        Where the sample lives (default: the generator's device).
    dtype : torch.dtype
    self_condition : bool
        ``model_fn(x_t, t, x0_prev)``: each step is given the previous step's clean-sample estimate (zeros at the
        first step), as :func:`training_loss` trains it.
    x_start : Tensor, optional
        (B, ...) clean samples to start from (SDEdit, Meng et al. 2022): they are noised by
        :meth:`NoiseSchedule.q_sample` to ``t0``, the first of ``scheduler.timesteps`` at or below ``t_start``,
        and only the steps from ``t0`` down run. The noise comes from ``generator``.
    t_start : int, optional
        Required with ``x_start``; ``0 <= t_start < T``.

    Returns
    -------
    Tensor
        (B, ...) samples, detached.
    """
    timesteps = scheduler.timesteps.tolist()
    if x_start is None:
        x = randn(shape, generator, device, dtype)  # (B, ...)
    else:
        T = scheduler.schedule.num_train_timesteps
        if t_start is None or not 0 <= int(t_start) < T:
            raise ValueError(f"t_start = {t_start!r} must be in [0, {T}) when x_start is given")
        if tuple(x_start.shape) != tuple(shape):
            raise ValueError(f"x_start has shape {tuple(x_start.shape)}; expected {tuple(shape)}")
        timesteps = [t for t in timesteps if t <= int(t_start)]
        if not timesteps:
            raise ValueError(f"no sampling timestep is at or below t_start = {t_start}")
        x0 = x_start.to(device if device is not None else x_start.device, dtype)  # (B, ...)
        t0 = torch.full((x0.shape[0],), timesteps[0], dtype=torch.long, device=x0.device)
        x = scheduler.schedule.q_sample(x0, t0, randn(shape, generator, x0.device, dtype))  # (B, ...)
    prev = torch.zeros_like(x) if self_condition else None

    def call(x_in, t):
        return model_fn(x_in, t, prev) if self_condition else model_fn(x_in, t)

    b = x.shape[0]
    dim = math.prod(x.shape[1:])
    sched = scheduler.schedule
    for timestep in timesteps:
        t = torch.full((b,), timestep, dtype=torch.long, device=x.device)  # (B,)
        active = guidance is not None and guidance.active(timestep)
        grad = disp = None
        through_model = active and (guidance.mode == "posterior" or guidance.grad == "x_t")
        if through_model:
            with torch.enable_grad():
                x_in = x.detach().requires_grad_(True)
                out = call(x_in, t)  # (B, ...)
                loss = guidance.loss_fn(sched.split_output(out, x_in, t)[0], t)  # (B,) or ()
                (grad,) = torch.autograd.grad(loss.sum(), x_in)  # (B, ...)
            out = out.detach()
        else:
            with torch.no_grad():
                out = call(x, t)  # (B, ...)
            if active:  # normalised step, gradient w.r.t. x0_hat
                with torch.enable_grad():
                    x0 = sched.split_output(out, x, t)[0].detach().requires_grad_(True)
                    (grad,) = torch.autograd.grad(guidance.loss_fn(x0, t).sum(), x0)  # (B, ...)
        if active and guidance.mode == "normalized":
            sigma = math.sqrt(1.0 - float(sched.alphas_cumprod[timestep]))
            disp = -guidance.scale * math.sqrt(dim) * sigma * _unit(grad)  # (B, ...)
            grad = None
        step = scheduler.step(
            out,
            timestep,
            x,
            generator,
            guidance_grad=grad,
            guidance_scale=guidance.scale if grad is not None else 0.0,
            displacement=disp,
        )
        x = step.prev_sample.detach()
        if self_condition:
            prev = step.pred_original_sample.detach()
    return x
