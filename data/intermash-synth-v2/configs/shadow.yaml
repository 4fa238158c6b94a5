# data rebuild of intermash-synth-v1 v1: its accepted grasps, projected into the joint limits, then simulated again
iterations: 0
seed: 0
protocol: "dro"
# the source's config (configs/shadow.yaml there):
#   hand: shadow
#   objects: primitives
#   split: train
#   per_object: 28
#   max_objects: null
#   seed: 0
#   protocol: dro
#   workers: 1
#   device: cpu
#   batch_objects: 7
#   threads: 1
#   skip_bad: false
#   recheck: false
#   synthesis:
#     iterations: 1000
#     n_contact: 4
#     w_dis: 100.0
#     w_pen: 100.0
#     w_spen: 10.0
#     w_joints: 1.0
#     step_size: 0.005
#     step_decay: 0.95
#     step_decay_every: 50
#     rmsprop_mu: 0.98
#     temperature: 18.0
#     temperature_decay: 0.95
#     temperature_decay_every: 30
#     switch_probability: 0.5
#     hand_points: 2048
#     distance_min: 0.01
#     distance_max: 0.04
#     jitter_deg: 30.0
#     joint_noise: 0.1
#     init_joints:
#       FFJ4: 0.1
#       FFJ3: 0.0
#       FFJ2: 0.6
#       FFJ1: 0.0
#       MFJ4: 0.0
#       MFJ3: 0.0
#       MFJ2: 0.6
#       MFJ1: 0.0
#       RFJ4: -0.1
#       RFJ3: 0.0
#       RFJ2: 0.6
#       RFJ1: 0.0
#       LFJ5: 0.0
#       LFJ4: -0.2
#       LFJ3: 0.0
#       LFJ2: 0.6
#       LFJ1: 0.0
#       THJ5: 0.0
#       THJ4: 1.2
#       THJ3: 0.0
#       THJ2: -0.2
#       THJ1: 0.0
#     contact_links: []
#     sdf_resolution: 64
#     max_e_fc: 0.3
#     max_e_dis: 0.005
#     max_e_pen: 0.001
