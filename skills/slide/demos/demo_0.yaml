# Written by drom-demogen: nut gripped at one end of a 20 cm slot, slid along it at constant height, released
note: "nut gripped at one end of a 20 cm slot, slid along it at constant height, released"
objects:
  slot: {x: 0.500, y: 0.380, z: 0.000, yaw_deg: 0.0}
via_s: [2.723]
