# FANUC CRX-25iA collaborative arm (1889 mm reach); base frame at its base, z up.
id: crx25ia
description: FANUC CRX-25iA collaborative robot with a parallel gripper
workspace:
  x: [-0.20, 1.40]
  y: [-1.20, 1.20]
  z: [-0.02, 1.60]
home:
  position: [0.45, 0.10, 0.65]
  rpy_deg: [180, 0, 0]
