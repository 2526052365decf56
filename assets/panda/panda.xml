<!--
  Franka Emika Panda, authored for f2f from Franka's published kinematics (no meshes, no
  downloads). Link frames follow Franka's modified (Craig) DH table:

    joint  a [m]     d [m]   alpha [rad]
    1      0         0.333   0
    2      0         0       -pi/2
    3      0         0.316   pi/2
    4      0.0825    0       pi/2
    5      -0.0825   0.384   -pi/2
    6      0         0       pi/2
    7      0.088     0       pi/2
    flange 0         0.107   0

  Body i sits in its parent at pos = (a, -d sin(alpha), d cos(alpha)), quat = Rx(alpha), and
  rotates about its own z axis. Joint limits are Franka's published position limits. The
  hand is rotated -pi/4 about the flange z axis (as on the real robot); the TCP site is
  0.1034 m below the flange between the fingertip pads. Geometry is primitive (capsules,
  boxes) approximating the link envelopes.

  Collision groups: robot geoms contype=2 conaffinity=1 (no self-collision); world and
  object geoms contype=1 conaffinity=3. Objects (cubes, cylinders) are added per scene by
  sim/panda/scene.py with MjSpec.
-->
<mujoco model="f2f_panda_color_match">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <visual>
    <!-- Offscreen 640x480, no multisampling: 4x MSAA triples llvmpipe's render time
         (18 -> 6 ms CPU per wrist frame); no shadow map. -->
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>

  <statistic center="0.5 0 0.5" extent="1.2"/>

  <default>
    <default class="robot">
      <geom contype="2" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.92 0.92 0.92 1"/>
      <joint armature="0.1" damping="1"/>
      <default class="dark">
        <geom rgba="0.25 0.25 0.27 1"/>
      </default>
      <default class="finger">
        <geom rgba="0.3 0.3 0.32 1" condim="4" friction="1.5 0.01 0.001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
        <joint type="slide" armature="0.01" damping="5" range="0 0.04"/>
      </default>
    </default>
    <default class="world">
      <geom contype="1" conaffinity="3" condim="3" friction="0.8 0.005 0.0001"/>
    </default>
  </default>

  <asset>
    <material name="table" rgba="0.55 0.55 0.53 1" specular="0" shininess="0" reflectance="0"/>
    <material name="floor" rgba="0.3 0.3 0.32 1" specular="0" shininess="0" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="top" pos="0.5 0 2.5" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.55 0.55 0.55" specular="0 0 0"/>
    <!-- Nothing reaches the floor (the table top collides as an infinite plane): no contacts. -->
    <geom name="floor" type="plane" size="3 3 0.05" material="floor" contype="0" conaffinity="0"/>
    <body name="table" pos="0.45 0 0">
      <!-- The top is a plane (cheap box-plane contacts; it renders as its 0.55 x 0.5 m
           rectangle); the box below is visual only, its top 1 mm under the plane. -->
      <geom name="table_top" type="plane" size="0.55 0.5 0.05" pos="0 0 0.4" material="table" class="world"/>
      <geom name="table_body" type="box" size="0.55 0.5 0.1995" pos="0 0 0.1995" material="table" contype="0" conaffinity="0"/>
    </body>
    <body name="overview_target" pos="0.5 0 0.4"/>
    <camera name="overview" pos="1.2 0.75 1.0" mode="targetbody" target="overview_target" fovy="45"/>

    <!-- Arm base on the table top (z = 0.4 = SceneConfig.table_height). -->
    <body name="link0" pos="0 0 0.4" childclass="robot">
      <inertial pos="-0.04 0 0.06" mass="3.06" diaginertia="0.03 0.03 0.03"/>
      <geom name="link0_c0" type="cylinder" size="0.075 0.07" pos="-0.03 0 0.07"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial pos="0 -0.04 -0.1" mass="4.97" diaginertia="0.7 0.7 0.01"/>
        <joint name="joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <geom name="link1_c0" type="capsule" size="0.06" fromto="0 0 -0.19 0 0 -0.05"/>
        <geom name="link1_c1" type="sphere" size="0.065"/>
        <body name="link2" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
          <inertial pos="0 -0.07 0.03" mass="0.646" diaginertia="0.03 0.03 0.03"/>
          <joint name="joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <geom name="link2_c0" type="capsule" size="0.06" fromto="0 0 0 0 -0.2 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
            <inertial pos="0.04 0.03 -0.07" mass="3.228" diaginertia="0.04 0.04 0.01"/>
            <joint name="joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <geom name="link3_c0" type="capsule" size="0.055" fromto="0 0 -0.13 0 0 -0.02"/>
            <geom name="link3_c1" type="capsule" size="0.055" fromto="0.01 0 0 0.0825 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
              <inertial pos="-0.05 0.1 0.03" mass="3.587" diaginertia="0.03 0.03 0.03"/>
              <joint name="joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <geom name="link4_c0" type="capsule" size="0.055" fromto="0 0 0 -0.0825 0.09 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
                <inertial pos="0 0.04 -0.1" mass="1.225" diaginertia="0.04 0.03 0.01"/>
                <joint name="joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <geom name="link5_c0" type="capsule" size="0.05" fromto="0 0 -0.26 0 0 -0.03"/>
                <geom name="link5_c1" type="capsule" size="0.045" fromto="0 0.07 -0.25 0 0.02 -0.12" class="dark"/>
                <body name="link6" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                  <inertial pos="0.06 -0.01 0.01" mass="1.666" diaginertia="0.01 0.01 0.01"/>
                  <joint name="joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <geom name="link6_c0" type="capsule" size="0.05" fromto="-0.005 0 0.0 0.088 0 0" />
                  <body name="link7" pos="0.088 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                    <inertial pos="0 0 0.08" mass="0.735" diaginertia="0.01 0.01 0.01"/>
                    <joint name="joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <geom name="link7_c0" type="capsule" size="0.045" fromto="0 0 -0.02 0 0 0.09" class="dark"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1">
                      <inertial pos="0 0 0.03" mass="0.73" diaginertia="0.002 0.0005 0.002"/>
                      <geom name="hand_c0" type="box" size="0.022 0.095 0.026" pos="0 0 0.032"/>
                      <geom name="hand_c1" type="cylinder" size="0.04 0.01" pos="0 0 0.005" class="dark"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="1 0 1 0" group="4"/>
                      <!-- Wrist RGB-D camera beside the hand, looking along the hand +z (MuJoCo
                           cameras look along their -z; image x = hand x, image y = -hand y). -->
                      <body name="camera_mount" pos="0.062 0 0.03">
                        <geom name="camera_body" type="box" size="0.013 0.045 0.012" class="dark"/>
                        <camera name="wrist" pos="0 0 0.013" xyaxes="1 0 0 0 -1 0" fovy="45"/>
                      </body>
                      <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
                        <inertial pos="0 0.01 0.027" mass="0.015" diaginertia="2e-5 2e-5 1e-5"/>
                        <joint name="finger_joint1" axis="0 1 0" class="finger"/>
                        <geom name="left_finger_pad" type="box" size="0.011 0.008 0.0275" pos="0 0.008 0.0265" class="finger"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" gravcomp="1">
                        <inertial pos="0 -0.01 0.027" mass="0.015" diaginertia="2e-5 2e-5 1e-5"/>
                        <joint name="finger_joint2" axis="0 -1 0" class="finger"/>
                        <geom name="right_finger_pad" type="box" size="0.011 0.008 0.0275" pos="0 -0.008 0.0265" class="finger"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="actuator1" joint="joint1" kp="4500" kv="450" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator2" joint="joint2" kp="4500" kv="450" forcerange="-87 87" ctrlrange="-1.7628 1.7628"/>
    <position name="actuator3" joint="joint3" kp="3500" kv="350" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator4" joint="joint4" kp="3500" kv="350" forcerange="-87 87" ctrlrange="-3.0718 -0.0698"/>
    <position name="actuator5" joint="joint5" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator6" joint="joint6" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-0.0175 3.7525"/>
    <position name="actuator7" joint="joint7" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
    <position name="finger_actuator1" joint="finger_joint1" kp="1500" kv="30" forcerange="-30 30" ctrlrange="0 0.04"/>
    <position name="finger_actuator2" joint="finger_joint2" kp="1500" kv="30" forcerange="-30 30" ctrlrange="0 0.04"/>
  </actuator>
</mujoco>
