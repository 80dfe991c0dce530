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
  # Joint accelerations and jerks, base to tip, checked with the arm at rest before and
  # after each trajectory. FANUC publishes none: these reach each joint's speed limit in
  # about 0.3 s and that acceleration in 10 ms; set them to your controller's.
  joint_acceleration_rad_s2: [5, 5, 7, 8, 8, 10]
  joint_jerk_rad_s3: [500, 500, 700, 800, 800, 1000]
  # The watchdog stops a motion planned for d seconds still running after
  # watchdog_factor × d + watchdog_slack_s; any other driver call must answer within
  # call_timeout_s. A driver that does not is treated as hung.
  watchdog_factor: 1.5
  watchdog_slack_s: 2.0
  call_timeout_s: 30
# The arm's controller over FANUC's Remote Motion Interface (RMI, option R912; see
# plugins/README.md). Set `address` to your controller's; try it first against
# `drom-fanuc-emulator` (address 127.0.0.1).
driver:
  plugin: fanuc
  config:
    address: 192.168.1.100
    # Tool frame 1 on the controller must be tcp_offset above: checked at connect.
    utool: 1
    tool: [0, 0, 160, 0, 0, 0]
    uframe: 0
    override_percent: 100
    rate_hz: 20
    # The parallel gripper on two digital outputs.
    gripper:
      close: [{port: 1, value: true}, {port: 2, value: false}]
      open: [{port: 1, value: false}, {port: 2, value: true}]
      settle_s: 0.5
