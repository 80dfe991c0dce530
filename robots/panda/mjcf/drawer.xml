<!--
  Panda, a cabinet with one drawer facing the robot, the seven cubes and a mug.
  World frame = robot base frame (z up); the table top is the plane z = 0.

  Drawer (as the bundled demos assume, runtime/demogen/src/recipes.rs DRAWER_FRONT):
    the drawer body's frame IS the project's drawer object pose when closed:
    (x 0.70, y 0, z 0.12, yaw 180 deg), the grasp point on the handle; its x axis points
    at the robot (base -x). Site `drawer_handle` marks that point.
    `drawer_slide`: slide joint along the drawer's x (base -x), 0 = closed .. 0.25 m open
    (open_drawer pulls 0.22 m); damping 10 N s/m, friction loss 1 N.
    Handle: a round bar, 2 cm thick and 14 cm long, along y, centred on the grasp point
      (closed: base x 0.69..0.71, z 0.11..0.13), on two standoffs to the front panel;
      the Panda grasps it with the hand tilted 55° down and its fingers 5 cm apart
      (recipes.rs GRASP_TILT_DEG, AROUND_HANDLE). The bar stands 4 cm proud of the front
      panel (standoffs 4 cm long): opening the tilted gripper moves one finger towards the
      panel, and with less room it pushed the drawer shut again on release.
    Front panel: base x 0.75..0.765, y +-0.17, z 0.03..0.21.
    Box (closed): floor top z 0.04, walls up to z 0.10, interior base x 0.765..1.015,
      y +-0.14, z 0.04..0.10; site `drawer_interior` at its centre (0.89, 0, 0.07).
      Open 0.22 m: interior x 0.545..0.795, so place_in_drawer's release point (object
      frame (0.07, 0, -0.04): base (0.63, 0, 0.08)) is inside with the floor 4 cm lower.
    Cabinet (a mocap body, moved by resets; default pose below): outer base x 0.765..1.065,
      y +-0.18, z 0..0.24, open at the front.
  Cubes: as in cubes.xml but moved to the robot's left (y 0.26..0.36), clear of the drawer.
  Mug: body `mug`, free joint `mug_joint`, on the robot's right; a solid cylinder
    (radius 4 cm, 9.5 cm tall, 0.25 kg) with a handle on its +x side; body origin at its
    bottom centre (the project's object pose for a mug).
-->
<mujoco model="panda_drawer">
  <include file="panda.xml"/>

  <!-- Same as panda.xml's; repeated so the scene states its own physics. -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <statistic center="0.5 0 0.2" extent="1.0"/>

  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.25 0.25 0.25" specular="0 0 0"/>
    <global azimuth="150" elevation="-25" offwidth="1280" offheight="720"/>
  </visual>

  <default>
    <default class="cube">
      <geom type="box" size="0.025 0.025 0.025" mass="0.08" friction="0.9 0.005 0.0001" condim="4"/>
    </default>
    <default class="wood">
      <geom type="box" density="600" friction="0.8 0.005 0.0001" material="wood"/>
    </default>
    <default class="cabinet">
      <geom type="box" material="cabinet" friction="0.8 0.005 0.0001"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.30 0.33 0.36" rgb2="0.22 0.24 0.27"
             width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="table" rgba="0.62 0.50 0.38 1"/>
    <material name="cabinet" rgba="0.85 0.85 0.80 1"/>
    <material name="wood" rgba="0.72 0.56 0.38 1"/>
    <material name="metal" rgba="0.55 0.57 0.60 1" specular="0.8" shininess="0.6"/>
    <material name="mug" rgba="0.20 0.45 0.75 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.4 -0.6 2.0" dir="0 0.3 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <light name="fill" pos="1.5 1.0 1.5" dir="-1 -0.6 -1" directional="true" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor"/>
    <geom name="table" type="box" size="0.7 0.8 0.02" pos="0.45 0 -0.02" material="table"
          friction="0.9 0.005 0.0001"/>
    <camera name="overview" pos="1.35 -0.95 0.85" xyaxes="0.7649 0.6441 0 -0.3394 0.4031 0.8499"
            fovy="45"/>

    <!-- The cabinet is a mocap body whose frame is the drawer object's pose (the closed
         handle's grasp point, x towards the robot): a reset moves it, drawer and all, to
         the pose a rollout asks for. Geoms are in that frame: u = 0.70 - x, v = -y,
         w = z - 0.12 at the default pose below. -->
    <body name="cabinet" mocap="true" pos="0.70 0 0.12" quat="0 0 0 1" childclass="cabinet">
      <geom name="cabinet_bottom" size="0.15 0.18 0.01" pos="-0.215 0 -0.11"/>
      <geom name="cabinet_top" size="0.15 0.18 0.01" pos="-0.215 0 0.11"/>
      <geom name="cabinet_left" size="0.15 0.01 0.10" pos="-0.215 -0.17 0"/>
      <geom name="cabinet_right" size="0.15 0.01 0.10" pos="-0.215 0.17 0"/>
      <geom name="cabinet_back" size="0.01 0.16 0.10" pos="-0.355 0 0"/>

      <!-- Drawer frame = cabinet frame when closed. -->
      <body name="drawer" childclass="wood">
        <joint name="drawer_slide" type="slide" axis="1 0 0" range="0 0.25" damping="10"
               frictionloss="1" armature="0.05"/>
        <!-- A round bar: the Panda grasps it with the hand tilted 55° (recipes.rs
             into_handle()), which would meet a square bar on its edges. -->
        <geom name="drawer_handle" type="cylinder" size="0.01 0.07" pos="0 0 0" quat="0.70710678 0.70710678 0 0" material="metal"
              friction="1.0 0.005 0.0001"/>
        <geom name="drawer_standoff_l" type="box" size="0.02 0.008 0.008" pos="-0.03 0.06 0"
              material="metal"/>
        <geom name="drawer_standoff_r" type="box" size="0.02 0.008 0.008" pos="-0.03 -0.06 0"
              material="metal"/>
        <geom name="drawer_front" size="0.0075 0.17 0.09" pos="-0.0575 0 0"/>
        <geom name="drawer_floor" size="0.13 0.15 0.005" pos="-0.195 0 -0.085"/>
        <geom name="drawer_side_l" size="0.13 0.005 0.03" pos="-0.195 0.145 -0.05"/>
        <geom name="drawer_side_r" size="0.13 0.005 0.03" pos="-0.195 -0.145 -0.05"/>
        <geom name="drawer_back" size="0.005 0.14 0.03" pos="-0.32 0 -0.05"/>
        <site name="drawer_handle" pos="0 0 0" size="0.006" rgba="0 1 0 1" group="4"/>
        <site name="drawer_interior" pos="-0.19 0 -0.05" size="0.006" rgba="0 0 1 1" group="4"/>
      </body>
    </body>

    <body name="red" pos="0.30 0.26 0.025" quat="0.996194698 0 0 0.087155743">
      <freejoint name="red_joint"/>
      <geom name="red" class="cube" rgba="0.85 0.10 0.10 1"/>
    </body>
    <body name="blue" pos="0.38 0.26 0.025" quat="0.953716951 0 0 0.300705800">
      <freejoint name="blue_joint"/>
      <geom name="blue" class="cube" rgba="0.10 0.25 0.85 1"/>
    </body>
    <body name="green" pos="0.46 0.26 0.025" quat="0.866025404 0 0 0.500000000">
      <freejoint name="green_joint"/>
      <geom name="green" class="cube" rgba="0.10 0.65 0.20 1"/>
    </body>
    <body name="black" pos="0.30 0.36 0.025" quat="0.766044443 0 0 0.642787610">
      <freejoint name="black_joint"/>
      <geom name="black" class="cube" rgba="0.06 0.06 0.06 1"/>
    </body>
    <body name="purple" pos="0.38 0.36 0.025" quat="0.984807753 0 0 0.173648178">
      <freejoint name="purple_joint"/>
      <geom name="purple" class="cube" rgba="0.50 0.15 0.65 1"/>
    </body>
    <body name="gray" pos="0.46 0.36 0.025" quat="0.923879533 0 0 0.382683432">
      <freejoint name="gray_joint"/>
      <geom name="gray" class="cube" rgba="0.50 0.50 0.50 1"/>
    </body>
    <body name="yellow" pos="0.22 0.31 0.025" quat="0.999048222 0 0 0.043619387">
      <freejoint name="yellow_joint"/>
      <geom name="yellow" class="cube" rgba="0.95 0.85 0.10 1"/>
    </body>

    <body name="mug" pos="0.36 -0.30 0">
      <freejoint name="mug_joint"/>
      <geom name="mug_body" type="cylinder" size="0.04 0.0475" pos="0 0 0.0475" mass="0.22"
            material="mug" friction="0.9 0.005 0.0001" condim="3"/>
      <geom name="mug_handle_top" type="box" size="0.015 0.006 0.005" pos="0.052 0 0.075" mass="0.01"
            material="mug"/>
      <geom name="mug_handle_bottom" type="box" size="0.015 0.006 0.005" pos="0.052 0 0.025" mass="0.01"
            material="mug"/>
      <geom name="mug_handle_side" type="box" size="0.005 0.006 0.03" pos="0.062 0 0.05" mass="0.01"
            material="mug"/>
    </body>
  </worldbody>

  <contact>
    <exclude body1="cabinet" body2="drawer"/>
  </contact>

  <keyframe>
    <key name="home"
         qpos="0 -0.82874494 0 -2.47571751 0 1.64697257 0.78539816 0.04 0.04
             0
             0.30 0.26 0.025 0.996194698 0 0 0.087155743
             0.38 0.26 0.025 0.953716951 0 0 0.300705800
             0.46 0.26 0.025 0.866025404 0 0 0.500000000
             0.30 0.36 0.025 0.766044443 0 0 0.642787610
             0.38 0.36 0.025 0.984807753 0 0 0.173648178
             0.46 0.36 0.025 0.923879533 0 0 0.382683432
             0.22 0.31 0.025 0.999048222 0 0 0.043619387
             0.36 -0.30 0 1 0 0 0"
         ctrl="0 -0.82874494 0 -2.47571751 0 1.64697257 0.78539816 0.08"/>
  </keyframe>
</mujoco>
