# bench/generator_ablation.py plan: each lever of [Generator quality] on and off at equal training minutes.
# Every arm trains on the four hands' tokens of the shipped dataset (`intermash encode` into runs/tok/intermash/<hand>),
# with the cpu preset's schedule sized by max_steps below and stopped by --minutes.
train:
  - cpu
  - data=[runs/tok/intermash/allegro,runs/tok/intermash/barrett,runs/tok/intermash/human,runs/tok/intermash/shadow]
  - max_steps=650   # what fits 30 minutes at one thread beside another training (about 2.8 s per step)
  - val_every=250
  - checkpoint_every=250
  - diffusion.prediction=v
  - diffusion.loss_weighting=min_snr
  - diffusion.beta_schedule=cosine
  - cond_dropout=0.1
  - model.null_object=true
  - model.anchor_condition=true
reference: full
arms:
  full: {}
  objective_eps_linear:   # the old objective: epsilon prediction, linear schedule, no weighting
    train: [diffusion.prediction=epsilon, diffusion.loss_weighting=none, diffusion.beta_schedule=linear]
  no_min_snr:
    train: [diffusion.loss_weighting=none]
  x0_prediction:
    train: [diffusion.prediction=x0]
  no_anchor_condition:
    train: [model.anchor_condition=false]
  geometry_loss:
    train: [geometry_weight=0.01, geometry_t_max=500]
  physics_train:
    train: [physics_train=true, physics_weight=0.1, physics_t_max=400]
  rotation_weight_3:
    train: ["group_weights={hand.rotation: 3.0}"]
  anchor_normalization:   # token statistics per anchor and channel instead of pooled per channel
    train: [normalization=anchor]
  self_condition:   # the previous step's clean estimate as a second input (half the training batches)
    train: [model.self_condition=true]
