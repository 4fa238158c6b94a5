# The GenDexGrasp / DexGrasp-Anything push test (protocols.md section 3.4; DGA a242f50
# envs/tasks/grasp_test_force_shadowhand.py + its grasp_test_force config), as intermash runs it in SAPIEN
# (CPU PhysX). This is the test behind the "Suc.6 / Suc.1 on DexGraspNet" figures of DGA, EFF-Grasp and the
# InterMASH paper's Table 1. Every constant of the protocol lives here; its hash is written with every result.
spec_version: 1
protocol: dga
physics:
  timestep: 0.0083333333     # s; DGA: dt 1/60 s with 2 substeps
  solver_position_iterations: 8
  solver_velocity_iterations: 0
  contact_offset: 0.002      # m (DGA; dro and dexgraspnet use 0.01)
  rest_offset: 0.0
  gravity: [0.0, 0.0, 0.0]   # DGA disables the object's gravity (the hand has none either)
  friction: 2.0              # static and dynamic, hand and object
  object_density: 1000.0     # kg/m^3
  hand_density: 1000.0
  object_linear_damping: 10.0
  object_angular_damping: 100.0
drive:
  force_limit: effort        # each joint's effort from the hand description, as Isaac's DOF_MODE_POS applies it
  stiffness: 400.0
  damping: 400.0
  max_velocity: 0.8          # rad/s (Isaac's DOF property "velocity")
squeeze:
  # One Adam step on the joint angles that moves every hand surface point within contact_threshold of the object
  # toward point + step_size x its outward hand normal (into the object), then PD toward those joints.
  object_points: 2048        # object surface samples (seeded) the contact test measures against
  hand_points: 2048          # hand surface samples with their normals
  contact_threshold: 0.005   # m
  step_size: 0.2             # m
  learning_rate: 0.5         # Adam's first step moves each joint with a gradient by lr (its sign)
  adam_eps: 1.0e-8
  steps: 400                 # 200 steps of 1/60 s with 2 substeps, the hand starting at the grasp's joints
push:
  # DGA's order; the pushes follow one another without a reset, each judged from its own start position
  directions: [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
  force_per_volume: 500.0    # N per m^3: 0.5 m/s^2 at density 1000
  # volume the force is scaled by: parts = the simulated convex parts (force = 0.5 m/s^2 x the simulated mass
  # exactly); mesh = the object mesh's own volume (DGA's trimesh volume; needs a watertight mesh)
  volume: parts
  steps: 100                 # 50 steps of 1/60 s with 2 substeps per direction
success:
  # DGA judges displacement only: no penetration rule (1000 mm switches ours off; dro and dexgraspnet use 10 mm)
  max_penetration_mm: 1000.0
  max_displacement: 0.02     # m: a direction passes when the object moves less than this (strict, as DGA's <)
penetration:
  surface_points: 4096       # Pen. = mean over grasps of the per-grasp maximum depth (mm)
contacts:
  max_separation: 0.002      # m: a contact point this close counts as touching (contacts per grasp)
