<!-- Sarcos Master right arm (7-DOF, hydraulic, torque controlled): the plant of opspace-lab.
     Kinematics, limits and torque limits: ../../README of this folder (provenance: SL's `master` robot).
     World frame = SL base frame: z up, y forward (in front of the robot), x lateral. Every joint is a hinge
     about its body's local z axis. Inertials: the physically valid variant of SL's identified set
     (params/sl_identified.txt), same masses and COMs, derived by opspace_lab.params.make_physically_valid.
     Visual geoms neither collide nor carry mass (inertiafromgeom="false"). -->
<mujoco model="sarcos_master_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.000925925925925926" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true"/>
    <motor ctrllimited="true" gear="1"/>
    <geom contype="0" conaffinity="0" group="2" density="0"/>
    <default class="link"><geom material="link"/></default>
    <default class="housing"><geom material="housing"/></default>
    <default class="hand"><geom material="hand"/></default>
  </default>

  <asset>
    <material name="link" rgba="0.82 0.82 0.86 1"/>
    <material name="housing" rgba="0.25 0.27 0.32 1"/>
    <material name="hand" rgba="0.85 0.55 0.2 1"/>
    <material name="base" rgba="0.35 0.38 0.45 1"/>
  </asset>

  <custom>
    <!-- SL's per-joint weights of its rest posture (K_w of the paper's eq. (9)). -->
    <numeric name="rest_weights" data="3 9 3 3 10 20 9"/>
    <!-- SL's joint-space PD servo gains (Gains.cf): K_q,p [N m/rad] and K_q,d [N m s/rad]. -->
    <numeric name="joint_kp" data="40 40 30 30 20 10 8"/>
    <numeric name="joint_kd" data="6 4 2 2 0.5 0.4 0.35"/>
  </custom>

  <worldbody>
    <geom name="torso" type="box" size="0.11 0.09 0.2" pos="-0.05 0 0.1" material="base"/>
    <geom name="pedestal" type="cylinder" size="0.07 0.45" pos="-0.05 0 -0.55" material="base"/>
    <geom name="shoulder_link" type="capsule" size="0.05" fromto="0 0 0 0.25 0 0.25" material="base"/>
    <body name="R_SFE" pos="0.282842712 0 0.282842712" quat="0.923879533 0 0.382683432 0">
      <inertial mass="0.001" pos="0 0 0" fullinertia="6e-05 6e-05 0.000118 0 0 0"/>
      <joint name="R_SFE" range="-0.44728 1.370363"/>
      <geom class="housing" type="cylinder" size="0.06 0.05"/>
      <body name="R_SAA" pos="0 0 0" quat="0.653281482 -0.653281482 0.270598050 0.270598050">
        <inertial mass="0.001" pos="0 0 0" fullinertia="0.00264796520916 0.00211468691468 0.00159800528027 -0.000707502212104 0.000204063409226 -0.000157574477622"/>
        <joint name="R_SAA" range="-1.288088 0.18451"/>
        <geom class="link" type="capsule" size="0.055" fromto="0 0 0 0 -0.0381 0"/>
        <body name="R_HR" pos="0 -0.0381 0" quat="0.707106781 0 0.707106781 0">
          <inertial mass="0.001015" pos="-0.00591133004926 -0.0197044334975 0.000985221674877" fullinertia="0.0160507137939 0.016151686242 0.032025286092 -1.75853638582e-05 -0.000861436049052 0.000811523876037"/>
          <joint name="R_HR" range="-1.570548 1.384645"/>
          <geom class="link" type="capsule" size="0.045" fromto="0 0 0.04 0 0 0.25"/>
          <body name="R_EB" pos="0 0 0.287" quat="0.5 0.5 0.5 -0.5">
            <inertial mass="0.184753" pos="0.0256179872587 -0.153881127776 0.172468106066" fullinertia="0.000868680369801 0.00166330915037 0.000942909783543 -0.000215262458598 -3.96969343107e-05 0.000115172198675"/>
            <joint name="R_EB" range="0.586132 2.208897"/>
            <geom class="housing" type="cylinder" size="0.05 0.045"/>
            <body name="R_WR" pos="0 0 -0.0025" quat="0.707106781 0 -0.707106781 0">
              <inertial mass="3.357057" pos="0.0416719168009 0.0331754867433 0.0574276814484" fullinertia="0.0251134759658 0.0134117094365 0.0150990304098 -0.000120479164397 0.00445718019721 -4.27068824729e-05"/>
              <joint name="R_WR" range="-1.462808 1.539668"/>
              <geom class="link" type="capsule" size="0.038" fromto="0 0 0.05 0 0 0.25"/>
              <body name="R_WFE" pos="0 0 0.2781" quat="0.707106781 -0.707106781 0 0">
                <inertial mass="1.339042" pos="0.0514524563083 -0.0247281265263 0.0275263957367" fullinertia="0.00518676976695 0.0051720472015 0.0103524598358 1.12597522578e-05 6.36760102982e-05 8.4857727823e-05"/>
                <joint name="R_WFE" range="-0.766664 0.876223"/>
                <geom class="housing" type="sphere" size="0.036"/>
                <body name="R_WAA" pos="0 0 0.0081" quat="0 0.707106781 0 0.707106781">
                  <inertial mass="0.895628" pos="-0.0513795906336 0.0790350458003 0.0296082748641" fullinertia="0.00458659361618 0.00389870315928 0.00693346500835 -0.000163452370777 -0.00149462985595 0.000396618458068"/>
                  <joint name="R_WAA" range="-0.6487 0.762463"/>
                  <geom class="hand" type="box" size="0.02 0.045 0.04" pos="0 0.05 0"/>
                  <site name="hand" pos="0 0.085 0" quat="0.707106781 0 -0.707106781 0" size="0.012" rgba="1 0.3 0.1 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="R_SFE" joint="R_SFE" ctrlrange="-99.6 99.6"/>
    <motor name="R_SAA" joint="R_SAA" ctrlrange="-99.6 99.6"/>
    <motor name="R_HR" joint="R_HR" ctrlrange="-50.9 50.9"/>
    <motor name="R_EB" joint="R_EB" ctrlrange="-50.9 50.9"/>
    <motor name="R_WR" joint="R_WR" ctrlrange="-50.9 50.9"/>
    <motor name="R_WFE" joint="R_WFE" ctrlrange="-22.6 22.6"/>
    <motor name="R_WAA" joint="R_WAA" ctrlrange="-22.6 22.6"/>
  </actuator>

  <keyframe>
    <key name="default" qpos="0 -0.3 0 1.57 0 0 0"/>
    <!-- SL's rest posture: the optimum of its inverse kinematics and null-space controllers (q_rest of eq. (9)). -->
    <key name="rest" qpos="0 -0.4 0 1.57 0 0 0"/>
  </keyframe>
</mujoco>
