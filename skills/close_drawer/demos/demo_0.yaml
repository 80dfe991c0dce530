# Written by drom-demogen: from above the open drawer; hand brought over the front panel, lowered in front of it and pushed it shut
note: "from above the open drawer; hand brought over the front panel, lowered in front of it and pushed it shut"
objects:
  drawer: {x: 0.700, y: 0.000, z: 0.120, yaw_deg: 180.0}
via_s: [2.410, 3.537, 6.203]
