id: place_battery
robot: crx25ia
description: Set the held battery down on its dock within 5 mm and release it.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: dock, type: battery_dock}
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
    jitter_deg: 6.0
    region:
      x: [0.3, 0.7]
      y: [0.3, 0.45]
      z: [0.30, 0.40]
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [holding_battery]
effects: [battery_docked, not holding_battery, hand_empty]
planner:
  examples:
    - query: "Move the battery to its dock"
      thinking: "pick the battery, then place it on the dock"
      plan:
        - {action: pick_battery}
        - {action: place_battery}
    - query: "Move the battery from the bench to its dock"
      thinking: "the battery is on the bench: pick it, then place it on the dock"
      plan:
        - {action: pick_battery}
        - {action: place_battery}
