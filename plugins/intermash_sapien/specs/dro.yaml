# D(R,O) / T(R,O) evaluation protocol (protocols.md section 1), as intermash runs it in SAPIEN (CPU PhysX).
# Every constant of the protocol lives here; its hash is written with every result.
spec_version: 1
protocol: dro
physics:
  timestep: 0.005            # s; D(R,O): 1/100 s with 2 substeps
  solver_position_iterations: 8
  solver_velocity_iterations: 0
  contact_offset: 0.01       # m
  rest_offset: 0.0
  gravity: [0.0, 0.0, 0.0]
  friction: 3.0              # static and dynamic, hand and object
  object_density: 500.0      # kg/m^3
  hand_density: 1000.0
drive:
  force_limit: effort        # each joint's effort from the hand description (URDF <limit effort>, MJCF forcerange)
  stiffness: 1000.0
  damping: 200.0
grasp:
  open_fraction: 0.25        # start 25 % of the way toward the opening limit
  squeeze_fraction: 0.15     # target 15 % further toward the closing limit
  duration: 1.0              # s
  # Which joints squeeze, and which way. D(R,O) moves every finger link toward the object; here each finger
  # joint's closing sign is that of (axis x (tip - joint)) . (object centre - joint), and a joint whose tip moves
  # (nearly) tangentially to the object at the grasp pose keeps its value (a spread joint at that pose):
  #   motion:    |cos(tip motion, direction to the object)| < motion_alignment  -> kept
  #   palm_axis: |cos(joint axis, palm normal)| > spread_alignment              -> kept (intermash <= 0.1.0;
  #              it also kept thumb flexion joints, whose axes lie along the palm normal, so thumbs never squeezed)
  closing_rule: motion
  motion_alignment: 0.3
  spread_alignment: 0.7
push:
  directions: [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]]
  acceleration: 0.5          # m/s^2: force = 0.5 x object mass
  duration: 1.0              # s per direction
success:
  # A hand that starts deeper than this inside the object cannot be judged by a simulator (PhysX locks the
  # interpenetrating bodies together); such grasps fail. (UniDexGrasp's validity threshold is 5 mm.)
  max_penetration_mm: 10.0
  max_displacement: 0.02     # m, cumulative over all pushes (D(R,O))
  per_direction_max_displacement: 0.02   # m, each push from its own start (DexGrasp Anything Suc.6 / Suc.1)
penetration:
  surface_points: 4096
contacts:
  max_separation: 0.002      # m: a contact point this close counts as touching (contacts per grasp)
