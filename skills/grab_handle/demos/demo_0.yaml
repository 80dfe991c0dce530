# Written by drom-demogen: drawer in front of the robot
note: "drawer in front of the robot"
objects:
  drawer: {x: 0.700, y: 0.000, z: 0.120, yaw_deg: 180.0}
ranges:
  drawer:
    x: [0.64, 0.76]
    y: [-0.12, 0.12]
    z: [0.08, 0.16]
    yaw_deg: [160, 200]
