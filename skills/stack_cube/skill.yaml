id: stack_cube
robot: panda
description: Place the cube held in the gripper on top of another cube, aligned, and let go.
# Objects the caller names, e.g. pick_cube("red").
parameters:
  - {name: target, type: cube}
# Demo CSVs are recorded in the robot base frame; keyframes move with the first object.
demo_frame: base
dmp:
  n_basis: 200
  alpha_y: 25.0
  beta_y: 6.25
augmentation:
  count: 300
  objects:
    target:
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
    # Where the hand is after a pick; nearer the base a Panda pointing down runs out of reach.
    region:
      x: [0.25, 0.5]
      y: [-0.1, 0.1]
      z: [0.14, 0.22]
# Symbolic semantics for the planner: what must hold before, what holds after.
# The held cube (?held) ends on the target, which must be clear and on the table.
requires: ["holding(?held)", not holding(target), "not on(_, target)", not in_drawer(target)]
effects: ["on(?held, target)", "not holding(?held)", hand_empty]
planner:
  examples:
    - query: "Stack the green cube on the yellow"
      thinking: "the green cube goes on top: pick it, then stack it on the yellow one"
      plan:
        - {action: pick_cube, object: green}
        - {action: stack_cube, object: yellow}
    - query: "Place the blue block onto the red block"
      thinking: "blue goes on top of red: pick blue, then stack it on red"
      plan:
        - {action: pick_cube, object: blue}
        - {action: stack_cube, object: red}
    - query: "Build a tower with yellow at the bottom, red in the middle and blue on top"
      thinking: "bottom up: red goes on yellow, then blue on red"
      plan:
        - {action: pick_cube, object: red}
        - {action: stack_cube, object: yellow}
        - {action: pick_cube, object: blue}
        - {action: stack_cube, object: red}
# The world a simulator starts this skill in: a second cube already in the hand.
simulation:
  scene: cubes
  held: cube
