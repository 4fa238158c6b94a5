# bench/generator_ablation.py plan: sampling-time levers on one trained checkpoint (equal training by construction;
# the seconds per grasp differ and are reported). CKPT is replaced by the checkpoint under study.
train: []
reference: ddim16
arms:
  ddim16: {ckpt: CKPT, sampling: {sampler: ddim, steps: 16, cfg_scale: 1.0}}
  cfg1.5: {ckpt: CKPT, sampling: {sampler: ddim, steps: 16, cfg_scale: 1.5}}
  cfg2.5: {ckpt: CKPT, sampling: {sampler: ddim, steps: 16, cfg_scale: 2.5}}
  ddim32: {ckpt: CKPT, sampling: {sampler: ddim, steps: 32, cfg_scale: 1.0}}
  ddpm32: {ckpt: CKPT, sampling: {sampler: ddpm, steps: 32, cfg_scale: 1.0}}
  guided_k0.05: {ckpt: CKPT, sampling: {sampler: ddim, steps: 16, guidance: true, guidance_mode: normalized, guidance_scale: 0.05, guidance_t_max: 400, guidance_weights: {penetration: 0.0, penetration_mean: 1.0, contact: 0.0, self: 0.0}}}
  guided_k0.1: {ckpt: CKPT, sampling: {sampler: ddim, steps: 16, guidance: true, guidance_mode: normalized, guidance_scale: 0.1, guidance_t_max: 400, guidance_weights: {penetration: 0.0, penetration_mean: 1.0, contact: 0.0, self: 0.0}}}
  guided_ddpm_k0.05: {ckpt: CKPT, sampling: {sampler: ddpm, steps: 32, guidance: true, guidance_mode: normalized, guidance_scale: 0.05, guidance_t_max: 400, guidance_weights: {penetration: 0.0, penetration_mean: 1.0, contact: 0.0, self: 0.0}}}
