# Written by drom-demogen: from above the open drawer; fingers brought to its front and pushed it shut
note: "from above the open drawer; fingers brought to its front and pushed it shut"
objects:
  drawer: {x: 0.700, y: 0.000, z: 0.120, yaw_deg: 180.0}
via_s: [2.667, 3.637, 5.890]
