# Written by drom-demogen: drawer to the robot's left, turned 90°
note: "drawer to the robot's left, turned 90°"
objects:
  drawer: {x: 0.380, y: 0.460, z: 0.120, yaw_deg: -90.0}
ranges:
  drawer:
    x: [0.3, 0.46]
    y: [0.4, 0.52]
    z: [0.08, 0.16]
    yaw_deg: [-110, -70]
