# Written by drom-demogen: dock crosswise
note: "dock crosswise"
objects:
  dock: {x: 0.400, y: 0.350, z: 0.000, yaw_deg: 90.0}
via_s: [2.623]
ranges:
  dock:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [60, 120]
    symmetry_deg: 180
