data:
- runs/exp/tokens/intermash/barrett-435f248fe15f
- runs/exp/tokens/intermash/shadow-4761d21834c1
ratios: []
out: runs/exp/components-cpu/arms/_NEA/train
seed: 0
preset: cpu
model:
  nea: true
diffusion:
  num_train_timesteps: 1000
  beta_schedule: linear
  beta_start: 0.0001
  beta_end: 0.02
  prediction: epsilon
  clip_x0: null
sampling:
  sampler: ddim
  steps: 25
  eta: 0.0
  guidance: false
  guidance_scale: 1.0
  guidance_t_min: 0
  guidance_t_max: 400
batch_size: 64
max_steps: 300
max_minutes: 60.0
stop_at_step: 0
keep_steps: []
lr: 0.001
muon_lr: 0.02
muon: true
weight_decay: 0.01
warmup_steps: 100
grad_clip: 1.0
ema_decay: 0.999
physics_train: false
physics_weight: 0.1
physics_t_max: 400
physics:
  penetration: 1.0
  contact: 1.0
  self: 1.0
  resolution: 16
  contact_radius: 0.02
  self_margin: 0.01
  self_separation: 0.04
  sdf_resolution: 32
guidance_physics:
  penetration: 1.0
  contact: 1.0
  self: 1.0
  resolution: 16
  contact_radius: 0.02
  self_margin: 0.01
  self_separation: 0.04
  sdf_resolution: 32
holdout: 10
val_every: 75
checkpoint_every: 75
init_from: ''
accelerator: auto
devices: 1
num_nodes: 1
strategy: auto
num_workers: 0
threads: 0
progress: false
