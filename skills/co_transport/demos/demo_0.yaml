# Written by drom-demogen: heavy box held together with a person; lifted, carried 45 cm level, set down
note: "heavy box held together with a person; lifted, carried 45 cm level, set down"
objects:
  load: {x: 0.500, y: 0.400, z: 0.000, yaw_deg: 5.0}
via_s: [1.850, 5.737]
