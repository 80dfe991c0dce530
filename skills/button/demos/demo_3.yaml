# Written by drom-demogen: push button on a small panel; approached along its axis, pressed 6 mm, released
note: "push button on a small panel; approached along its axis, pressed 6 mm, released"
objects:
  button: {x: 0.520, y: 0.380, z: 0.020, yaw_deg: 276.0}
via_s: [2.680, 3.893, 4.590, 5.403]
ranges:
  button:
    x: [0.3, 0.7]
    y: [0.3, 0.45]
    z: [0, 0.05]
    yaw_deg: [240, 300]
