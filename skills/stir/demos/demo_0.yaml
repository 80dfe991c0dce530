# Written by drom-demogen: spoon held upright; lowered into the pot, five turns of 3 cm radius, lifted out
note: "spoon held upright; lowered into the pot, five turns of 3 cm radius, lifted out"
objects:
  container: {x: 0.500, y: 0.380, z: 0.000, yaw_deg: 0.0}
via_s: [2.317, 4.013, 9.647]
