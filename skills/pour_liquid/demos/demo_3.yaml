# Written by drom-demogen: cup held level; brought beside the container, tilted 100° to pour, held, set upright
note: "cup held level; brought beside the container, tilted 100° to pour, held, set upright"
objects:
  container: {x: 0.550, y: 0.400, z: 0.000, yaw_deg: 266.0}
via_s: [2.587, 4.880, 6.913]
ranges:
  container:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [240, 300]
