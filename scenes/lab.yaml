# Everything the bundled skills act on: the cube table plus the objects of the other
# skills. `drom run`, `drom plan` and `drom ask` use it when no --scene is given.
facts: [hand_empty]
objects:
  - {id: red,    type: cube, x: 0.30, y: -0.08, z: 0.02, yaw_deg: 10}
  - {id: blue,   type: cube, x: 0.36, y: -0.02, z: 0.02, yaw_deg: 35}
  - {id: green,  type: cube, x: 0.42, y: 0.06,  z: 0.02, yaw_deg: 60}
  - {id: black,  type: cube, x: 0.25, y: 0.04,  z: 0.02, yaw_deg: 80}
  - {id: purple, type: cube, x: 0.47, y: -0.07, z: 0.02, yaw_deg: 20}
  - {id: gray,   type: cube, x: 0.33, y: 0.09,  z: 0.02, yaw_deg: 45}
  - {id: yellow, type: cube, x: 0.22, y: -0.05, z: 0.02, yaw_deg: 5}
  - {id: drawer, type: drawer, x: 0.70, y: 0.0, z: 0.12, yaw_deg: 180}
  - {id: button, type: button, x: 0.55, y: 0.40, z: 0.02, yaw_deg: 0}
  - {id: battery, type: battery, x: 0.40, y: 0.35, z: 0.02, yaw_deg: 10}
  - {id: dock, type: battery_dock, x: 0.60, y: 0.42, z: 0.02, yaw_deg: -15}
  - {id: bottle, type: bottle, x: 0.35, y: 0.40, z: 0.02, yaw_deg: 5}
  - {id: bottle_target, type: bottle_target, x: 0.65, y: 0.35, z: 0.0, yaw_deg: 0}
  - {id: cup, type: cup, x: 0.45, y: 0.38, z: 0.02, yaw_deg: 20}
  - {id: bowl, type: container, x: 0.60, y: 0.33, z: 0.02, yaw_deg: 0}
  - {id: pot, type: pot, x: 0.50, y: 0.40, z: 0.02, yaw_deg: 0}
  - {id: nut_slot, type: slot, x: 0.45, y: 0.36, z: 0.02, yaw_deg: 0}
  - {id: shelf, type: shelf, x: 0.50, y: 0.42, z: 0.02, yaw_deg: 0}
  - {id: load, type: load, x: 0.50, y: 0.38, z: 0.02, yaw_deg: 0}
