# intermash train cpu  (intermash train cpu data=[tokens/allegro,tokens/barrett] [key=value ...])
# About 1.5 s per step on 2 CPU cores (3 hands, batch 64): the hour-long budget reaches 1600-1700 of the
# 2400 steps of the schedule (the shipped checkpoint, data/checkpoints/intermash-dit-cpu, was trained so).
preset: cpu
batch_size: 64
max_steps: 2400
max_minutes: 60
warmup_steps: 100
checkpoint_every: 200
val_every: 200
sampling:
  sampler: ddim
  steps: 16  # DDIM: 16-step samples of the shipped checkpoint score as the 50-step ones (docs/generator.md)
