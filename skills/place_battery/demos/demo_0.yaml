# Written by drom-demogen: dock lengthwise
note: "dock lengthwise"
objects:
  dock: {x: 0.550, y: 0.400, z: 0.000, yaw_deg: 0.0}
via_s: [2.413]
ranges:
  dock:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [-30, 30]
    symmetry_deg: 180
