# Written by drom-demogen: holding a cube; brought over the target cube, aligned, lowered and released
note: "holding a cube; brought over the target cube, aligned, lowered and released"
objects:
  target: {x: 0.420, y: -0.040, z: 0.000, yaw_deg: 60.0}
via_s: [2.300]
