id: close_drawer
robot: panda
description: Push the open drawer fully closed.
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
    jitter_m: 0.02
    jitter_deg: 5.0
    frame: anchor
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [hand_empty]
effects: [not drawer_open]
planner:
  examples:
    - query: "Close the drawer"
      thinking: "simple: close_drawer"
      plan:
        - {action: close_drawer}
# The world a simulator starts this skill in: the drawer open 21 cm, as open_drawer leaves it.
simulation:
  scene: drawer
  joints: {drawer_slide: 0.21}
