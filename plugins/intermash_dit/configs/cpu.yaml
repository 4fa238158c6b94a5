# intermash train cpu  (intermash train cpu data=[tokens/allegro,tokens/barrett] [key=value ...])
preset: cpu
batch_size: 64
max_steps: 6000
checkpoint_every: 500
val_every: 500
sampling:
  sampler: ddim
  steps: 50
