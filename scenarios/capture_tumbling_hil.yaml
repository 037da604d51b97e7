# Issue 12, facility side: capture_tumbling_sim on the emulated facility. The client
# mockup rides on the client KUKA, mounted on its +z face (opposite the handle's -z face):
# the client spins about its z axis, so the client KUKA renders the tumble mostly with its
# A6 (the flange axis). The gripper closes on the mockup's handle in the lab when the
# grasp point is within 5 mm and 5 mm/s of it (the lab's measured geometry: where the
# gripper physically is), and the weld then couples the two robots through the LWR; both
# F/T sensors feel the grasp and drive both virtual systems.
extends: capture_tumbling_sim.yaml
name: capture_tumbling_hil
description: capture_tumbling_sim on the facility - the gripper closes on the handle of the tumbling mockup carried by the client KUKA
plant: facility

arm:
  joints: flexible
  friction:
    # paper_hil_jt's gear friction (Stribeck, Gaz et al. 2019 amplitudes; see that file).
    model: stribeck
    coulomb_Nm: [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56]
    viscous_Nms_per_rad: [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]

facility:
  kuka_period_cycles: 4
  kuka_delay_periods: 0
  kuka_interpolate: true
  base_integrator: momentum
  gravity_compensation: true
  feasibility_check: true
  wrench_feedback: true
  client_robot:
    # The mockup on the client's +z face: client z = -flange z (the handle's -z face looks
    # away from the robot, at the servicer), 180 deg about flange x; the client frame 0.66 m
    # out (the box's half height 0.61 m + the 0.05 m sensor and adapter stack).
    mount_pos_m: [0.0, 0.0, 0.66]
    mount_quat_wxyz: [0.0, 1.0, 0.0, 0.0]
    # The client COM is 0.15 m lower and 0.18 m further than contact_push's (client lab
    # position (1.95, 1.38, 1.12) m): the base keeps 1.61 + 0.66 m behind it.
    base_pos_m: [1.95, 3.65, 0.0]
