# intermash train base  (intermash train base data=[tokens/allegro,tokens/barrett] [key=value ...])
preset: base
batch_size: 256
max_steps: 200000
checkpoint_every: 5000
val_every: 5000
sampling:
  sampler: ddim
  steps: 50
