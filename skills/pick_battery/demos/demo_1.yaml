# Written by drom-demogen: battery crosswise; grasped by its top handle, wrist turned 90°
note: "battery crosswise; grasped by its top handle, wrist turned 90°"
objects:
  battery: {x: 0.450, y: 0.360, z: 0.000, yaw_deg: 95.0}
via_s: [2.693]
ranges:
  battery:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [60, 120]
    symmetry_deg: 180
