# Written by drom-demogen: tool threaded into the shelf's top bay, down the inner channel to the bottom bay, back up and out
note: "tool threaded into the shelf's top bay, down the inner channel to the bottom bay, back up and out"
objects:
  shelf: {x: 0.500, y: 0.420, z: 0.000, yaw_deg: -5.0}
via_s: [2.623, 3.997, 6.643, 9.097]
