<!--
  KUKA LWR 4+ as a flexible-joint arm (paper eq. 17-18), described once.

  Kinematics: public LWR 4+ offsets 0.3105 / 0.40 / 0.39 / 0.078 m with alternating
  z / y axes; joint frame placement and axis signs follow the CAD-derived LWR 4+ URDF of
  kuka-isir/rtt_lwr (lwr_description), whose segment lengths add up to those offsets.
  Link masses and inertias: the paper's Table 2, about each link's COM, principal axes
  aligned with the link frame. Link 4's Table 2 inertia (0.023, 0.005, 0.002) violates
  the triangle inequality (no rigid body has it); I_z is taken as 0.023 by analogy with
  the geometrically identical link 2 (0.024, 0.005, 0.024). See docs/models.md.
  Link COMs are not in the paper: taken from the same rtt_lwr URDF (rounded to 0.1 mm).

  Flexible joints: each joint i has a motor rotor body `rotor_i` (hinge `motor_i`, the
  motor position theta_i) on the parent link, coupled to the link hinge `joint_i` (q_i)
  by the fixed tendon `spring_i` (length theta_i - q_i) with stiffness K_m and damping
  D_m, so the link receives tau_i = K_m (theta_i - q_i) + D_m (theta_i' - q_i'); the
  joint torque sensor `tau_sensor_i` is the tendon's spring force. Rotor inertia B is
  the armature of `motor_i`. facility.models removes the rotors and springs for the
  rigid-joint variant and moves the actuators onto the link joints.
  K_m, D_m, B: plausible values for the DLR LWR-III / KUKA LWR 4 generation, documented
  with their sources in docs/models.md.

  Conventions: the arm's base frame is body `lwr_base` (its origin is the mounting
  point, z along joint 1); `attachment_site` on the base is where the arm is mounted;
  `tool` is the end-effector frame on the flange (z out of the flange).
-->
<mujoco model="lwr">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="lwr">
      <joint damping="0" armature="0" frictionloss="0"/>
      <default class="link_joint">
        <joint type="hinge"/>
        <default class="big_link">
          <joint range="-2.96706 2.96706"/>
        </default>
        <default class="bend_link">
          <joint range="-2.09440 2.09440"/>
        </default>
      </default>
      <!-- Rotor hinges: unlimited (the link joint carries the limit), armature B. -->
      <default class="rotor">
        <joint type="hinge" limited="false"/>
      </default>
      <!-- Rotor bodies carry no mass of their own: the motor mass is part of the link
           masses of Table 2; only the reflected rotor inertia B (armature) is added. -->
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.95 0.55 0.1 1"/>
      </default>
      <default class="collision">
        <geom type="capsule" group="3" density="0" contype="0" conaffinity="0"/>
      </default>
      <site group="4" size="0.01"/>
    </default>
  </default>

  <worldbody>
    <body name="lwr_base" childclass="lwr">
      <inertial pos="0 0 0.05" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      <site name="attachment_site" pos="0 0 0" quat="1 0 0 0"/>
      <geom class="visual" type="cylinder" size="0.07 0.051" pos="0 0 0.051" rgba="0.3 0.3 0.3 1"/>

      <body name="rotor_1" pos="0 0 0.102">
        <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="motor_1" class="rotor" axis="0 0 1" armature="0.4"/>
      </body>
      <body name="link_1" pos="0 0 0.102">
        <inertial pos="0 0.0233 0.1181" mass="2.71" diaginertia="0.023 0.023 0.005"/>
        <joint name="joint_1" class="big_link" axis="0 0 1"/>
        <geom class="visual" size="0.06" fromto="0 0 0 0 0 0.2085"/>

        <body name="rotor_2" pos="0 0 0.2085">
          <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
          <joint name="motor_2" class="rotor" axis="0 -1 0" armature="0.4"/>
        </body>
        <body name="link_2" pos="0 0 0.2085">
          <inertial pos="0 -0.0327 0.0737" mass="2.71" diaginertia="0.024 0.005 0.024"/>
          <joint name="joint_2" class="bend_link" axis="0 -1 0"/>
          <geom class="visual" size="0.06" fromto="0 0 0 0 0 0.1915" rgba="0.9 0.9 0.9 1"/>

          <body name="rotor_3" pos="0 0 0.1915">
            <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
            <joint name="motor_3" class="rotor" axis="0 0 1" armature="0.2"/>
          </body>
          <body name="link_3" pos="0 0 0.1915">
            <inertial pos="0 -0.0233 0.1182" mass="2.54" diaginertia="0.013 0.013 0.005"/>
            <joint name="joint_3" class="big_link" axis="0 0 1"/>
            <geom class="visual" size="0.06" fromto="0 0 0 0 0 0.2085"/>

            <body name="rotor_4" pos="0 0 0.2085">
              <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
              <joint name="motor_4" class="rotor" axis="0 1 0" armature="0.2"/>
            </body>
            <body name="link_4" pos="0 0 0.2085">
              <inertial pos="0 0.0327 0.0737" mass="2.50" diaginertia="0.023 0.005 0.023"/>
              <joint name="joint_4" class="bend_link" axis="0 1 0"/>
              <geom class="visual" size="0.055" fromto="0 0 0 0 0 0.1915" rgba="0.9 0.9 0.9 1"/>

              <body name="rotor_5" pos="0 0 0.1915">
                <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
                <joint name="motor_5" class="rotor" axis="0 0 1" armature="0.1"/>
              </body>
              <body name="link_5" pos="0 0 0.1915">
                <inertial pos="0 0.0208 0.0862" mass="1.30" diaginertia="0.023 0.022 0.003"/>
                <joint name="joint_5" class="big_link" axis="0 0 1"/>
                <geom class="visual" size="0.05" fromto="0 0 0 0 0 0.1985"/>

                <body name="rotor_6" pos="0 0 0.1985">
                  <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
                  <joint name="motor_6" class="rotor" axis="0 -1 0" armature="0.1"/>
                </body>
                <body name="link_6" pos="0 0 0.1985">
                  <inertial pos="0 -0.0045 -0.0030" mass="1.57" diaginertia="0.003 0.003 0.003"/>
                  <joint name="joint_6" class="bend_link" axis="0 -1 0"/>
                  <geom class="visual" type="sphere" size="0.055" rgba="0.9 0.9 0.9 1"/>

                  <body name="rotor_7" pos="0 0 0.078">
                    <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
                    <joint name="motor_7" class="rotor" axis="0 0 1" armature="0.1"/>
                  </body>
                  <body name="link_7" pos="0 0 0.078">
                    <inertial pos="0 0 -0.0158" mass="4.1" diaginertia="0.024 0.002 0.024"/>
                    <joint name="joint_7" class="big_link" axis="0 0 1"/>
                    <geom class="visual" type="cylinder" size="0.04 0.02" pos="0 0 -0.02" rgba="0.3 0.3 0.3 1"/>
                    <site name="tool" pos="0 0 0" quat="1 0 0 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="spring_1" stiffness="15000" damping="20" springlength="0"><joint joint="motor_1" coef="1"/><joint joint="joint_1" coef="-1"/></fixed>
    <fixed name="spring_2" stiffness="15000" damping="20" springlength="0"><joint joint="motor_2" coef="1"/><joint joint="joint_2" coef="-1"/></fixed>
    <fixed name="spring_3" stiffness="10000" damping="10" springlength="0"><joint joint="motor_3" coef="1"/><joint joint="joint_3" coef="-1"/></fixed>
    <fixed name="spring_4" stiffness="10000" damping="10" springlength="0"><joint joint="motor_4" coef="1"/><joint joint="joint_4" coef="-1"/></fixed>
    <fixed name="spring_5" stiffness="5000" damping="5" springlength="0"><joint joint="motor_5" coef="1"/><joint joint="joint_5" coef="-1"/></fixed>
    <fixed name="spring_6" stiffness="5000" damping="5" springlength="0"><joint joint="motor_6" coef="1"/><joint joint="joint_6" coef="-1"/></fixed>
    <fixed name="spring_7" stiffness="5000" damping="5" springlength="0"><joint joint="motor_7" coef="1"/><joint joint="joint_7" coef="-1"/></fixed>
  </tendon>

  <actuator>
    <motor name="motor_1" joint="motor_1" ctrlrange="-176 176"/>
    <motor name="motor_2" joint="motor_2" ctrlrange="-176 176"/>
    <motor name="motor_3" joint="motor_3" ctrlrange="-100 100"/>
    <motor name="motor_4" joint="motor_4" ctrlrange="-100 100"/>
    <motor name="motor_5" joint="motor_5" ctrlrange="-100 100"/>
    <motor name="motor_6" joint="motor_6" ctrlrange="-38 38"/>
    <motor name="motor_7" joint="motor_7" ctrlrange="-38 38"/>
  </actuator>
</mujoco>
