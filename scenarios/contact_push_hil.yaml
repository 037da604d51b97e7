# Issue 12, facility side: contact_push_sim on the emulated facility. The servicer's LWR
# rides on its KUKA, the client mockup on a second KUKA through a flange F/T sensor
# (facility.client_robot); the wrist and flange sensors' compensated wrenches drive the
# virtual base and the virtual client (docs/contact.md, facility section). Same client,
# tool, trajectory and start as contact_push_sim: both plants start from the same state.
extends: contact_push_sim.yaml
name: contact_push_hil
description: contact_push_sim on the facility - the probe pushes the client mockup carried by a second KUKA, both integrators fed by F/T sensors
plant: facility

arm:
  joints: flexible
  friction:
    # paper_hil_jt's gear friction (Stribeck, Gaz et al. 2019 amplitudes; see that file).
    model: stribeck
    coulomb_Nm: [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56]
    viscous_Nms_per_rad: [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]

facility:
  kuka_period_cycles: 4        # KUKA RSI: 4 ms, both robots
  kuka_delay_periods: 0
  kuka_interpolate: true
  base_integrator: momentum
  gravity_compensation: true
  feasibility_check: true
  wrench_feedback: true
