# Franka Emika Panda on a table; base frame at the robot's base, z up, table at z = 0.
id: panda
description: Franka Emika Panda with its parallel gripper, mounted on the table edge
# Every commanded TCP position must lie in this box (metres, base frame).
workspace:
  x: [-0.10, 0.85]
  y: [-0.70, 0.70]
  z: [-0.01, 0.90]
home:
  position: [0.30, 0.0, 0.45]
  rpy_deg: [180, 0, 0]
# The arm's kinematics: the chain base_link → tip_link of the URDF, then the TCP (midway
# between the fingertip pads) in the tip link's frame. Joint limits come from the URDF.
kinematics:
  urdf: panda.urdf
  base_link: panda_link0
  tip_link: panda_hand
  tcp_offset:
    position: [0.0, 0.0, 0.1034]
    rpy_deg: [0, 0, 0]
# Every trajectory is checked against these before a driver sees it.
limits:
  max_tcp_speed_m_s: 0.5
  max_tcp_angular_speed_deg_s: 120
  joint_speed_fraction: 0.8
  # A trajectory must start where the arm is measured to be: within these of the TCP
  # and, after IK, of every joint (the defaults).
  start_tolerance_mm: 5
  start_tolerance_deg: 3
  start_joint_tolerance_deg: 5
  # Joint accelerations and jerks, base to tip, checked with the arm at rest before and
  # after each trajectory (Franka's published limits for the Panda (FER)).
  joint_acceleration_rad_s2: [15, 7.5, 10, 12.5, 15, 20, 20]
  joint_jerk_rad_s3: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
  # The watchdog stops a motion planned for d seconds still running after
  # watchdog_factor × d + watchdog_slack_s; any other driver call must answer within
  # call_timeout_s. A driver that does not is treated as hung.
  watchdog_factor: 1.5
  watchdog_slack_s: 2.0
  call_timeout_s: 30
# The MuJoCo plugin simulates this arm (plugins/mujoco); driver and perception share the
# world named `panda`. A real arm would name its own driver plugin here.
driver:
  plugin: mujoco
  config: &sim
    world: panda
    scenes: {cubes: mjcf/cubes.xml, drawer: mjcf/drawer.xml}
    scene: drawer
    objects:
      cube: {bodies: [red, blue, green, black, purple, gray, yellow], half_height: 0.025}
      mug: {bodies: [mug], half_height: 0.0}
    drawer:
      id: drawer
      joint: drawer_slide
      pose: [0.70, 0.0, 0.12, 180]
      body: cabinet
      interior_site: drawer_interior
      interior_half_size: [0.125, 0.14, 0.03]
perception:
  plugin: mujoco
  config: *sim
