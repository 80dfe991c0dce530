id: place_in_drawer
robot: panda
description: Lower the object held in the gripper into the open drawer and release it.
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
    jitter_m: 0.0
    jitter_deg: 8.0
    # Where the hand is after a pick, in front of the open drawer: nearer the base a Panda
    # pointing down runs out of reach; farther out the cube meets the drawer's front panel.
    region:
      x: [0.30, 0.38]
      y: [-0.1, 0.1]
      z: [0.14, 0.22]
# Where the cube may be let go, in the drawer's frame (x towards the robot when open, y
# across): the demos' spot first, then one 6.5 cm deeper, then beside them. The first spot
# no other cube takes is used, so a second cube goes beside the first, not onto it. The
# fingers open across the drawer: 8 cm across leaves them clear of a cube beside and of
# the side walls (the interior is 28 cm wide).
placement:
  spots_m: [[0.07, 0.0], [0.005, 0.0], [0.07, 0.08], [0.07, -0.08], [0.005, 0.08], [0.005, -0.08]]
  clearance_m: 0.06
# Symbolic semantics for the planner: what must hold before, what holds after.
requires: ["holding(?held)", drawer_open]
effects: ["in_drawer(?held)", "not holding(?held)", hand_empty]
planner:
  examples:
    - query: "Put the red cube in the drawer"
      thinking: "the drawer must be open first: grab the handle, open it, pick the red cube, place it in the drawer, close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - {action: pick_cube, object: red}
        - {action: place_in_drawer}
        - {action: close_drawer}
    - query: "Put the green cube in the drawer but leave the drawer open"
      thinking: "open the drawer, put the green cube in, and do not close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - {action: pick_cube, object: green}
        - {action: place_in_drawer}
    - query: "Stack the blue cube on the red cube, then hide the green cube"
      thinking: "stack blue on red, then open the drawer, put green in and close it"
      plan:
        - {action: pick_cube, object: blue}
        - {action: stack_cube, object: red}
        - {action: grab_handle}
        - {action: open_drawer}
        - {action: pick_cube, object: green}
        - {action: place_in_drawer}
        - {action: close_drawer}
    - query: "Put every cube away in the drawer"
      thinking: "open the drawer once, then for each cube in the scene pick it and place it in the drawer, then close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - action: for_each
          object: cube
          do:
            - {action: pick_cube, object: each}
            - {action: place_in_drawer}
        - {action: close_drawer}
    - query: "Tidy the table"
      thinking: "tidying means every cube goes into the drawer: open it, loop over the cubes, close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - action: for_each
          object: cube
          do:
            - {action: pick_cube, object: each}
            - {action: place_in_drawer}
        - {action: close_drawer}
    - query: "Hide the yellow cube"
      thinking: "hiding a cube means putting it in the drawer: grab the handle, open it, pick the yellow cube, place it in the drawer, close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - {action: pick_cube, object: yellow}
        - {action: place_in_drawer}
        - {action: close_drawer}
    - query: "Hide the red cube in the drawer"
      thinking: "the drawer must be open first: grab the handle, open it, pick the red cube, place it in the drawer, close it"
      plan:
        - {action: grab_handle}
        - {action: open_drawer}
        - {action: pick_cube, object: red}
        - {action: place_in_drawer}
        - {action: close_drawer}
# The world a simulator starts this skill in: the drawer open 21 cm, as open_drawer leaves it, a cube in the hand.
simulation:
  scene: drawer
  joints: {drawer_slide: 0.21}
  held: cube
