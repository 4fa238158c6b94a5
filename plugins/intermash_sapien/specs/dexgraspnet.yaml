# DexGraspNet validation protocol (protocols.md section 2.3), as intermash runs it in SAPIEN (CPU PhysX).
spec_version: 1
protocol: dexgraspnet
physics:
  timestep: 0.0083333333     # s; DexGraspNet: 1/60 s with 2 substeps
  solver_position_iterations: 8
  solver_velocity_iterations: 0
  contact_offset: 0.01
  rest_offset: 0.0
  gravity_magnitude: 9.8     # m/s^2, applied to the object only (the hand is fixed, without gravity)
  friction: 3.0
  object_density: 500.0
  hand_density: 1000.0       # kg/m^3, for links whose description declares no inertial
  # Isaac Gym loads the hand's URDF/MJCF with its declared link masses and inertias; so does this spec (a link
  # without an <inertial> gets hand_density over its collision hulls). On DexGraspNet's released grasps this
  # is worth +10.1 points (docs/evaluation.md, "The hand's declared inertials").
  hand_inertia: description
drive:
  force_limit: effort        # each joint's effort from the hand description (URDF <limit effort>, MJCF forcerange)
  stiffness: 1000.0
  damping: 0.0
presqueeze:
  links_points: 2000         # hand surface points used to find the deepest point per link
  contact_threshold: 0.001   # m: a link's deepest point this close to the object is a contact
  move: 0.001                # m: its target is pushed this far along the outward normal
  gradient_factor: 500.0     # one gradient step on the joints, scaled by this
gravity:
  # object-frame gravity directions of the six environments
  directions: [[0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, -1]]
  steps: 200                 # 100 steps of 1/60 s with 2 substeps
success:
  # A hand that starts deeper than this inside the object cannot be judged by a simulator (PhysX locks the
  # interpenetrating bodies together); such grasps fail. (UniDexGrasp's validity threshold is 5 mm.)
  max_penetration_mm: 10.0
  min_contacts: 1            # at least one hand-object contact remains in each environment
  max_displacement: 0.02     # m, also recorded per environment (for Suc.6 / Suc.1 style figures)
penetration:
  surface_points: 4096
contacts:
  max_separation: 0.002      # m: a contact point this close counts as touching
