# Written by drom-demogen: bottle held by its handle; set down upright on the target and the finger drawn out
note: "bottle held by its handle; set down upright on the target and the finger drawn out"
objects:
  target: {x: 0.520, y: 0.400, z: 0.000, yaw_deg: 264.0}
via_s: [2.860, 6.333]
ranges:
  target:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [240, 300]
