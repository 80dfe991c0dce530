# Written by drom-demogen: cube on the table, approached from above, grasped across two faces, lifted 16 cm
note: "cube on the table, approached from above, grasped across two faces, lifted 16 cm"
objects:
  object: {x: 0.360, y: 0.020, z: 0.000, yaw_deg: 20.0}
via_s: [2.270]
