# intermash train cpu  (intermash train cpu data=[tokens/allegro,tokens/barrett] [key=value ...])
# About 1.0-1.2 s per step with 2 torch threads on 2 idle CPU cores (4 hands, batch 64), 1.8 s with 1 thread: the
# hour-long budget reaches the 2400 steps of the schedule on an idle machine, so the learning rate anneals.
# The recipe is the one the generator ablation chose (docs/generator.md "Ablation"): v-prediction, min-SNR
# weighting, the cosine schedule, 10 % object-condition dropout with a null object (classifier-free guidance
# at sampling), the object token added to the hand token at the same anchor. The shipped checkpoint,
# data/checkpoints/intermash-dit-cpu, was trained with it (longer: its README).
preset: cpu
batch_size: 64
max_steps: 2400
max_minutes: 60
warmup_steps: 100
checkpoint_every: 250
val_every: 250
cond_dropout: 0.1
model:
  null_object: true
  anchor_condition: true
diffusion:
  prediction: v
  loss_weighting: min_snr
  beta_schedule: cosine
sampling:
  sampler: ddim
  steps: 16  # DDIM 16 (docs/generator.md)
  # retrieval-seeded: each sample starts from a training grasp of the 3 nearest training objects, noised to
  # t = 300 (docs/generator.md "Retrieval-seeded sampling"); init: noise samples from pure noise
  init: retrieval
  init_t: 300
  init_neighbours: 3
