# The paper's cube table: seven coloured cubes and a drawer (Stack, Hide, Clean Up).
# Poses are in the robot base frame (metres, yaw in degrees).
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
