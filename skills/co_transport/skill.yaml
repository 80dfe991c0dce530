id: co_transport
robot: crx25ia
description: Carry a heavy object together with a person, keeping it level at carrying height.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: load, type: load}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  objects:
    load:
      x: [0.3, 0.7]
      y: [0.3, 0.45]
      z: [0.0, 0.05]
      yaw_deg: [-30, 30]
  start:
    jitter_m: 0.005
    jitter_deg: 2.0
    frame: anchor
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [hand_empty]
effects: [carried(load)]
