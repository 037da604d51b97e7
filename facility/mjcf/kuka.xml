<!--
  KUKA KR 120 R2500 pro class industrial robot: the OOS-SIM robot that carries the LWR.

  Kinematics: the public KR 120 R2500 pro dimensions (base->A2 height 0.675 m, A1->A2
  radial offset 0.35 m, A2->A3 1.15 m, A3->A4 1.0 m with -0.041 m offset, flange
  0.215 m after A5). Frame placement and axis signs follow the ROS-Industrial
  kuka_experimental URDF (kuka_kr120_support/urdf/kr120r2500pro_macro.xacro), whose
  signs are those of the KUKA controller (KRC), so the joint ranges below are the
  datasheet numbers unchanged:
    * all joints 0: upper arm and forearm stretched horizontally along +x;
    * A1 axis -z (KRC: positive A1 turns clockwise seen from above);
    * A2, A3, A5 axis +y: positive angles tilt the arm DOWN (A2 = -90 deg is the upper
      arm vertical, A3 = +90 deg is the forearm at right angle to the upper arm);
    * A4, A6 axis -x (the forearm / flange axis).
  Body frames sit at the URDF's joint origins: kuka_link4..6 share the wrist centre
  (A4 acts along x, so where its frame sits on that axis does not matter kinematically;
  the forearm tube's mass is placed where the tube is, behind the wrist).

  Limits (datasheet, in the KRC sign convention above):
    position  A1 +-185, A2 -155/+35, A3 -130/+154, A4 +-350, A5 +-130, A6 +-350 deg
    speed     A1 156, A2 156, A3 156, A4 330, A5 330, A6 615 deg/s
  MJCF has no joint speed limit: facility.kuka_ik.limits.KUKA_SPEED_LIMITS_DEG_S holds
  the speed limits and the IK checks them.

  Masses: the KR 120 R2500 pro datasheet gives about 1049 kg for the whole robot; no
  per-link split is published, so it is distributed as an engineering estimate
  (base 249, column 330, upper arm 170, arm/wrist-motor housing 200, forearm tube 65,
  wrist 30, flange 5 = 1049 kg). Each link's inertia is that of a uniform box or
  cylinder of the link's rough outer size (noted per body), about its COM, principal axes
  along the link frame. The hydro-pneumatic A2 weight compensation of the real robot is
  not modelled: the servo's gravity feed-forward carries the full load.

  Drives: armature = reflected motor rotor inertia J_m N^2 (estimates: J_m about 1.2e-3
  kg m^2 for the main-axis motors with N about 160/160/110, about 4e-4 kg m^2 with N about
  60 on A4/A5, 3e-4 kg m^2 with N about 40 on A6); small viscous damping for gear losses.
  Torque limits (ctrlrange) are estimates, not datasheet values. A2, A3: about 1.5x the
  worst static gravity torque of this model carrying the rated 120 kg at the flange (arm
  stretched horizontally: A2 5.25 + 2.78 = 8.0 kNm, A3 0.95 + 1.43 = 2.4 kNm). A1: about
  3 rad/s^2 on the ~2000 kg m^2 stretched-arm inertia with payload. Wrist: the payload's
  static moment (A5 0.28 kNm) with margin for accelerating it.

  Frames: `kuka_base` is the robot's fixed base at the floor (KRC $ROBROOT, z up).
  `attachment_site` on the flange is the URDF's tool0 (KRC $TOOL with zero tool): z out of
  the flange, x = -z of kuka_link6 (pointing down at zero A4/A6 and a horizontal flange).
  The LWR is mounted there through an adapter.
-->
<mujoco model="kuka_kr120_r2500_pro">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="kuka">
      <joint type="hinge" frictionloss="0"/>
      <!-- Main axes: armature = J_m N^2 ~ 1.2e-3 * 160^2 = 31 (A1, A2), 1.2e-3 * 110^2 = 15 (A3);
           damping 20 Nm s/rad (gear losses; small against kNm drive torques). -->
      <default class="main_axis">
        <joint armature="30" damping="20"/>
      </default>
      <!-- Wrist: armature 4e-4 * 60^2 = 1.4 (A4, A5), 3e-4 * 40^2 = 0.5 (A6). -->
      <default class="wrist_axis">
        <joint armature="1.5" damping="5"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="1 0.45 0 1"/>
      </default>
      <!-- Collision geometry is present but switched off (contype/conaffinity 0), as in
           lwr.xml: the KUKA is position controlled and touches nothing in the lab scene;
           a scene that needs contacts enables them on these geoms. -->
      <default class="collision">
        <geom group="3" density="0" contype="0" conaffinity="0"/>
      </default>
      <site group="4" size="0.02"/>
    </default>
  </default>

  <worldbody>
    <!-- Base frame + A1 gear housing, fixed to the floor: 249 kg (rest of the 1049 kg),
         box 0.85 x 0.85 x 0.35 m. Fixed, so its inertia does not enter the dynamics. -->
    <body name="kuka_base" childclass="kuka">
      <inertial pos="0 0 0.175" mass="249" diaginertia="17.53 17.53 29.98"/>
      <geom class="visual" type="box" size="0.425 0.425 0.175" pos="0 0 0.175" rgba="0.2 0.2 0.2 1"/>
      <geom class="collision" type="box" size="0.425 0.425 0.175" pos="0 0 0.175"/>

      <!-- Rotating column with the A2 drive: 330 kg, box 0.9 x 0.75 x 0.6 m, COM 0.1 m
           forward of A1 and 0.2 m below the A2 axis. -->
      <body name="kuka_link1" pos="0 0 0.675">
        <inertial pos="0.1 0 -0.2" mass="330" diaginertia="25.37 32.17 37.74"/>
        <joint name="kuka_a1" class="main_axis" axis="0 0 -1" range="-3.228859 3.228859"/>
        <geom class="visual" type="box" size="0.4 0.33 0.25" pos="0.1 0 -0.25"/>
        <geom class="visual" type="cylinder" size="0.25 0.25" pos="0.35 0 0" quat="0.707107 0.707107 0 0"/>
        <geom class="collision" type="box" size="0.45 0.375 0.3" pos="0.1 0 -0.2"/>

        <!-- Upper arm A2 -> A3: 170 kg, box 1.45 x 0.35 x 0.40 m, COM 0.55 m from A2
             (the A2 gear side is heavier than the A3 end). -->
        <body name="kuka_link2" pos="0.35 0 0">
          <inertial pos="0.55 0 0" mass="170" diaginertia="4.0 32.05 31.52"/>
          <joint name="kuka_a2" class="main_axis" axis="0 1 0" range="-2.705260 0.610865"/>
          <geom class="visual" type="capsule" size="0.17" fromto="0 -0.1 0 1.15 -0.1 0"/>
          <geom class="collision" type="capsule" size="0.2" fromto="0 -0.1 0 1.15 -0.1 0"/>

          <!-- Arm housing at A3 with the A4/A5/A6 motors behind it: 200 kg,
               box 0.8 x 0.45 x 0.45 m, COM 0.1 m forward of A3. -->
          <body name="kuka_link3" pos="1.15 0 0">
            <inertial pos="0.1 0 -0.02" mass="200" diaginertia="6.75 14.04 14.04"/>
            <joint name="kuka_a3" class="main_axis" axis="0 1 0" armature="15" range="-2.268928 2.687807"/>
            <geom class="visual" type="capsule" size="0.2" fromto="-0.3 0 0 0.25 0 -0.041"/>
            <geom class="collision" type="capsule" size="0.22" fromto="-0.3 0 0 0.25 0 -0.041"/>

            <!-- Forearm tube (rotates about A4) up to the wrist: 65 kg, cylinder r 0.13 m,
                 0.8 m long along x, COM 0.4 m behind the wrist centre. -->
            <body name="kuka_link4" pos="1.0 0 -0.041">
              <inertial pos="-0.4 0 0" mass="65" diaginertia="0.549 3.741 3.741"/>
              <joint name="kuka_a4" class="wrist_axis" axis="-1 0 0" range="-6.108652 6.108652"/>
              <geom class="visual" type="cylinder" size="0.13" fromto="-0.75 0 0 -0.12 0 0" rgba="0.2 0.2 0.2 1"/>
              <geom class="collision" type="cylinder" size="0.14" fromto="-0.75 0 0 -0.12 0 0"/>

              <!-- Wrist (A5 housing): 30 kg, box 0.25 x 0.28 x 0.25 m, COM 0.05 m ahead of
                   the wrist centre. -->
              <body name="kuka_link5" pos="0 0 0">
                <inertial pos="0.05 0 0" mass="30" diaginertia="0.35 0.31 0.35"/>
                <joint name="kuka_a5" class="wrist_axis" axis="0 1 0" range="-2.268928 2.268928"/>
                <geom class="visual" type="box" size="0.125 0.14 0.125" pos="0.03 0 0"/>
                <geom class="collision" type="box" size="0.13 0.145 0.13" pos="0.03 0 0"/>

                <!-- Flange (rotates about A6): 5 kg, cylinder r 0.08 m, 0.04 m long along x,
                     ending at the mounting face 0.215 m from the wrist centre. -->
                <body name="kuka_link6" pos="0 0 0">
                  <inertial pos="0.195 0 0" mass="5" diaginertia="0.016 0.009 0.009"/>
                  <joint name="kuka_a6" class="wrist_axis" axis="-1 0 0" armature="0.5" damping="2" range="-6.108652 6.108652"/>
                  <geom class="visual" type="cylinder" size="0.08" fromto="0.155 0 0 0.215 0 0" rgba="0.6 0.6 0.6 1"/>
                  <geom class="collision" type="cylinder" size="0.08" fromto="0.155 0 0 0.215 0 0"/>
                  <!-- tool0: R_y(+90 deg) maps z onto the flange axis +x of kuka_link6. -->
                  <site name="attachment_site" pos="0.215 0 0" quat="0.707107 0 0.707107 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Joint torques [Nm] computed by the servo in Python (PD + feed-forward). -->
    <motor name="kuka_a1" joint="kuka_a1" ctrlrange="-8000 8000"/>
    <motor name="kuka_a2" joint="kuka_a2" ctrlrange="-12000 12000"/>
    <motor name="kuka_a3" joint="kuka_a3" ctrlrange="-5000 5000"/>
    <motor name="kuka_a4" joint="kuka_a4" ctrlrange="-1200 1200"/>
    <motor name="kuka_a5" joint="kuka_a5" ctrlrange="-1200 1200"/>
    <motor name="kuka_a6" joint="kuka_a6" ctrlrange="-600 600"/>
  </actuator>

  <keyframe>
    <!-- home: A2 -80, A3 +110, A5 -30 deg. Upper arm 10 deg off vertical, forearm 30 deg
         below horizontal, flange horizontal along +x at (1.610, 0, 1.272) m in kuka_base;
         A5 is 30 deg from the wrist singularity (A5 = 0), A3 44 deg from its limit, the
         wrist centre 1.4 m off the A1 axis. ctrl = gravity torque of the bare robot. -->
    <key name="home"
         qpos="0 -1.396263 1.919862 0 -0.523599 0"
         ctrl="0 -1530.1 -783.2 0 -24.3 0"/>
  </keyframe>
</mujoco>
