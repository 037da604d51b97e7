<!--
  The lab of the OOS-SIM-like facility, on ground, in gravity.

  * The industrial robot of kuka.xml (KR 120 R2500 pro class), fixed to the floor at
    the origin, attached with prefix "kuka/".
  * The LWR of lwr.xml rides on the KUKA flange through an adapter; facility.models.lab_spec
    adds the adapter body at "kuka/attachment_site" and attaches the LWR (prefix "lwr/")
    in the joint variant the scenario asks for, so the arm is still described once.
  * The target satellite mockup: a mocap body (kinematically movable, for tumbling-target
    work later) on its own fixture, with a grasp frame (site "target/grasp").
  * With a client (a scenario's client: block, plant facility) the lab gains a second KUKA
    of the same kuka.xml (prefix "client_kuka/") carrying the client mockup through a
    flange F/T sensor, and the bolted mockup above is removed: facility.client_robot.mockup
    attaches them to this scene at build time, so a run without a client compiles exactly
    this file (and pays nothing for the second robot).

  Frames: world = lab frame, z up, x from the KUKA toward the target fixture.
  Nothing collides by default (contype/conaffinity 0): the paper's experiment has no
  contact, and unused collision pairs cost ~3 us per step.
-->
<mujoco model="kuka_lwr_target">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <asset>
    <model name="kuka" file="kuka.xml"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.35 0.37 0.4" rgb2="0.3 0.32 0.35" width="300" height="300"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <worldbody>
    <light name="top" pos="1.5 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.05" material="floor" contype="0" conaffinity="0"/>

    <attach model="kuka" body="kuka_base" prefix="kuka/"/>

    <!-- Target mockup fixture: a pedestal 3.6 m in front of the KUKA (our choice: beyond
         the LWR's reach at home, as in the approach phase of the paper's experiment). -->
    <body name="target/fixture" pos="3.6 0 0">
      <geom type="box" size="0.25 0.25 0.6" pos="0 0 0.6" rgba="0.25 0.25 0.28 1" contype="0" conaffinity="0"/>
    </body>
    <body name="target/mockup" mocap="true" pos="3.6 0 1.6">
      <geom type="box" size="0.4 0.4 0.4" rgba="0.8 0.8 0.85 0.9" contype="0" conaffinity="0"/>
      <geom type="cylinder" size="0.03 0.08" pos="-0.48 0 0" quat="0.7071068 0 0.7071068 0" rgba="0.9 0.6 0.1 1" contype="0" conaffinity="0"/>
      <site name="target/grasp" pos="-0.56 0 0" quat="0.7071068 0 -0.7071068 0" size="0.02" group="4"/>
    </body>
  </worldbody>
</mujoco>
