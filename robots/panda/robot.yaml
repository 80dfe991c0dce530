# Franka Emika Panda on a table; base frame at the robot's base, z up, table at z = 0.
id: panda
description: Franka Emika Panda with its parallel gripper, mounted on the table edge
# Every commanded TCP position must lie in this box (metres, base frame).
workspace:
  x: [-0.10, 0.85]
  y: [-0.70, 0.70]
  z: [-0.01, 0.90]
home:
  position: [0.30, 0.0, 0.45]
  rpy_deg: [180, 0, 0]
