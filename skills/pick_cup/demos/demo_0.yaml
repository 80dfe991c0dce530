# Written by drom-demogen: full cup; approached from the side away from its handle, grasped level, lifted slowly
note: "full cup; approached from the side away from its handle, grasped level, lifted slowly"
objects:
  cup: {x: 0.480, y: 0.370, z: 0.000, yaw_deg: 5.0}
via_s: [2.763]
ranges:
  cup:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [-30, 30]
