<!-- Franka Emika Panda (7-DOF, torque controlled, electric): a second robot of opspace-lab.
     Kinematics: Franka's modified Denavit-Hartenberg parameters; each body's pos/quat is the fixed part of one row,
     Rx(alpha_{i-1}) Tx(a_{i-1}) Tz(d_i), and its hinge turns about the body's local z axis (theta_i = q_i), so the
     MJCF body frame *is* the DH frame i (= the link frame of franka_description's URDF). Each body bears the name
     of the joint that turns it (body joint4 is the URDF's link4): the lab keys a link's parameters by its joint.
     Joint limits, torque limits, velocity limits, postures, gains and inertials: README.md of this folder, which
     gives each number's source. Inertials: Gaz et al. (RA-L 2019), the identified, physically feasible set
     (params/gaz2019_identified.txt is the same set with its friction); the manufacturer's nominal set is
     params/franka_nominal.txt (the controller's model). World frame = Panda base frame (link0): z up, x forward.
     Visual geoms neither collide nor carry mass (inertiafromgeom="false"). No gripper is mounted: the hand site is
     the flange. -->
<mujoco model="franka_panda">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- 1/1080 s: the lab's physics rate (its control-rate choices are the divisors of 1080 Hz); Franka's own
       control interface runs at 1 kHz (README.md). -->
  <option timestep="0.000925925925925926" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true"/>
    <motor ctrllimited="true" forcelimited="true" gear="1"/>
    <geom contype="0" conaffinity="0" group="2" density="0"/>
    <default class="link"><geom material="link"/></default>
    <default class="housing"><geom material="housing"/></default>
    <default class="hand"><geom material="hand"/></default>
  </default>

  <asset>
    <material name="link" rgba="0.92 0.92 0.94 1"/>
    <material name="housing" rgba="0.2 0.2 0.22 1"/>
    <material name="hand" rgba="0.85 0.55 0.2 1"/>
    <material name="base" rgba="0.35 0.38 0.45 1"/>
  </asset>

  <custom>
    <!-- K_w of the paper's eq. (9): the lab's choice, every joint alike (no source gives one for this arm). -->
    <numeric name="rest_weights" data="1 1 1 1 1 1 1"/>
    <!-- Joint-space PD gains K_q,p [N m/rad] and K_q,d [N m s/rad]: franka_ros's joint impedance example
         controller (franka_example_controllers/config/franka_example_controllers.yaml, k_gains and d_gains). -->
    <numeric name="joint_kp" data="600 600 600 600 250 150 50"/>
    <numeric name="joint_kd" data="50 50 50 20 20 20 10"/>
    <!-- Joint velocity limits [rad/s] (MJCF has no attribute for them): franka_description robots/fer/joint_limits.yaml. -->
    <numeric name="velocity_limits" data="2.175 2.175 2.175 2.175 2.61 2.61 2.61"/>
  </custom>

  <worldbody>
    <!-- link0, the fixed base (its inertia never acts) -->
    <geom name="base_plate" type="cylinder" size="0.11 0.01" pos="-0.04 0 0.01" material="base"/>
    <geom name="link0" type="capsule" size="0.065" fromto="-0.04 0 0.06 0 0 0.2" material="base"/>
    <!-- DH row 1: a0 = 0, d1 = 0.333, alpha0 = 0 -->
    <body name="joint1" pos="0 0 0.333">
      <inertial mass="4.970684" pos="0.003875 0.002081 0" fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
      <joint name="joint1" range="-2.8973 2.8973"/>
      <geom class="link" type="capsule" size="0.06" fromto="0 0 -0.13 0 0 -0.06"/>
      <geom class="housing" type="cylinder" size="0.062 0.06"/>
      <!-- DH row 2: a1 = 0, d2 = 0, alpha1 = -pi/2 -->
      <body name="joint2" pos="0 0 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
        <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495" fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
        <joint name="joint2" range="-1.7628 1.7628"/>
        <geom class="housing" type="cylinder" size="0.06 0.06"/>
        <geom class="link" type="capsule" size="0.055" fromto="0 -0.07 0 0 -0.2 0"/>
        <!-- DH row 3: a2 = 0, d3 = 0.316, alpha2 = pi/2 -->
        <body name="joint3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
          <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502" fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
          <joint name="joint3" range="-2.8973 2.8973"/>
          <geom class="link" type="capsule" size="0.055" fromto="0 0 -0.12 0 0 -0.02"/>
          <geom class="link" type="capsule" size="0.05" fromto="0 0 -0.02 0.0825 0 -0.02"/>
          <!-- DH row 4: a3 = 0.0825, d4 = 0, alpha3 = pi/2 -->
          <body name="joint4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454" fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
            <joint name="joint4" range="-3.0718 -0.0698"/>
            <geom class="housing" type="cylinder" size="0.058 0.06"/>
            <geom class="link" type="capsule" size="0.05" fromto="0 0 0 -0.0825 0.05 0"/>
            <geom class="link" type="capsule" size="0.05" fromto="-0.0825 0.05 0 -0.0825 0.2 0"/>
            <!-- DH row 5: a4 = -0.0825, d5 = 0.384, alpha4 = -pi/2 -->
            <body name="joint5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
              <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437" fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
              <joint name="joint5" range="-2.8973 2.8973"/>
              <geom class="link" type="capsule" size="0.045" fromto="0 0 -0.18 0 0 -0.05"/>
              <geom class="link" type="capsule" size="0.04" fromto="0 0.06 -0.05 0 0.06 0"/>
              <!-- DH row 6: a5 = 0, d6 = 0, alpha5 = pi/2 -->
              <body name="joint6" pos="0 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517" fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                <joint name="joint6" range="-0.0175 3.7525"/>
                <geom class="housing" type="cylinder" size="0.05 0.05"/>
                <geom class="link" type="capsule" size="0.045" fromto="0 0 0 0.088 0 0"/>
                <!-- DH row 7: a6 = 0.088, d7 = 0, alpha6 = pi/2 -->
                <body name="joint7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597" fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                  <joint name="joint7" range="-2.8973 2.8973"/>
                  <geom class="housing" type="cylinder" size="0.045" fromto="0 0 -0.03 0 0 0.08"/>
                  <geom class="hand" type="cylinder" size="0.0315 0.0135" pos="0 0 0.0935"/>
                  <!-- the flange: DH row 8, d8 = 0.107 along z7 (the flange frame, fixed) -->
                  <site name="hand" pos="0 0 0.107" size="0.012" rgba="1 0.3 0.1 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="joint2" joint="joint2" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="joint3" joint="joint3" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="joint4" joint="joint4" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="joint5" joint="joint5" ctrlrange="-12 12" forcerange="-12 12"/>
    <motor name="joint6" joint="joint6" ctrlrange="-12 12" forcerange="-12 12"/>
    <motor name="joint7" joint="joint7" ctrlrange="-12 12" forcerange="-12 12"/>
  </actuator>

  <keyframe>
    <!-- franka_ros's start pose (franka_control/config/start_pose.yaml): elbow bent, flange in front, pointing down -->
    <key name="default" qpos="0 -0.785398163397 0 -2.35619449019 0 1.57079632679 0.785398163397"/>
    <!-- q_rest of eq. (9): the lab's choice, the same start pose (no source gives a rest posture for this arm) -->
    <key name="rest" qpos="0 -0.785398163397 0 -2.35619449019 0 1.57079632679 0.785398163397"/>
  </keyframe>
</mujoco>
