# Written by drom-demogen: cup held level; brought beside the container, tilted 100° to pour, held, set upright
note: "cup held level; brought beside the container, tilted 100° to pour, held, set upright"
objects:
  container: {x: 0.550, y: 0.400, z: 0.000, yaw_deg: -4.0}
via_s: [2.803, 5.293, 7.287]
ranges:
  container:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [-30, 30]
