# Written by drom-demogen: holding a cube; carried over the open drawer, lowered inside and released
note: "holding a cube; carried over the open drawer, lowered inside and released"
objects:
  drawer: {x: 0.620, y: 0.000, z: 0.120, yaw_deg: 180.0}
via_s: [2.617]
