id: place_bottle
robot: crx25ia
description: Set the bottle held by its handle upright on the target and draw the finger out.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: target, type: bottle_target}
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
    jitter_deg: 5.0
    region:
      x: [0.3, 0.7]
      y: [0.3, 0.45]
      z: [0.28, 0.36]
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [holding_bottle]
effects: [bottle_on_target, not holding_bottle, hand_empty]
planner:
  examples:
    - query: "Set the bottle on its target"
      thinking: "pick the bottle by its handle, then place it upright on the target"
      plan:
        - {action: pick_bottle}
        - {action: place_bottle}
    - query: "Move the bottle from the table to its target"
      thinking: "the bottle is not in hand: pick it by its handle, then place it upright on the target"
      plan:
        - {action: pick_bottle}
        - {action: place_bottle}
