# intermash-synth-v1 recipe for the shadow hand: `intermash data synth --config THIS --out DIR --devices 2`
# (make data runs every hand's recipe, then packs the runs into data/intermash-synth-v1). Decisions: docs/data.md.
hand: shadow
objects: primitives
split: train            # the 55 built-in train objects
per_object: 28
seed: 0
protocol: dro           # the filter: SAPIEN D(R,O) protocol (dro.yaml, closing_rule: motion)
workers: 1              # simulation workers per process (two processes with --devices 2)
batch_objects: 7        # 7 objects x 28 candidates optimised together (8 chunks: 4 per process)
threads: 1
recheck: true
synthesis:
  iterations: 1000
  # the initial hand: DexGraspNet's Shadow initialisation (thumb opposed THJ4 = 1.2, middle joints 0.6) instead
  # of the flat template; measured in docs/data.md (55 % -> 72 % accepted under the same protocol)
  init_joints:
    FFJ4: 0.1
    FFJ3: 0
    FFJ2: 0.6
    FFJ1: 0
    MFJ4: 0
    MFJ3: 0
    MFJ2: 0.6
    MFJ1: 0
    RFJ4: -0.1
    RFJ3: 0
    RFJ2: 0.6
    RFJ1: 0
    LFJ5: 0
    LFJ4: -0.2
    LFJ3: 0
    LFJ2: 0.6
    LFJ1: 0
    THJ5: 0
    THJ4: 1.2
    THJ3: 0
    THJ2: -0.2
    THJ1: 0
