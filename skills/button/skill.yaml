id: button
robot: crx25ia
description: Press the push button along its axis until it clicks, then back off.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: button, type: button}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  # Each demo covers one mode; its range is in demos/<name>.yaml.
  start:
    jitter_m: 0.0
    jitter_deg: 8.0
    region:
      x: [0.35, 0.60]
      y: [0.0, 0.25]
      z: [0.55, 0.75]
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [hand_empty]
effects: [pressed(button)]
