id: pick_cup
robot: crx25ia
description: Grasp the full cup from the side, keeping it level, and lift it without spilling.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: cup, type: cup}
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
effects: [holding_cup, not hand_empty]
