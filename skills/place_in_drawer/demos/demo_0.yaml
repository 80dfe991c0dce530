# Written by drom-demogen: holding a cube; raised in front of the open drawer, carried over its front panel, lowered inside and released
note: "holding a cube; raised in front of the open drawer, carried over its front panel, lowered inside and released"
objects:
  drawer: {x: 0.700, y: 0.000, z: 0.120, yaw_deg: 180.0}
via_s: [1.960, 3.443]
