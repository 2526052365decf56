<!-- f2f forest quadrotor: a ~1 kg X-frame quadrotor flown in MuJoCo physics (not mocap).

Four `motor` actuators act on the rotor sites. Each has gear "0 0 1 0 0 +-k": a control u [N]
produces thrust u along the rotor axis and a reaction yaw torque +-k*u [N m] (rotors 1 and 3 spin
one way, 2 and 4 the other). The controller in sim/forest/quadrotor.py mixes a collective thrust
and a body torque into the four rotor thrusts with the inverse of this gear.

Frames: body x forward, y left, z up. The forward camera looks along body +x
(MuJoCo cameras look along their -z with +y up, hence xyaxes="0 -1 0 0 0 1").
The forest (floor, trees, sun) is added procedurally by sim/forest/forest.py with MjSpec.
-->
<mujoco model="f2f_forest_quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0025" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <quality shadowsize="2048" numslices="12" numstacks="6"/>
    <global offwidth="640" offheight="480"/>
    <map znear="0.01" zfar="60"/>
    <headlight active="0"/>
  </visual>
  <statistic extent="1" center="0 0 1"/>
  <default>
    <default class="quad">
      <geom contype="1" conaffinity="1" condim="3" density="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <body name="quad" pos="0 0 1.5" childclass="quad">
      <freejoint name="quad_root"/>
      <!-- Mass and inertia given explicitly: 1.0 kg, a flat body. -->
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.0082 0.0082 0.0149"/>
      <geom name="quad_body" type="box" size="0.08 0.05 0.03" rgba="0.15 0.15 0.18 1"/>
      <geom name="quad_arm_a" type="capsule" fromto="-0.12 -0.12 0 0.12 0.12 0" size="0.012"
            rgba="0.2 0.2 0.2 1"/>
      <geom name="quad_arm_b" type="capsule" fromto="-0.12 0.12 0 0.12 -0.12 0" size="0.012"
            rgba="0.2 0.2 0.2 1"/>
      <geom name="quad_rotor_1" type="cylinder" pos="0.12 -0.12 0.02" size="0.06 0.004"
            rgba="0.8 0.2 0.2 0.6"/>
      <geom name="quad_rotor_2" type="cylinder" pos="0.12 0.12 0.02" size="0.06 0.004"
            rgba="0.8 0.2 0.2 0.6"/>
      <geom name="quad_rotor_3" type="cylinder" pos="-0.12 0.12 0.02" size="0.06 0.004"
            rgba="0.2 0.2 0.8 0.6"/>
      <geom name="quad_rotor_4" type="cylinder" pos="-0.12 -0.12 0.02" size="0.06 0.004"
            rgba="0.2 0.2 0.8 0.6"/>
      <site name="rotor_1" pos="0.12 -0.12 0.02" size="0.01"/>
      <site name="rotor_2" pos="0.12 0.12 0.02" size="0.01"/>
      <site name="rotor_3" pos="-0.12 0.12 0.02" size="0.01"/>
      <site name="rotor_4" pos="-0.12 -0.12 0.02" size="0.01"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <camera name="fpv" pos="0.09 0 0.02" xyaxes="0 -1 0 0 0 1" fovy="60"/>
      <!-- The right camera of the stereo variant (planner.depth_source="stereo"): 12 cm to
           the right of fpv (its +x), same orientation, so the pair is rectified. -->
      <camera name="fpv_right" pos="0.09 -0.12 0.02" xyaxes="0 -1 0 0 0 1" fovy="60"/>
    </body>
  </worldbody>
  <actuator>
    <!-- Thrust [N] along the rotor axis, reaction torque +-0.025 N m per N about it. -->
    <motor name="motor_1" site="rotor_1" gear="0 0 1 0 0 -0.025" ctrlrange="0 6"/>
    <motor name="motor_2" site="rotor_2" gear="0 0 1 0 0 0.025" ctrlrange="0 6"/>
    <motor name="motor_3" site="rotor_3" gear="0 0 1 0 0 -0.025" ctrlrange="0 6"/>
    <motor name="motor_4" site="rotor_4" gear="0 0 1 0 0 0.025" ctrlrange="0 6"/>
  </actuator>
  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accel" site="imu"/>
  </sensor>
</mujoco>
