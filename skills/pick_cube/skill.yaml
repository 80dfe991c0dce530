id: pick_cube
robot: panda
description: Grasp a cube on the table from above and lift it 10 cm or more.
# Objects the caller names, e.g. pick_cube("red").
parameters:
  - {name: object, type: cube}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  objects:
    object:
      # Nearer the base than 0.30 m a Panda pointing down reaches the table only with
      # its elbow and wrist at their limits: the descent cannot be tracked there.
      x: [0.30, 0.5]
      y: [-0.1, 0.1]
      z: [0.0, 0.05]
      yaw_deg: [0, 180]
      symmetry_deg: 90
  start:
    jitter_m: 0.0
    jitter_deg: 8.0
    region:
      x: [0.22, 0.40]
      y: [-0.15, 0.15]
      z: [0.35, 0.50]
# Symbolic semantics for the planner: what must hold before, what holds after.
# A cube is picked from the table: not from under another cube, not from the drawer.
requires: [hand_empty, "not on(_, object)", not in_drawer(object)]
effects: [holding(object), not hand_empty, "not on(object, _)"]
planner:
  examples:
    - query: "Pick up the red cube"
      thinking: "to pick the red cube I call pick_cube(red)"
      plan:
        - {action: pick_cube, object: red}
# The world a simulator starts this skill in (drom eval sim, demo replay).
simulation:
  scene: cubes
