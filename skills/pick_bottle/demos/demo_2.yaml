# Written by drom-demogen: bottle with a side handle; one finger hooked through the handle from outside, then lifted
note: "bottle with a side handle; one finger hooked through the handle from outside, then lifted"
objects:
  bottle: {x: 0.500, y: 0.380, z: 0.000, yaw_deg: 188.0}
via_s: [3.200]
ranges:
  bottle:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [150, 210]
