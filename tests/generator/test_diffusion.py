"""The diffusion process against closed forms: Gaussian data has an exact noise predictor.

For x0 ~ N(mu, diag(s^2)), x_t = sqrt(a) x0 + sqrt(1 - a) eps (a = abar_t) is Gaussian and
E[eps | x_t] = sqrt(1 - a) (x_t - sqrt(a) mu) / (a s^2 + 1 - a): affine in x_t. Every sampler step is then
affine in x_t plus Gaussian noise, so the moments of the sampler's output follow a scalar recursion per
dimension (``_sampler_moments``), which the Monte Carlo samples must match.
"""

from __future__ import annotations

import math

import pytest
import torch

from intermash_dit.diffusion import (
    DDIMScheduler,
    DDPMScheduler,
    DiffusionConfig,
    Guidance,
    NoiseSchedule,
    classifier_free,
    randn,
    sample,
    training_loss,
)

MU = torch.tensor([1.0, -0.5, 0.0, 2.0], dtype=torch.float64)
# s >= 0.5: below that the samplers' discretisation bias grows (DDIM-50 loses 13 % of the std at s = 0.2)
S = torch.tensor([0.5, 1.0, 0.7, 1.5], dtype=torch.float64)
N = 4000


@pytest.fixture(autouse=True)
def _one_thread():
    """These tensors are tiny: a second OpenMP thread only adds overhead (and stalls on a shared machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def schedule() -> NoiseSchedule:
    return NoiseSchedule(DiffusionConfig())


def exact_eps(schedule: NoiseSchedule):
    def fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = schedule.abar(t, x)  # (B, 1)
        return (1 - a).sqrt() * (x - a.sqrt() * MU) / (a * S**2 + 1 - a)

    return fn


def _sampler_moments(schedule, scheduler, scale=0.0, target=None, t_min=0, t_max=10**9):
    """Exact per-dimension mean and std of ``sample(exact_eps, ...)`` (initial N(0, 1)), from the recursion.

    With eps(x) = e1 x + e0 and x0(x) = k1 x + k0, a step maps x -> A x + b + std z, so the mean m and
    variance v evolve as m <- A m + b, v <- A^2 v + std^2. Guidance with loss 0.5 |x0 - target|^2 adds
    -scale * Sigma * k1 (x0(x) - target) to the mean.
    """
    ab = schedule.alphas_cumprod
    ts = scheduler.timesteps.tolist()
    m, v = torch.zeros_like(MU), torch.ones_like(MU)
    for i, t in enumerate(ts):
        a = float(ab[t])
        ap = float(ab[ts[i + 1]]) if i + 1 < len(ts) else 1.0
        beta = 1 - a / ap
        sigma2 = (1 - ap) / (1 - a) * beta  # DDPM posterior variance of the step
        e1 = math.sqrt(1 - a) / (a * S**2 + 1 - a)
        e0 = -e1 * math.sqrt(a) * MU
        k1 = (1 - math.sqrt(1 - a) * e1) / math.sqrt(a)
        k0 = -math.sqrt(1 - a) * e0 / math.sqrt(a)
        if isinstance(scheduler, DDIMScheduler):  # eta = 0
            A = math.sqrt(ap) * k1 + math.sqrt(1 - ap) * e1
            b = math.sqrt(ap) * k0 + math.sqrt(1 - ap) * e0
            std2 = 0.0
        else:
            c0, ct = math.sqrt(ap) * beta / (1 - a), math.sqrt(1 - beta) * (1 - ap) / (1 - a)
            A, b, std2 = c0 * k1 + ct, c0 * k0, sigma2
        if scale and t_min <= t <= t_max:
            A = A - scale * sigma2 * k1 * k1
            b = b - scale * sigma2 * k1 * (k0 - target)
        m, v = A * m + b, A * A * v + std2
    return m, v.sqrt()


def _draw(schedule, scheduler, seed=0, guidance=None, n=N):
    g = torch.Generator().manual_seed(seed)
    return sample(exact_eps(schedule), (n, 4), scheduler, g, guidance=guidance, dtype=torch.float64)


# -- schedule --------------------------------------------------------------------------------------------


def test_linear_schedule_tables(schedule):
    T = 1000
    b = schedule.betas
    assert b.dtype == torch.float64 and b.shape == (T,)
    assert b[0].item() == pytest.approx(1e-4) and b[-1].item() == pytest.approx(0.02)
    abar = torch.cumprod(1 - b, 0)
    torch.testing.assert_close(schedule.alphas_cumprod, abar, rtol=0, atol=1e-15)
    # q(x_{t-1} | x_t, x0) by Gaussian conditioning of (x_{t-1}, x_t) given x0
    t = 500
    a, ap, al = abar[t], abar[t - 1], 1 - b[t]
    cond_var = (1 - ap) - al * (1 - ap) ** 2 / (1 - a)
    assert schedule.posterior_variance[t].item() == pytest.approx(cond_var.item(), rel=1e-12)
    x0 = torch.tensor([[0.3, -1.2]], dtype=torch.float64)
    xt = torch.tensor([[0.7, 0.1]], dtype=torch.float64)
    expected = ap.sqrt() * x0 + al.sqrt() * (1 - ap) / (1 - a) * (xt - a.sqrt() * x0)
    tt = torch.tensor([t])
    torch.testing.assert_close(schedule.posterior_mean(x0, xt, tt), expected, rtol=1e-12, atol=1e-12)


def test_cosine_schedule_matches_formula():
    sched = NoiseSchedule(DiffusionConfig(beta_schedule="cosine"))

    def f(t):
        return math.cos((t / 1000 + 0.008) / 1.008 * math.pi / 2) ** 2

    for t in (0, 250, 700):
        assert sched.alphas_cumprod[t].item() == pytest.approx(f(t + 1) / f(0), rel=1e-9)
    assert sched.betas.max().item() == pytest.approx(0.999)  # the last beta is clipped


def test_bad_configs_raise():
    with pytest.raises(ValueError, match="'score'"):
        NoiseSchedule(DiffusionConfig(prediction="score"))
    with pytest.raises(ValueError, match="'p2'"):
        NoiseSchedule(DiffusionConfig(loss_weighting="p2"))
    with pytest.raises(ValueError, match="'quadratic'"):
        NoiseSchedule(DiffusionConfig(beta_schedule="quadratic"))


def test_q_sample_and_predict_x0_invert(schedule):
    g = torch.Generator().manual_seed(3)
    x0 = torch.randn(5, 7, 3, generator=g, dtype=torch.float64)
    eps = torch.randn(5, 7, 3, generator=g, dtype=torch.float64)
    t = torch.tensor([0, 10, 400, 998, 999])
    xt = schedule.q_sample(x0, t, eps)
    a = schedule.alphas_cumprod[t].reshape(-1, 1, 1)
    torch.testing.assert_close(xt, a.sqrt() * x0 + (1 - a).sqrt() * eps)
    torch.testing.assert_close(schedule.predict_x0(xt, t, eps), x0, rtol=1e-9, atol=1e-9)


# -- schedulers ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [DDPMScheduler, DDIMScheduler])
def test_set_timesteps(schedule, cls):
    sch = cls(schedule)
    assert sch.timesteps.tolist() == list(range(999, -1, -1))  # default: every step
    for n in (1, 3, 50, 1000):
        sch.set_timesteps(n)
        ts = sch.timesteps
        assert ts.shape == (n,) and ts.dtype == torch.int64
        assert ts[0].item() == 999 and ts.min().item() >= 0
        assert bool((ts[1:] < ts[:-1]).all())
    sch.set_timesteps(50)
    assert sch.timesteps.tolist() == [999 - 20 * i for i in range(50)]
    sch.set_timesteps(3)
    assert sch.timesteps.tolist() == [999, 666, 332]  # round(1000 - i * 333.33) - 1
    for bad in (0, 1001):
        with pytest.raises(ValueError, match=str(bad)):
            sch.set_timesteps(bad)


def test_full_ddpm_step_variance_is_posterior_variance(schedule):
    sch = DDPMScheduler(schedule)
    for t in (1, 100, 999):
        assert sch.step_variance(t) == pytest.approx(schedule.posterior_variance[t].item(), rel=1e-12)
    assert sch.step_variance(0) == 0.0


def test_ddim_eta_one_equals_ddpm(schedule):
    """Song et al.: DDIM with eta = 1 is the DDPM step (same mean, same variance)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(6, 4, generator=g, dtype=torch.float64)
    eps = torch.randn(6, 4, generator=g, dtype=torch.float64)
    ddpm, ddim = DDPMScheduler(schedule), DDIMScheduler(schedule, eta=1.0)
    for s in (ddpm, ddim):
        s.set_timesteps(25)
    t = int(ddpm.timesteps[5])
    a = ddpm.step(eps, t, x, torch.Generator().manual_seed(7)).prev_sample
    b = ddim.step(eps, t, x, torch.Generator().manual_seed(7)).prev_sample
    torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)


def test_step_guidance_shift_and_clip(schedule):
    sch = DDIMScheduler(schedule)
    sch.set_timesteps(50)
    t = 199
    g = torch.Generator().manual_seed(1)
    x = torch.randn(3, 5, generator=g, dtype=torch.float64)
    eps = torch.randn(3, 5, generator=g, dtype=torch.float64)
    grad = torch.randn(3, 5, generator=g, dtype=torch.float64)
    plain = sch.step(eps, t, x)
    guided = sch.step(eps, t, x, guidance_grad=grad, guidance_scale=2.5)
    a, ap = schedule.alphas_cumprod[199], schedule.alphas_cumprod[179]
    sigma = ((1 - ap) / (1 - a) * (1 - a / ap)).item()
    torch.testing.assert_close(guided.prev_sample - plain.prev_sample, -2.5 * sigma * grad)
    torch.testing.assert_close(plain.pred_original_sample, schedule.predict_x0(x, t, eps))

    clipped = DDIMScheduler(NoiseSchedule(DiffusionConfig(clip_x0=0.5)))
    clipped.set_timesteps(50)
    out = clipped.step(eps * 30, t, x)  # large eps -> large |x0_hat|
    torch.testing.assert_close(out.pred_original_sample, schedule.predict_x0(x, t, eps * 30).clamp(-0.5, 0.5))
    assert out.pred_original_sample.abs().max().item() == 0.5


# -- sampling the Gaussian -------------------------------------------------------------------------------


@pytest.mark.parametrize("cls, steps", [(DDPMScheduler, 1000), (DDIMScheduler, 50)])
def test_exact_predictor_recovers_gaussian(schedule, cls, steps):
    """Samples match the sampler's exact moments to Monte Carlo precision and the data to a stated bias.

    Monte Carlo: with N = 4000 the standard error of a mean is s / sqrt(N) = 0.016 s and of a std
    s / sqrt(2 N) = 0.011 s; we allow 4 standard errors. Discretisation bias (from the recursion, for
    s in [0.5, 1.5]): DDPM-1000 loses <= 1 % of the std, DDIM-50 <= 6 %; means are unbiased to < 0.01 s.
    """
    sch = cls(schedule)
    sch.set_timesteps(steps)
    x = _draw(schedule, sch)
    mean, std = x.mean(0), x.std(0)
    m_exact, s_exact = _sampler_moments(schedule, sch)
    se_mean, se_std = S / math.sqrt(N), S / math.sqrt(2 * N)
    assert bool(((mean - m_exact).abs() < 4 * se_mean).all()), (mean, m_exact)
    assert bool(((std - s_exact).abs() < 4 * se_std).all()), (std, s_exact)
    bias = 0.01 if cls is DDPMScheduler else 0.06
    assert bool(((s_exact / S - 1).abs() < bias).all()), s_exact / S
    assert bool(((mean - MU).abs() < 4 * se_mean + 0.01 * S).all()), (mean, MU)
    assert bool(((std / S - 1).abs() < 4 / math.sqrt(2 * N) + bias).all()), std / S


def test_sampling_is_deterministic_given_the_generator(schedule):
    for sch in (DDPMScheduler(schedule), DDIMScheduler(schedule, eta=0.5)):
        sch.set_timesteps(20)
        a, b, c = _draw(schedule, sch, 0, n=64), _draw(schedule, sch, 0, n=64), _draw(schedule, sch, 1, n=64)
        assert torch.equal(a, b)
        assert (a - c).abs().max().item() > 0.1


def test_guidance_pulls_toward_target(schedule):
    """Loss 0.5 |x0_hat - target|^2 on t <= 300: the guided mean matches the recursion and moves to target."""
    sch = DDPMScheduler(schedule)
    sch.set_timesteps(100)
    target = MU + 2.0
    calls = []

    def loss_fn(x0_hat, t):
        calls.append(torch.is_grad_enabled())
        return 0.5 * (x0_hat - target).pow(2).sum(-1)  # (B,)

    guidance = Guidance(loss_fn, scale=2.0, t_min=0, t_max=300)
    plain = _draw(schedule, sch, 0, n=2000).mean(0)
    guided = _draw(schedule, sch, 0, guidance, n=2000).mean(0)
    m_exact, _ = _sampler_moments(schedule, sch, scale=2.0, target=target, t_max=300)
    assert len(calls) == 30 and all(calls)  # active exactly at t = 299, 289, ..., 9 (t = 999 - 10 i)
    se = 4 * S / math.sqrt(2000)
    assert bool(((guided - m_exact).abs() < se).all()), (guided, m_exact)
    assert bool(((plain - MU).abs() < se).all()), plain
    # the recursion moves the mean by 0.59, 1.31, 0.94, 1.62 of the 2.0 gap (less where s is small)
    torch.testing.assert_close(
        m_exact - MU, torch.tensor([0.593, 1.313, 0.939, 1.620]).double(), atol=5e-3, rtol=0
    )
    assert bool((guided - plain > 0.5).all()), guided - plain


def test_inactive_guidance_is_bit_identical_and_gradient_free(schedule):
    sch = DDIMScheduler(schedule)
    sch.set_timesteps(10)
    grad_modes = []

    def model(x, t):
        grad_modes.append(torch.is_grad_enabled())
        return exact_eps(schedule)(x, t)

    def loss_fn(x0_hat, t):
        raise AssertionError("guidance must not run outside [t_min, t_max]")

    g0, g1 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    a = sample(model, (16, 4), sch, g0, dtype=torch.float64)
    b = sample(model, (16, 4), sch, g1, Guidance(loss_fn, 1.0, t_min=1000, t_max=2000), dtype=torch.float64)
    assert torch.equal(a, b)
    assert grad_modes == [False] * 20


# -- training loss ---------------------------------------------------------------------------------------


def test_training_loss_of_the_exact_predictor(schedule):
    """E[mse] is a s^2 / (a s^2 + 1 - a) (per dim) for the exact predictor and 1 for the zero predictor."""
    t = torch.arange(1000).repeat(4)  # (4000,): every timestep 4 times
    g = torch.Generator().manual_seed(0)
    x0 = MU + S * torch.randn(t.shape[0], 4, generator=g, dtype=torch.float64)
    noise = torch.randn(x0.shape, generator=g, dtype=torch.float64)
    exact = training_loss(exact_eps(schedule), schedule, x0, t=t, noise=noise)
    zero = training_loss(lambda x, tt: torch.zeros_like(x), schedule, x0, t=t, noise=noise)
    a = schedule.alphas_cumprod[t][:, None]  # (4000, 1)
    expected_exact = (a * S**2 / (a * S**2 + 1 - a)).mean().item()
    # 16000 squared normals: standard error of the mean sqrt(2 / 16000) = 0.011 for the zero predictor
    assert zero.loss.item() == pytest.approx(1.0, abs=0.045)
    assert exact.loss.item() == pytest.approx(expected_exact, abs=0.045)
    margin = 1.0 - expected_exact
    assert zero.loss.item() - exact.loss.item() == pytest.approx(margin, abs=0.03)
    assert margin > 0.3


def test_training_loss_draws_t_and_noise_and_adds_extra(schedule):
    x0 = MU.repeat(8, 1)  # (8, 4)
    fn = exact_eps(schedule)

    def extra(x0_hat, t):
        return (x0_hat - MU).pow(2).sum(-1)  # (B,)

    out = training_loss(
        fn, schedule, x0, generator=torch.Generator().manual_seed(4), extra_loss=extra, extra_weight=0.5
    )
    again = training_loss(fn, schedule, x0, generator=torch.Generator().manual_seed(4))
    assert torch.equal(out.t, again.t) and out.t.dtype == torch.int64
    assert out.t.min().item() >= 0 and out.t.max().item() < 1000 and len(set(out.t.tolist())) > 1
    torch.testing.assert_close(out.loss, (out.mse + 0.5 * out.extra).mean())
    torch.testing.assert_close(out.extra, (out.x0_hat - MU).pow(2).sum(-1))
    # the draws are t first, then the noise: replaying them reproduces x_t and x0_hat
    g = torch.Generator().manual_seed(4)
    t = torch.randint(0, 1000, (8,), generator=g)
    noise = torch.randn(8, 4, generator=g, dtype=torch.float64)
    xt = schedule.q_sample(x0, t, noise)
    torch.testing.assert_close(out.x0_hat, schedule.predict_x0(xt, t, fn(xt, t)))
    with pytest.raises(ValueError, match="Generator"):
        training_loss(fn, schedule, x0)


def test_randn_uses_the_generator():
    a = randn((3, 2), torch.Generator().manual_seed(9), "cpu", torch.float64)
    b = torch.randn(3, 2, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="Generator"):
        randn((3,), None)


# -- prediction types, loss weighting, normalised guidance, classifier-free guidance -----------------------


def exact_output(schedule: NoiseSchedule):
    """The exact predictor of the Gaussian data in the schedule's own prediction type (closed form)."""

    def fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = schedule.abar(t, x)  # (B, 1)
        eps = (1 - a).sqrt() * (x - a.sqrt() * MU) / (a * S**2 + 1 - a)
        x0 = (x - (1 - a).sqrt() * eps) / a.sqrt()
        p = schedule.cfg.prediction
        return eps if p == "epsilon" else x0 if p == "x0" else a.sqrt() * eps - (1 - a).sqrt() * x0

    return fn


@pytest.mark.parametrize("prediction", ["epsilon", "v", "x0"])
def test_each_prediction_type_recovers_a_known_sample_at_small_t(prediction):
    """A network that outputs the exact target for a known (x0, eps) gives back x0 and eps at small and large t."""
    sched = NoiseSchedule(DiffusionConfig(prediction=prediction, beta_schedule="cosine"))
    g = torch.Generator().manual_seed(11)
    x0 = torch.randn(6, 5, 3, generator=g, dtype=torch.float64)
    eps = torch.randn(6, 5, 3, generator=g, dtype=torch.float64)
    t = torch.tensor([0, 1, 5, 20, 500, 990])
    xt = sched.q_sample(x0, t, eps)
    a = sched.alphas_cumprod[t].reshape(-1, 1, 1)
    # the target by hand, not by sched.target
    want = {"epsilon": eps, "x0": x0, "v": a.sqrt() * eps - (1 - a).sqrt() * x0}[prediction]
    torch.testing.assert_close(sched.target(x0, eps, t), want, rtol=0, atol=1e-12)
    x0_hat, eps_hat = sched.split_output(want, xt, t)
    torch.testing.assert_close(x0_hat, x0, rtol=0, atol=1e-9)
    torch.testing.assert_close(eps_hat, eps, rtol=0, atol=1e-6)  # eps from x0 at t = 0 divides by sqrt(1 - a)
    # one DDIM step from the smallest sampled t lands on x0 itself (abar_{-1} = 1)
    sch = DDIMScheduler(sched)
    sch.set_timesteps(50)
    t_last = int(sch.timesteps[-1])
    xt_last = sched.q_sample(x0, torch.full((6,), t_last), eps)
    a_last = float(sched.alphas_cumprod[t_last])
    out = {"epsilon": eps, "x0": x0, "v": math.sqrt(a_last) * eps - math.sqrt(1 - a_last) * x0}[prediction]
    torch.testing.assert_close(sch.step(out, t_last, xt_last).prev_sample, x0, rtol=0, atol=1e-9)


@pytest.mark.parametrize("prediction", ["v", "x0"])
def test_other_predictions_sample_the_gaussian_like_epsilon(prediction, schedule):
    """The same exact predictor expressed as v or x0 gives the epsilon sampler's samples (same noise)."""
    other = NoiseSchedule(DiffusionConfig(prediction=prediction))
    for cls, steps in ((DDIMScheduler, 50), (DDPMScheduler, 100)):
        a_sch, b_sch = cls(schedule), cls(other)
        a_sch.set_timesteps(steps)
        b_sch.set_timesteps(steps)
        a = sample(
            exact_eps(schedule), (256, 4), a_sch, torch.Generator().manual_seed(2), dtype=torch.float64
        )
        b = sample(
            exact_output(other), (256, 4), b_sch, torch.Generator().manual_seed(2), dtype=torch.float64
        )
        torch.testing.assert_close(a, b, rtol=1e-7, atol=1e-7)


def test_min_snr_weights_equal_the_x0_error_weight():
    """min-SNR: every prediction type's weighted error equals min(SNR, gamma) |x0 - x0_hat|^2."""
    g = torch.Generator().manual_seed(5)
    x0 = torch.randn(7, 4, generator=g, dtype=torch.float64)
    noise = torch.randn(7, 4, generator=g, dtype=torch.float64)
    t = torch.tensor([0, 3, 50, 200, 500, 800, 999])
    wrong = torch.randn(7, 4, generator=g, dtype=torch.float64)  # some other clean-sample estimate
    ab = NoiseSchedule(DiffusionConfig()).alphas_cumprod[t]
    snr = ab / (1 - ab)
    want = torch.minimum(snr, torch.full_like(snr, 5.0)) * (wrong - x0).pow(2).mean(1)
    for prediction in ("epsilon", "v", "x0"):
        sched = NoiseSchedule(
            DiffusionConfig(prediction=prediction, loss_weighting="min_snr", min_snr_gamma=5.0)
        )
        xt = sched.q_sample(x0, t, noise)
        a = ab.reshape(-1, 1)
        eps_w = (xt - a.sqrt() * wrong) / (1 - a).sqrt()  # the noise estimate that goes with x0_hat = wrong
        out = {"epsilon": eps_w, "x0": wrong, "v": a.sqrt() * eps_w - (1 - a).sqrt() * wrong}[prediction]
        res = training_loss(lambda x, tt, o=out: o, sched, x0, t=t, noise=noise)
        torch.testing.assert_close(res.weighted, want, rtol=1e-6, atol=1e-12)
        torch.testing.assert_close(res.x0_hat, wrong, rtol=0, atol=1e-8)


def test_channel_weights_average_the_squared_error():
    sched = NoiseSchedule(DiffusionConfig(prediction="x0"))
    x0 = torch.zeros(2, 3, 2, dtype=torch.float64)
    out = torch.tensor([[[1.0, 2.0]] * 3, [[0.0, 1.0]] * 3], dtype=torch.float64)  # (2, 3, 2)
    t = torch.tensor([10, 20])
    res = training_loss(
        lambda x, tt: out,
        sched,
        x0,
        t=t,
        noise=torch.zeros_like(x0),
        channel_weights=torch.tensor([3.0, 1.0]),
    )
    # per token: (3 * 1 + 1 * 4) / 4 = 1.75 and (0 + 1) / 4 = 0.25
    torch.testing.assert_close(res.mse, torch.tensor([1.75, 0.25], dtype=torch.float64))


def test_classifier_free_combination():
    c = torch.tensor([[1.0, 3.0]])
    u = torch.tensor([[0.0, 1.0]])
    assert torch.equal(classifier_free(c, u, 0.0), u)
    assert torch.equal(classifier_free(c, u, 1.0), c)
    torch.testing.assert_close(classifier_free(c, u, 2.5), torch.tensor([[2.5, 6.0]]))


def test_normalized_guidance_moves_a_fixed_length_along_the_gradient(schedule):
    """DGA's step: the mean moves k sqrt(d) sigma_t along -g/|g|; samples with zero gradient do not move."""
    sch = DDIMScheduler(schedule)
    sch.set_timesteps(5)
    target = torch.tensor([3.0, 0.0, 0.0, 0.0], dtype=torch.float64)

    def loss_fn(x0_hat, t):  # only the first sample has a gradient
        mask = torch.zeros(x0_hat.shape[0], 1, dtype=x0_hat.dtype)
        mask[0] = 1.0
        return 0.5 * ((x0_hat - target) * mask).pow(2).sum(-1)

    last = int(sch.timesteps[-1])
    k = 0.05
    guided = Guidance(loss_fn, k, t_min=last, t_max=last, mode="normalized")
    a = sample(exact_eps(schedule), (3, 4), sch, torch.Generator().manual_seed(1), dtype=torch.float64)
    b = sample(
        exact_eps(schedule), (3, 4), sch, torch.Generator().manual_seed(1), guided, dtype=torch.float64
    )
    # DDIM (eta 0): only the last step is guided; it ends at x0, so the output moved by the displacement itself
    sigma = math.sqrt(1 - float(schedule.alphas_cumprod[last]))
    step = b - a
    torch.testing.assert_close(step[1:], torch.zeros(2, 4, dtype=torch.float64))
    assert step[0].norm().item() == pytest.approx(k * math.sqrt(4) * sigma, rel=1e-9)
    # the direction is -(x0_hat - target) at the last step: x0_hat there is the unguided a[0] (DDIM's last x0)
    direction = (target - a[0]) / (target - a[0]).norm()
    torch.testing.assert_close(step[0] / step[0].norm(), direction, rtol=0, atol=1e-9)
