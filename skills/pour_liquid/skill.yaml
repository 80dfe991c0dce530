id: pour_liquid
robot: crx25ia
description: Bring the held cup beside the container and tilt it to pour the liquid in, then set it upright.
# Objects the skill finds in the scene by type.
fixtures:
  - {name: container, type: container}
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
      z: [0.20, 0.30]
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: [holding_cup]
effects: [poured_into(container)]
planner:
  examples:
    - query: "Pour the water into the bowl"
      thinking: "I need the cup in hand: pick_cup, then pour_liquid"
      plan:
        - {action: pick_cup}
        - {action: pour_liquid}
