# Written by drom-demogen: handle held; drawer pulled straight out 22 cm, handle released, hand withdrawn
note: "handle held; drawer pulled straight out 22 cm, handle released, hand withdrawn"
objects:
  drawer: {x: 0.700, y: 0.000, z: 0.120, yaw_deg: 180.0}
