id: open_drawer
robot: panda
description: Pull the grasped drawer handle until the drawer is fully open, then let go of it.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: drawer, type: drawer}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  objects:
    drawer:
      x: [0.64, 0.76]
      y: [-0.12, 0.12]
      z: [0.08, 0.16]
      yaw_deg: [160, 200]
  start:
    jitter_m: 0.003
    jitter_deg: 1.0
    frame: anchor
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [handle_grasped]
effects: [drawer_open, not handle_grasped, hand_empty]
# The world a simulator starts this skill in: the drawer closed, the hand on its handle.
simulation:
  scene: drawer
