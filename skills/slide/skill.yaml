id: slide
robot: crx25ia
description: Grip the nut and slide it along the 20 cm slot at constant height.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: slot, type: slot}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  objects:
    slot:
      x: [0.3, 0.7]
      y: [0.3, 0.45]
      z: [0.0, 0.05]
      yaw_deg: [-30, 30]
  start:
    jitter_m: 0.0
    jitter_deg: 8.0
    region:
      x: [0.35, 0.60]
      y: [0.0, 0.25]
      z: [0.55, 0.75]
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [hand_empty]
effects: [slid(slot)]
