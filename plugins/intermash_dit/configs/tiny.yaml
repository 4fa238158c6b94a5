# intermash train tiny  (intermash train tiny data=[tokens/allegro,tokens/barrett] [key=value ...])
preset: tiny
batch_size: 16
max_steps: 200
checkpoint_every: 100
val_every: 100
sampling:
  sampler: ddim
  steps: 50
