# intermash-synth-v1 recipe for the allegro hand: `intermash data synth --config THIS --out DIR --devices 2`
# (make data runs every hand's recipe, then packs the runs into data/intermash-synth-v1). Decisions: docs/data.md.
hand: allegro
objects: primitives
split: train            # the 55 built-in train objects
per_object: 24
seed: 0
protocol: dro           # the filter: SAPIEN D(R,O) protocol (dro.yaml, closing_rule: motion)
workers: 1              # simulation workers per process (two processes with --devices 2)
batch_objects: 7        # 7 objects x 24 candidates optimised together (8 chunks: 4 per process)
threads: 1
recheck: true
synthesis:
  iterations: 1000
