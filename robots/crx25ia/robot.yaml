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
# The chain base_link → flange of the URDF, then the TCP in the flange frame (a typical
# electric parallel gripper; change it to the gripper actually mounted).
kinematics:
  urdf: crx25ia.urdf
  base_link: base_link
  tip_link: flange
  tcp_offset:
    position: [0.0, 0.0, 0.160]
    rpy_deg: [0, 0, 0]
# Collaborative operation next to people.
limits:
  max_tcp_speed_m_s: 0.5
  max_tcp_angular_speed_deg_s: 90
  joint_speed_fraction: 0.8
  # A trajectory must start where the arm is measured to be: within these of the TCP
  # and, after IK, of every joint (the defaults).
  start_tolerance_mm: 5
  start_tolerance_deg: 3
  start_joint_tolerance_deg: 5
