# intermash-synth-v1 recipe for the human hand: `intermash data synth --config THIS --out DIR --devices 2`
# (make data runs every hand's recipe, then packs the runs into data/intermash-synth-v1). Decisions: docs/data.md.
hand: human
objects: primitives
split: train            # the 55 built-in train objects
per_object: 22
seed: 0
protocol: dro           # the filter: SAPIEN D(R,O) protocol (dro.yaml, closing_rule: motion)
workers: 1              # simulation workers per process (two processes with --devices 2)
batch_objects: 7        # 7 objects x 22 candidates optimised together (8 chunks: 4 per process)
threads: 1
recheck: true
synthesis:
  iterations: 1000
  # the initial hand: thumb opposed, fingers' middle joints flexed, spread fingers (as DexGraspNet's Shadow
  # initialisation), instead of the flat template; measured in docs/data.md (14.8 % -> 56 % accepted)
  init_joints:
    thumb1_abd: 0.0
    thumb1_flex: 0.9
    thumb2: 0.2
    thumb3: 0.1
    index1_abd: 0.1
    index1_flex: 0.0
    index2: 0.6
    index3: 0.0
    middle1_abd: 0.0
    middle1_flex: 0.0
    middle2: 0.6
    middle3: 0.0
    ring1_abd: -0.1
    ring1_flex: 0.0
    ring2: 0.6
    ring3: 0.0
    pinky1_abd: -0.2
    pinky1_flex: 0.0
    pinky2: 0.6
    pinky3: 0.0
