# Written by drom-demogen: battery lengthwise; grasped by its top handle
note: "battery lengthwise; grasped by its top handle"
objects:
  battery: {x: 0.500, y: 0.380, z: 0.000, yaw_deg: 10.0}
via_s: [2.840]
ranges:
  battery:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [-30, 30]
    symmetry_deg: 180
